"""Rigid transforms of point arrays (numpy only: the application's render process uses it too)."""

from __future__ import annotations

import numpy as np


def transform_points(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points [..., 3]."""
    return points @ transform[:3, :3].T + transform[:3, 3]
