"""PAAK Studio core library: place human animations into 3D scenes with active keyframes."""

__version__ = "0.1.0"
