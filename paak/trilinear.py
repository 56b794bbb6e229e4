"""Trilinear interpolation on a regular grid, in numpy, with its gradient beside the value.

The scene's signed-distance lookups (``paak.scene.Scene.sdf_at``, the metrics) and the placement objective's
(``paak.placement.objective.SceneField``, whose refinement needs the gradient) read the same grids the same way:
one corner rule for both. Corners come first (``[8, ...]``, ``[3, ...]`` for the fractions): each corner's values
are then one contiguous array, which made the objective's lookups three times faster than corners last.
"""

from __future__ import annotations

import numpy as np

CORNERS = np.array([[dx, dy, dz] for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)])  # [8, 3]: 4 dx + 2 dy + dz


def corners(u: np.ndarray, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Linear indices [8, ...] of the 8 cells around grid coordinates ``u`` [..., 3] (cell units from cell
    (0, 0, 0), clamped into the grid first), in ``CORNERS`` order, and the fractions [3, ...] of ``u`` between
    the first corner and the last."""
    upper = np.asarray(shape, np.float64) - 1.0
    # Just inside the last cell, so the upper corner index stays on the grid.
    u = np.minimum(np.maximum(u, 0.0), np.asarray(upper - 1e-4, dtype=u.dtype))
    base = np.floor(u)
    fraction = np.moveaxis(u - base, -1, 0)
    cells = base.astype(np.int64)
    strides = (shape[1] * shape[2], shape[2], 1)
    linear = cells[..., 0] * strides[0] + cells[..., 1] * strides[1] + cells[..., 2]
    offsets = CORNERS @ np.array(strides)
    return linear + offsets.reshape(8, *[1] * linear.ndim), fraction


def blend(values: np.ndarray, fraction: np.ndarray, derivatives: bool = False) -> tuple[np.ndarray, ...]:
    """The trilinear value [...] of corner values [8, ...] (``CORNERS`` order) at fractions [3, ...], and if
    asked its derivatives [...] along x, y and z (per cell)."""
    fx, fy, fz = fraction
    low_x, high_x = values[:4], values[4:]  # each [4, ...] at 2 dy + dz
    along_x = high_x - low_x
    blended = _bilinear(low_x + fx * along_x, fy, fz, derivatives)
    if not derivatives:
        return blended
    return blended[0], _bilinear(along_x, fy, fz, False)[0], *blended[1:]


def _bilinear(values: np.ndarray, fy: np.ndarray, fz: np.ndarray, derivatives: bool) -> tuple[np.ndarray, ...]:
    """The bilinear value [...] of corner values [4, ...] (at 2 dy + dz) at fractions fy, fz [...], and if asked
    its derivatives [...] along y and z."""
    low_y, high_y = values[:2], values[2:]
    along_y = high_y - low_y  # [2, ...] at dz
    at_y = low_y + fy * along_y
    along_z = at_y[1] - at_y[0]
    value = at_y[0] + fz * along_z
    if not derivatives:
        return (value,)
    return value, along_y[0] + fz * (along_y[1] - along_y[0]), along_z


def inside_grid(u: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """[...] whether grid coordinates ``u`` [..., 3] lie within the grid's cell centres."""
    upper = np.asarray(np.asarray(shape, np.float64) - 1.0, dtype=u.dtype)
    inside = (u[..., 0] >= 0) & (u[..., 0] <= upper[0])  # axis by axis: numpy's all() over 3 values is slow
    for axis in (1, 2):
        inside &= (u[..., axis] >= 0) & (u[..., axis] <= upper[axis])
    return inside


def interpolate(flat: np.ndarray, u: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Trilinear value [...] of a grid stored flat (``flat`` [X * Y * Z]) at grid coordinates ``u`` [..., 3]."""
    indices, fraction = corners(u, shape)
    return blend(flat[indices], fraction)[0]


def interpolate_growing(flat: np.ndarray, points: np.ndarray, origin: np.ndarray, cell: float,
                        bounds: tuple[np.ndarray, np.ndarray], shape: tuple[int, int, int]) -> np.ndarray:
    """Trilinear value [...] of a distance grid stored flat at world points [..., 3]: inside the box of its cell
    centres (``bounds``: low and high corner), the interpolation; outside, the value at the box's nearest point
    plus the distance to it (a distance grows at most that fast)."""
    low, high = bounds
    # Axis by axis: an elementwise operation of [..., 3] with [3] is three times slower than three on [...].
    u = np.empty(points.shape, np.result_type(points, origin))
    squares = []
    for axis in range(3):
        within = np.minimum(np.maximum(points[..., axis], low[axis]), high[axis])
        outside = points[..., axis] - within
        squares.append(outside * outside)
        np.divide(within - origin[axis], cell, out=u[..., axis])
    growth = squares[0] + squares[1] + squares[2]  # in the order a sum over the last axis adds them
    return interpolate(flat, u, shape) + np.sqrt(growth)
