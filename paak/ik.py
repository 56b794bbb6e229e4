"""Analytic two-bone inverse kinematics (the touch-up's legs and arms) and the angle of a rotation."""

from __future__ import annotations

import numpy as np

from paak.transforms import unit


def _frame(axis: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] with columns (axis, normal, axis x normal); ``normal`` is orthogonal to it."""
    return np.stack([axis, normal, np.cross(axis, normal)], axis=-1)


def two_bone_ik(root: np.ndarray, mid: np.ndarray, end: np.ndarray, target: np.ndarray,
                fallback_normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic two-bone IK, vectorised over ``...``: rotations [..., 3, 3] of the upper bone about ``root`` and of
    the lower bone about the new middle joint, and the new middle joint [..., 3], that bring ``end`` onto
    ``target`` (as near as the bone lengths allow) with the bending plane kept: its normal is the old one
    made orthogonal to the root-target line (exactly the old plane when the target lies in it), and the middle
    joint bends to the same side. ``fallback_normal`` [..., 3] is the bending normal of a straight limb."""
    upper, lower = np.linalg.norm(mid - root, axis=-1), np.linalg.norm(end - mid, axis=-1)
    normal = np.cross(mid - root, end - root)
    straight = np.linalg.norm(normal, axis=-1) < 1e-6 * np.maximum(upper * (upper + lower), 1e-12)
    normal = unit(np.where(straight[..., None], fallback_normal, normal))
    reach = target - root
    distance = np.clip(np.linalg.norm(reach, axis=-1), np.abs(upper - lower) + 1e-9, upper + lower - 1e-9)
    toward = unit(reach)
    new_normal = normal - np.sum(normal * toward, axis=-1, keepdims=True) * toward
    # A target on the old normal's line leaves no plane to keep: any normal orthogonal to the reach will do.
    lost = np.linalg.norm(new_normal, axis=-1) < 1e-6
    spare = np.cross(toward, np.where(np.abs(toward[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    new_normal = unit(np.where(lost[..., None], spare, new_normal))
    cos_bend = np.clip((upper**2 + distance**2 - lower**2) / (2 * upper * distance), -1.0, 1.0)
    sideways = np.cross(toward, new_normal)  # in the plane, toward the side the middle joint bends to
    new_mid = root + upper[..., None] * (cos_bend[..., None] * toward
                                         + np.sqrt(1 - cos_bend**2)[..., None] * sideways)
    upper_rotation = _frame(unit(new_mid - root), new_normal) @ np.swapaxes(_frame(unit(mid - root), normal),
                                                                            -1, -2)
    turned_lower = np.einsum("...ab,...b->...a", upper_rotation, end - mid)
    new_end = root + toward * distance[..., None]
    lower_rotation = (_frame(unit(new_end - new_mid), new_normal)
                      @ np.swapaxes(_frame(unit(turned_lower), new_normal), -1, -2))
    return upper_rotation, lower_rotation, new_mid


def rotation_angles(matrices: np.ndarray) -> np.ndarray:
    """Angle in radians [...] of rotation matrices [..., 3, 3]."""
    trace = np.trace(matrices, axis1=-2, axis2=-1)
    return np.arccos(np.clip((trace - 1) / 2, -1.0, 1.0))
