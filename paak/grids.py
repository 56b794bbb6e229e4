"""The scene grids: signed distance with a sign right for non-watertight assets, classes, walkable floor.

Kept apart from ``paak.scene`` so that Open3D and libigl are imported only when grids are built, not
when they come from the cache (a saving of about 2 s on every command and at the application's start).
"""

from __future__ import annotations

import time

import igl
import numpy as np
import open3d as o3d

from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.io.scenes import SceneMesh
from paak.scene import ReportLoading

CHUNK = 1_000_000  # query points per Open3D call
EXACT_BAND_CELLS = 4.0  # cells whose coarse distance estimate is below this many cells are computed exactly
SIGN_BAND_CELLS = 1.75  # beyond this many cells (> sqrt 3) no surface lies between a cell and its coarse node
WINDING_PAD_CELLS = 2  # cells around each object's bounding box tested with the winding number
UP_NORMAL_Z = 0.5  # a floor triangle faces up when its unit normal has z above this (60 degrees)
FLOOR_CLEARANCE = 0.1  # metres above a floor surface that must be free for it to count as walkable


def compute_grids(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, int, int],
                  report: ReportLoading) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sdf, classes, floor_height) of a mesh on a grid; see docs/architecture.md, section Scene."""
    start = time.perf_counter()
    raycaster = _raycaster(mesh.vertices, mesh.faces)
    report(0.05, "coarse distances")
    udf, nearest_face = _unsigned_distance(raycaster, origin, cell, shape, report)
    classes = mesh.face_class[nearest_face].astype(np.uint8)
    del nearest_face
    report(0.7, "inside/outside by winding number")
    inside = _inside_objects(mesh, raycaster, origin, cell, udf)
    floor_top = _floor_top(mesh, origin, cell, shape)
    report(0.9, "floor")
    sdf = np.where(inside, -udf, udf)
    z = origin[2] + cell * np.arange(shape[2], dtype=np.float32)
    depth = floor_top[:, :, None] - z[None, None, :]  # NaN where there is no floor: comparisons are False
    below = depth > 0
    sdf[below] = -np.maximum(udf[below], depth[below])
    del udf, depth, below
    floor = _walkable(sdf, floor_top, origin, cell)
    report(0.99, f"grids computed in {time.perf_counter() - start:.1f} s")
    return sdf.astype(np.float32), classes, floor


def _raycaster(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """Open3D's ray and closest-point queries over these triangles."""
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    return raycaster


def _cell_centres(origin: np.ndarray, cell: float, index: tuple[np.ndarray, ...]) -> np.ndarray:
    """World positions [N, 3] float32 of cells given by index arrays."""
    return (origin + cell * np.stack(index, axis=1)).astype(np.float32)


