"""Keyframe weights: geometric K_g, the keyframe network g, BADGE diversity W_d, active K_a."""

from paak.keyframes.geometric import GeometricWeights, dominant_class, geometric_weights

__all__ = ["GeometricWeights", "dominant_class", "geometric_weights"]
