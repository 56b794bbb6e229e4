"""Trilinear interpolation on a regular grid, for numpy arrays and torch tensors alike.

The scene's signed-distance lookups (``paak.scene.Scene.sdf_at``, numpy) and the placement objective's
(``paak.placement.objective.SceneField``, torch, differentiable) read the same grids the same way: one
corner rule for both, written over the operations numpy and torch share.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CORNERS = np.array([[dx, dy, dz] for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)])  # [8, 3]


def _namespace(values: Any) -> Any:
    """numpy, or torch for a tensor (imported by whoever made the tensor, so no import cost here)."""
    if type(values).__module__.startswith("torch"):
        import torch

        return torch
    return np


def corners(u: Any, shape: tuple[int, int, int]) -> tuple[Any, Any]:
    """Linear indices [..., 8] of the 8 cells around grid coordinates ``u`` [..., 3] (cell units from cell
    (0, 0, 0), clamped into the grid first) and their trilinear weights [..., 8]."""
    xp = _namespace(u)
    upper = np.asarray(shape, np.float64) - 1.0
    # Just inside the last cell, so the upper corner index stays on the grid.
    u = xp.minimum(xp.clip(u, 0.0, None), xp.asarray(upper - 1e-4, dtype=u.dtype))
    base = xp.floor(u)
    frac = u - base
    base = base.long() if xp is not np else base.astype(np.int64)
    strides = (shape[1] * shape[2], shape[2], 1)
    linear = base[..., 0] * strides[0] + base[..., 1] * strides[1] + base[..., 2]
    indices, weights = [], []
    for dx, dy, dz in CORNERS:
        indices.append(linear + int(dx * strides[0] + dy * strides[1] + dz))
        wx = frac[..., 0] if dx else 1 - frac[..., 0]
        wy = frac[..., 1] if dy else 1 - frac[..., 1]
        wz = frac[..., 2] if dz else 1 - frac[..., 2]
        weights.append(wx * wy * wz)
    return xp.stack(indices, -1), xp.stack(weights, -1)


def inside_grid(u: Any, shape: tuple[int, int, int]) -> Any:
    """[...] whether grid coordinates ``u`` [..., 3] lie within the grid's cell centres."""
    upper = np.asarray(shape, np.float64) - 1.0
    xp = _namespace(u)
    return ((u >= 0) & (u <= xp.asarray(upper, dtype=u.dtype))).all(-1)


def interpolate(flat: Any, u: Any, shape: tuple[int, int, int]) -> Any:
    """Trilinear value [...] of a grid stored flat (``flat`` [X * Y * Z]) at grid coordinates ``u`` [..., 3]."""
    indices, weights = corners(u, shape)
    return (flat[indices] * weights).sum(-1)