def _closest(raycaster: o3d.t.geometry.RaycastingScene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [N] and nearest triangle [N] for points [N, 3], in chunks."""
    dist = np.empty(len(points), np.float32)
    face = np.empty(len(points), np.int32)
    for s in range(0, len(points), CHUNK):
        chunk = points[s:s + CHUNK]
        result = raycaster.compute_closest_points(o3d.core.Tensor(chunk))
        dist[s:s + CHUNK] = np.linalg.norm(result["points"].numpy() - chunk, axis=1)
        face[s:s + CHUNK] = result["primitive_ids"].numpy()
    return dist, face


def _unsigned_distance(raycaster: o3d.t.geometry.RaycastingScene, origin: np.ndarray, cell: float,
                       shape: tuple[int, int, int], report: ReportLoading) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the nearest triangle and its index on every cell.

    Exact (Open3D) on a grid twice as coarse, upsampled trilinearly; then exact again on the fine cells
    whose estimate is within EXACT_BAND_CELLS cells of a surface. The distance is 1-Lipschitz, so the
    estimate is off by at most sqrt(3) cells and every cell that matters for contact is exact.
    """
    coarse_shape = tuple(n // 2 + 1 for n in shape)
    index = np.indices(coarse_shape).reshape(3, -1)
    dist, face = _closest(raycaster, _cell_centres(origin, 2 * cell, tuple(index)))
    dist = dist.reshape(coarse_shape)
    face = face.reshape(coarse_shape)
    udf = _upsample2(dist, shape)
    nearest = face.repeat(2, 0).repeat(2, 1).repeat(2, 2)[: shape[0], : shape[1], : shape[2]]
    report(0.3, "exact distances near surfaces")
    band = np.nonzero(udf < (EXACT_BAND_CELLS + np.sqrt(3.0)) * cell)
    exact, exact_face = _closest(raycaster, _cell_centres(origin, cell, band))
    udf[band] = exact
    nearest[band] = exact_face
    return udf, nearest


def _upsample2(coarse: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Trilinear upsampling by 2 where fine index 2j is coarse node j, cropped to shape.

    Not a lookup at arbitrary points (``paak.trilinear``): at half-cell points trilinear interpolation
    separates into one averaging pass per axis, four times faster than ``scipy.ndimage.zoom(order=1)``
    (0.25 against 1.0 s on the demo's 19 M cells), which it equals to 6e-8."""
    out = coarse
    for axis, n in enumerate(shape):
        m = out.shape[axis]
        fine_shape = list(out.shape)
        fine_shape[axis] = 2 * m - 1
        fine = np.empty(fine_shape, np.float32)
        take = [slice(None)] * 3
        take[axis] = slice(0, None, 2)
        fine[tuple(take)] = out
        take[axis] = slice(1, None, 2)
        fine[tuple(take)] = 0.5 * (np.take(out, range(m - 1), axis) + np.take(out, range(1, m), axis))
        out = np.take(fine, range(n), axis) if fine.shape[axis] != n else fine
    return np.ascontiguousarray(out)


def _inside_objects(mesh: SceneMesh, raycaster: o3d.t.geometry.RaycastingScene, origin: np.ndarray,
                    cell: float, udf: np.ndarray) -> np.ndarray:
    """Cells inside any object: |generalized winding number| > 0.5 of that object's own triangles.

    The winding number is evaluated on the grid twice as coarse; a fine cell takes the sign of the coarse
    node at index (i // 2, j // 2, k // 2) unless a triangle lies between them (only possible within
    sqrt(3) cells of a surface, tested by a ray), in which case it gets its own winding number.
    """
    shape = udf.shape
    coarse_shape = tuple(n // 2 + 1 for n in shape)
    inside = _winding_inside(mesh, origin, 2 * cell, np.ones(coarse_shape, bool))
    inside = inside.repeat(2, 0).repeat(2, 1).repeat(2, 2)[: shape[0], : shape[1], : shape[2]]
    near = np.nonzero(udf < SIGN_BAND_CELLS * cell)
    index = np.stack(near, axis=1)
    offset = (index // 2 * 2 - index).astype(np.float32)
    moved = offset.any(axis=1)
    index, offset = index[moved], offset[moved]
    length = np.linalg.norm(offset, axis=1, keepdims=True)
    crossed = np.zeros(len(index), bool)
    for s in range(0, len(index), CHUNK):
        rays = np.concatenate([_cell_centres(origin, cell, tuple(index[s:s + CHUNK].T)),
                               offset[s:s + CHUNK] / length[s:s + CHUNK]], axis=1)
        hit = raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        crossed[s:s + CHUNK] = hit <= cell * length[s:s + CHUNK, 0]
    mask = np.zeros(shape, bool)
    mask[tuple(index[crossed].T)] = True
    inside[mask] = _winding_inside(mesh, origin, cell, mask)[mask]
    return inside


def _winding_inside(mesh: SceneMesh, origin: np.ndarray, cell: float, mask: np.ndarray) -> np.ndarray:
    """Inside test on the masked cells of a grid, per object over its padded bounding box only."""
    inside = np.zeros(mask.shape, bool)
    vertices = mesh.vertices.astype(np.float64)
    for o in range(len(mesh.object_names)):
        faces = mesh.object_faces(o)
        if len(faces) == 0:
            continue
        used = vertices[np.unique(faces)]
        lo = np.maximum(np.floor((used.min(axis=0) - origin) / cell).astype(int) - WINDING_PAD_CELLS, 0)
        hi = np.minimum(np.ceil((used.max(axis=0) - origin) / cell).astype(int) + WINDING_PAD_CELLS + 1,
                        np.asarray(mask.shape))
        box = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
        local = np.nonzero(mask[box])
        if len(local[0]) == 0:
            continue
        queries = origin + cell * (np.stack(local, axis=1) + lo)
        winding = igl.fast_winding_number(vertices, faces, queries)
        view = inside[box]
        view[local] |= np.abs(winding) > 0.5
    return inside


def _floor_top(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, int, int]) -> np.ndarray:
    """Height [X, Y] of the highest up-facing floor-class surface over each column centre (NaN: none)."""
    floor_ids = [CLASS_INDEX[name] for name in FLOOR_CLASSES]
    v = mesh.vertices.astype(np.float64)
    tri = v[mesh.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1)
    up = np.isin(mesh.face_class, floor_ids) & (normals[:, 2] > UP_NORMAL_Z * np.maximum(length, 1e-30))
    top = np.full(shape[:2], np.nan, np.float32)
    if not up.any():
        return top
    raycaster = _raycaster(mesh.vertices, mesh.faces[up])
    start_z = origin[2] + cell * shape[2]
    ix, iy = np.indices(shape[:2]).reshape(2, -1)
    rays = np.zeros((len(ix), 6), np.float32)
    rays[:, 0] = origin[0] + cell * ix
    rays[:, 1] = origin[1] + cell * iy
    rays[:, 2] = start_z
    rays[:, 5] = -1.0
    hit = raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    top[ix, iy] = np.where(np.isfinite(hit), start_z - hit, np.nan)
    return top


def _walkable(sdf: np.ndarray, floor_top: np.ndarray, origin: np.ndarray, cell: float) -> np.ndarray:
    """Floor top where the first cell at least FLOOR_CLEARANCE above it is free space, else NaN."""
    top = np.nan_to_num(floor_top, nan=origin[2])
    k = np.ceil((top + FLOOR_CLEARANCE - origin[2]) / cell).astype(np.int64)
    k = np.clip(k, 0, sdf.shape[2] - 1)
    ix, iy = np.indices(floor_top.shape)
    free = sdf[ix, iy, k] > 0
    return np.where(free & np.isfinite(floor_top), floor_top, np.nan).astype(np.float32)
