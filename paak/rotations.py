"""Rotations as axis-angle vectors (the SMPL-X pose layout): interpolation between them."""

from __future__ import annotations

import numpy as np


def slerp(first: np.ndarray, second: np.ndarray, weight: np.ndarray | float) -> np.ndarray:
    """Shortest-path slerp from rotation vectors ``first`` to ``second`` [..., 3], ``weight`` broadcast over ``...``."""
    from scipy.spatial.transform import Rotation  # 0.2-0.4 s to import: when a clip is resampled, not with paak.io

    shape = np.broadcast_shapes(np.shape(first), np.shape(second), np.shape(weight) + (1,))
    r0, r1 = (Rotation.from_rotvec(np.broadcast_to(rotvec, shape).reshape(-1, 3).copy()) for rotvec in (first, second))
    delta = (r0.inv() * r1).as_rotvec() * np.broadcast_to(weight, shape[:-1]).reshape(-1, 1)
    return (r0 * Rotation.from_rotvec(delta)).as_rotvec().reshape(shape)
