"""Rotations as axis-angle vectors (the SMPL-X pose layout): to and from matrices, interpolation between them.

The conversions are numpy, as scipy's ``Rotation`` computes them (a unit quaternion between the two, the same
series near zero): the touch-up converts every frame's joints both ways, and importing ``scipy.spatial`` for it was
0.12 s of every ``paak place`` (issue 27). ``tests/test_rotations.py`` compares them with scipy's."""

from __future__ import annotations

import numpy as np

SMALL_ANGLE = 1e-3  # radians: below it the sines' ratios are their series (exact to rounding, no 0/0)


def matrices_from_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of rotation vectors [..., 3] (axis times angle, radians)."""
    rotvecs = np.asarray(rotvecs, np.float64)
    x, y, z = rotvecs[..., 0], rotvecs[..., 1], rotvecs[..., 2]
    angle = np.sqrt(x * x + y * y + z * z)
    small = angle <= SMALL_ANGLE
    # The unit quaternion (q, w): q = sin(angle / 2) / angle * rotvec, w = cos(angle / 2).
    half_sine = np.where(small, 0.5 - angle**2 / 48 + angle**4 / 3840,
                         np.sin(np.where(small, 1.0, angle) / 2) / np.where(small, 1.0, angle))
    qx, qy, qz, w = half_sine * x, half_sine * y, half_sine * z, np.cos(angle / 2)
    xx, yy, zz, ww = qx * qx, qy * qy, qz * qz, w * w
    xy, zw, xz, yw, yz, xw = qx * qy, qz * w, qx * qz, qy * w, qy * qz, qx * w
    matrices = np.empty((*rotvecs.shape[:-1], 3, 3))
    matrices[..., 0, :] = np.stack([xx - yy - zz + ww, 2 * (xy - zw), 2 * (xz + yw)], axis=-1)
    matrices[..., 1, :] = np.stack([2 * (xy + zw), -xx + yy - zz + ww, 2 * (yz - xw)], axis=-1)
    matrices[..., 2, :] = np.stack([2 * (xz - yw), 2 * (yz + xw), -xx - yy + zz + ww], axis=-1)
    return matrices


def rotvecs_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """Rotation vectors [..., 3] (angles in [0, pi]) of rotation matrices [..., 3, 3] (orthonormal to rounding)."""
    matrices = np.asarray(matrices, np.float64)
    flat = matrices.reshape(-1, 3, 3)
    trace = flat[:, 0, 0] + flat[:, 1, 1] + flat[:, 2, 2]
    # The quaternion from the largest of the diagonal and the trace (Shepperd): no small number divided by another.
    largest = np.argmax(np.stack([flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2], trace], axis=-1), axis=-1)
    quaternions = np.empty((len(flat), 4))
    chosen = largest == 3
    m = flat[chosen]
    quaternions[chosen] = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1],
                                    1 + trace[chosen]], axis=-1)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        chosen = largest == i
        m = flat[chosen]
        quaternions[chosen, i] = 1 - trace[chosen] + 2 * m[:, i, i]
        quaternions[chosen, j] = m[:, j, i] + m[:, i, j]
        quaternions[chosen, k] = m[:, k, i] + m[:, i, k]
        quaternions[chosen, 3] = m[:, k, j] - m[:, j, k]
    quaternions /= np.linalg.norm(quaternions, axis=-1, keepdims=True)
    quaternions[quaternions[:, 3] < 0] *= -1  # w >= 0: the angle in [0, pi]
    angle = 2 * np.arctan2(np.linalg.norm(quaternions[:, :3], axis=-1), quaternions[:, 3])
    small = angle <= SMALL_ANGLE
    scale = np.where(small, 2 + angle**2 / 12 + 7 * angle**4 / 2880,
                     angle / np.sin(np.where(small, 1.0, angle) / 2))
    return (scale[:, None] * quaternions[:, :3]).reshape(*matrices.shape[:-2], 3)


def slerp(first: np.ndarray, second: np.ndarray, weight: np.ndarray | float) -> np.ndarray:
    """Shortest-path slerp from rotation vectors ``first`` to ``second`` [..., 3], ``weight`` broadcast over ``...``."""
    from scipy.spatial.transform import Rotation  # 0.2-0.4 s to import: when a clip is resampled, not with paak.io

    shape = np.broadcast_shapes(np.shape(first), np.shape(second), np.shape(weight) + (1,))
    r0, r1 = (Rotation.from_rotvec(np.broadcast_to(rotvec, shape).reshape(-1, 3).copy()) for rotvec in (first, second))
    delta = (r0.inv() * r1).as_rotvec() * np.broadcast_to(weight, shape[:-1]).reshape(-1, 1)
    return (r0 * Rotation.from_rotvec(delta)).as_rotvec().reshape(shape)
