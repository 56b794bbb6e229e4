"""Trilinear interpolation on a regular grid, for numpy arrays and torch tensors alike.

The scene's signed-distance lookups (``paak.scene.Scene.sdf_at``, numpy) and the placement objective's
(``paak.placement.objective.SceneField``, torch, with the gradient beside the value) read the same grids the
same way: one corner rule for both, written over the operations numpy and torch share.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CORNERS = np.array([[dx, dy, dz] for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)])  # [8, 3]: 4 dx + 2 dy + dz


def _namespace(values: Any) -> Any:
    """numpy, or torch for a tensor (imported by whoever made the tensor, so no import cost here)."""
    if type(values).__module__.startswith("torch"):
        import torch

        return torch
    return np


def corners(u: Any, shape: tuple[int, int, int]) -> tuple[Any, Any]:
    """Linear indices [..., 8] of the 8 cells around grid coordinates ``u`` [..., 3] (cell units from cell
    (0, 0, 0), clamped into the grid first), in ``CORNERS`` order, and the fractions [..., 3] of ``u`` between
    the first corner and the last."""
    xp = _namespace(u)
    upper = np.asarray(shape, np.float64) - 1.0
    # Just inside the last cell, so the upper corner index stays on the grid.
    u = xp.minimum(xp.clip(u, 0.0, None), xp.asarray(upper - 1e-4, dtype=u.dtype))
    base = xp.floor(u)
    fraction = u - base
    base = base.long() if xp is not np else base.astype(np.int64)
    strides = (shape[1] * shape[2], shape[2], 1)
    linear = base[..., 0] * strides[0] + base[..., 1] * strides[1] + base[..., 2]
    offsets = xp.asarray(CORNERS @ np.array(strides))
    return linear[..., None] + offsets, fraction


def blend(values: Any, fraction: Any, derivatives: bool = False) -> tuple[Any, ...]:
    """The trilinear value [...] of corner values [..., 8] (``CORNERS`` order) at fractions [..., 3], and if
    asked its derivatives [...] along x, y and z (per cell)."""
    fx, fy, fz = fraction[..., 0:1], fraction[..., 1:2], fraction[..., 2:3]
    low_x, high_x = values[..., :4], values[..., 4:]  # each [..., 4] at 2 dy + dz
    along_x = high_x - low_x
    blended = _bilinear(low_x + fx * along_x, fy, fz, derivatives)
    if not derivatives:
        return blended
    return blended[0], _bilinear(along_x, fy, fz, False)[0], *blended[1:]


def _bilinear(values: Any, fy: Any, fz: Any, derivatives: bool) -> tuple[Any, ...]:
    """The bilinear value [...] of corner values [..., 4] (at 2 dy + dz) at fractions fy, fz [..., 1], and if
    asked its derivatives [...] along y and z."""
    low_y, high_y = values[..., :2], values[..., 2:]
    along_y = high_y - low_y  # [..., 2] at dz
    at_y = low_y + fy * along_y
    along_z = at_y[..., 1] - at_y[..., 0]
    value = at_y[..., 0] + fz[..., 0] * along_z
    if not derivatives:
        return (value,)
    return value, along_y[..., 0] + fz[..., 0] * (along_y[..., 1] - along_y[..., 0]), along_z


def inside_grid(u: Any, shape: tuple[int, int, int]) -> Any:
    """[...] whether grid coordinates ``u`` [..., 3] lie within the grid's cell centres."""
    upper = np.asarray(shape, np.float64) - 1.0
    xp = _namespace(u)
    return ((u >= 0) & (u <= xp.asarray(upper, dtype=u.dtype))).all(-1)


def interpolate(flat: Any, u: Any, shape: tuple[int, int, int]) -> Any:
    """Trilinear value [...] of a grid stored flat (``flat`` [X * Y * Z]) at grid coordinates ``u`` [..., 3]."""
    indices, fraction = corners(u, shape)
    return blend(flat[indices], fraction)[0]


def interpolate_growing(flat: Any, points: Any, origin: Any, cell: float, bounds: tuple[Any, Any],
                        shape: tuple[int, int, int]) -> Any:
    """Trilinear value [...] of a distance grid stored flat at world points [..., 3]: inside the box of its cell
    centres (``bounds``: low and high corner), the interpolation; outside, the value at the box's nearest point
    plus the distance to it (a distance grows at most that fast)."""
    xp = _namespace(points)
    low, high = bounds
    within = xp.minimum(xp.maximum(points, low), high)
    outside = points - within
    return interpolate(flat, (within - origin) / cell, shape) + xp.sqrt((outside * outside).sum(-1))
