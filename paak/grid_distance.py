"""Exact distances on one level of the grids' pyramid: the level's nodes, and the distance from them to a group
of the scene's triangles with that triangle's class, by Open3D's closest-point queries or, for triangles in
planes across an axis (modelled walls and floors), by in-plane tables.

The floor below ``paak.grids``, which builds the pyramid coarse to fine from these answers (docs/architecture.md,
Scene). Open3D is imported with this module, so only when grids are built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from paak.classes import CLASS_INDEX
from paak.io.scene_mesh import SceneMesh
from paak.open3d_import import import_open3d
from paak.parallel import chunks, map_on_threads

import_open3d()  # without its machine-learning package and Plotly viewer (paak.open3d_import)
import open3d as o3d  # noqa: E402 (after import_open3d)

ARCHITECTURE_CLASSES = ("wall", "floor", "ceiling", "stairs", "column", "beam")  # a group of their own for distances
PLANE_TOLERANCE = 1e-6  # metres: a triangle whose corners differ no more along an axis lies in a plane across it


@dataclass(frozen=True)
class GridLevel:
    """One level of the pyramid: node (i, j, k) at origin + cell * (i, j, k)."""

    origin: np.ndarray
    cell: float
    shape: tuple[int, int, int]

    def coarser(self) -> GridLevel:
        """The level above: node j there is node 2j here, and it covers this grid."""
        nx, ny, nz = (n // 2 + 1 for n in self.shape)
        return GridLevel(self.origin, 2 * self.cell, (nx, ny, nz))

    def centres(self, index: np.ndarray) -> np.ndarray:
        """World positions [N, 3] float32 of nodes given by flat (C-order) indices [N] or by index [3, N]."""
        if index.ndim == 1:
            index = np.stack(np.unravel_index(index, self.shape))
        out = np.empty((index.shape[1], 3), np.float32)
        for axis in range(3):
            out[:, axis] = self.origin[axis] + self.cell * index[axis]
        return out



def raycasting_scene(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """Open3D's ray and closest-point queries over these triangles."""
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    return raycaster


ExactDistance = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""Flat indices [N] of a level's nodes -> (exact distance [N] float32 to a group's triangles, their class [N] uint8)."""


@dataclass(frozen=True)
class Triangles:
    """A group of the scene's triangles for Open3D's closest-point queries, and the class of each."""

    raycaster: o3d.t.geometry.RaycastingScene
    face_class: np.ndarray  # [F of the group] uint8

    def exact(self, grid: GridLevel, reach: float) -> ExactDistance:
        """The exact distance at nodes of ``grid``, by a query per node (``reach`` does not matter)."""
        return lambda flat: query_closest(self, grid, flat)


def triangle_groups(mesh: SceneMesh) -> list[Triangles | PlanarTriangles]:
    """The architecture's triangles in planes across an axis, its others, and the rest (each group that has any).

    Walls and floors bound the room, furniture stands apart from them: most cells near a surface are near
    only one of the groups, and a query over one group's triangles costs about half of one over all of them
    (measured, demo room). Modelled walls and floors are mostly axis-aligned boxes: their distance comes from
    in-plane tables (``PlanarTriangles``), about an eighth of the cost of Open3D's queries (demo room)."""
    architecture = np.isin(mesh.face_class, [CLASS_INDEX[name] for name in ARCHITECTURE_CLASSES])
    planar = _plane_axis(mesh.vertices[mesh.faces].astype(np.float64)) >= 0  # as PlanarTriangles tests them
    groups: list[Triangles | PlanarTriangles] = []
    if (architecture & planar).any():
        chosen = architecture & planar
        groups.append(PlanarTriangles(mesh.vertices[mesh.faces[chosen]], mesh.face_class[chosen].astype(np.uint8)))
    groups += [Triangles(raycasting_scene(mesh.vertices, mesh.faces[chosen]), mesh.face_class[chosen].astype(np.uint8))
               for chosen in (architecture & ~planar, ~architecture) if chosen.any()]
    return groups


def query_closest(triangles: Triangles, grid: GridLevel, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [N] float32 to the nearest triangle and its class [N] at grid nodes of flat indices [N]."""

    def query(part: slice) -> tuple[np.ndarray, np.ndarray]:
        points = grid.centres(flat[part])
        result = triangles.raycaster.compute_closest_points(o3d.core.Tensor(points))
        distance = np.linalg.norm(result["points"].numpy() - points, axis=1)
        return distance, triangles.face_class[result["primitive_ids"].numpy()]

    results = map_on_threads(query, chunks(len(flat)))
    return (np.concatenate([np.zeros(0, np.float32), *(r[0] for r in results)]),
            np.concatenate([np.zeros(0, np.uint8), *(r[1] for r in results)]))


def _plane_axis(triangles: np.ndarray) -> np.ndarray:
    """[T] the first axis along which each triangle's corners ([T, 3, 3]) agree within PLANE_TOLERANCE, else -1."""
    flat = np.ptp(triangles, axis=1) <= PLANE_TOLERANCE
    return np.where(flat.any(axis=1), np.argmax(flat, axis=1), -1)


@dataclass(frozen=True)
class _Plane:
    """The triangles of a group lying in the plane ``axis`` = ``value``, in that plane's coordinates: the pairs of
    them that make up an axis-aligned rectangle (the faces of boxes) as rectangles, the others as they are."""

    axis: int
    value: float
    corners: np.ndarray  # [T, 3, 2] float64: each triangle's corners along the two other axes, in order
    classes: np.ndarray  # [T] uint8
    rectangles: np.ndarray  # [R, 2, 2] float64: each rectangle's low and high corner
    rectangle_classes: np.ndarray  # [R] uint8


def _plane(axis: int, value: float, corners: np.ndarray, classes: np.ndarray) -> _Plane:
    """The triangles (corners [T, 3, 2], classes [T]) in a plane, those in pairs making rectangles as rectangles."""
    pairs = _rectangle_pairs(corners, classes)
    paired = np.zeros(len(corners), bool)
    paired[pairs.reshape(-1)] = True
    first = corners[pairs[:, 0]]
    rectangles = np.stack([first.min(axis=1), first.max(axis=1)], axis=1)
    return _Plane(axis, value, corners[~paired], classes[~paired], rectangles, classes[pairs[:, 0]])


def _rectangle_pairs(corners: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """Pairs [R, 2] of triangles (corners [T, 3, 2]) of a class that together are an axis-aligned rectangle: each
    has three corners of the same bounding box, and the box corners they leave out are opposite ones."""
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    at_lo = np.abs(corners - lo[:, None]) <= PLANE_TOLERANCE
    at_hi = np.abs(corners - hi[:, None]) <= PLANE_TOLERANCE
    code = 2 * at_hi[..., 0] + at_hi[..., 1]  # [T, 3]: which corner of its box each corner is, 0 to 3
    on_box = (at_lo | at_hi).all(axis=(1, 2)) & np.all(hi - lo > PLANE_TOLERANCE, axis=1)
    distinct = (code[:, 0] != code[:, 1]) & (code[:, 1] != code[:, 2]) & (code[:, 0] != code[:, 2])
    left_out = 6 - code.sum(axis=1)  # the box corner a triangle leaves out (the codes sum to 6)
    candidates = np.flatnonzero(on_box & distinct)
    if not len(candidates):
        return np.zeros((0, 2), np.int64)
    key = np.column_stack([np.rint(np.concatenate([lo, hi], axis=1) / PLANE_TOLERANCE), classes])[candidates]
    group = np.unique(key, axis=0, return_inverse=True)[1].reshape(-1)
    pairs: list[tuple[int, int]] = []
    for g in range(group.max() + 1):
        members = candidates[group == g]
        for corner in (0, 1):  # opposite corners: 0 and 3, 1 and 2
            pairs += zip(members[left_out[members] == corner], members[left_out[members] == 3 - corner],
                         strict=False)
    return np.array(pairs, np.int64).reshape(-1, 2)


@dataclass(frozen=True)
class _PlaneTable:
    """A plane's triangles on one level: nodes ``lo`` to ``hi`` (exclusive, [3] each) hold every node within the
    reach of them, ``across`` their squared distance to the plane along its axis, ``in_plane`` the squared
    distance to the nearest triangle within the plane (inf: beyond the reach) and ``classes`` its class."""

    axis: int
    lo: np.ndarray
    hi: np.ndarray
    across: np.ndarray  # [hi - lo along the axis] float32
    in_plane: np.ndarray  # [hi - lo along the other two axes] float32
    classes: np.ndarray  # as in_plane, uint8


class PlanarTriangles:
    """Triangles each in a plane across an axis (walls, floors): the distance from a node to a plane's
    triangles is the hypotenuse of its distance to the plane and, within the plane, to the nearest of them.

    The in-plane part is tabulated once per level on the plane's nodes (2D), the distance across the plane
    once per layer: the band's nodes then cost an addition and a comparison each per plane near them, instead
    of a search per node. The tables reach as far as the level asks; the few nodes found farther than that
    (their estimate was low) are queried from Open3D."""

    def __init__(self, triangles: np.ndarray, classes: np.ndarray) -> None:
        """``triangles`` [T, 3, 3] with ``_plane_axis`` >= 0, and their classes [T] uint8."""
        triangles = triangles.astype(np.float64)
        axis = _plane_axis(triangles)
        assert np.all(axis >= 0), "a triangle in no plane across an axis"
        value = triangles[np.arange(len(triangles)), :, axis].mean(axis=1)
        self.planes: list[_Plane] = []
        for a in range(3):
            others = [b for b in range(3) if b != a]
            in_axis = axis == a
            keys, plane_of = np.unique(np.rint(value[in_axis] / PLANE_TOLERANCE), return_inverse=True)
            for p in range(len(keys)):
                chosen = np.flatnonzero(in_axis)[plane_of == p]
                self.planes.append(_plane(a, float(value[chosen].mean()), triangles[chosen][:, :, others],
                                          classes[chosen]))
        vertices = triangles.reshape(-1, 3).astype(np.float32)
        self.fallback = Triangles(raycasting_scene(vertices, np.arange(len(vertices)).reshape(-1, 3)), classes)

    def exact(self, grid: GridLevel, reach: float) -> ExactDistance:
        """The exact distance at nodes of ``grid``: from the tables within ``reach`` metres, else by a query."""
        tables = [_plane_table(plane, grid, reach) for plane in self.planes]

        def closest(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if not len(flat):
                return np.zeros(0, np.float32), np.zeros(0, np.uint8)
            per_row = grid.shape[1] * grid.shape[2]
            rows = slice(int(flat.min()) // per_row, int(flat.max()) // per_row + 1)
            squared, classes = _planes_on_rows(tables, grid, rows)
            local = flat - rows.start * per_row
            distance, found_class = np.sqrt(squared.reshape(-1)[local]), classes.reshape(-1)[local]
            farther = np.flatnonzero(~(distance <= reach))  # the tables hold every triangle within the reach
            distance[farther], found_class[farther] = query_closest(self.fallback, grid, flat[farther])
            return distance, found_class

        return closest


def _plane_table(plane: _Plane, grid: GridLevel, reach: float) -> _PlaneTable:
    """A plane's distance tables on a level, over the nodes within ``reach`` of its triangles."""
    others = [b for b in range(3) if b != plane.axis]
    origin, shape = grid.origin[others], np.asarray(grid.shape)[others]
    extent = np.concatenate([plane.corners.reshape(-1, 2), plane.rectangles.reshape(-1, 2)])
    lo, hi = _node_range(extent.min(axis=0), extent.max(axis=0), reach, origin, grid.cell, shape)
    in_plane = np.full(hi - lo, np.inf, np.float64)
    classes = np.zeros(hi - lo, np.uint8)
    primitives = [(triangle.min(axis=0), triangle.max(axis=0), partial(_squared_distance_in_plane, triangle), c)
                  for triangle, c in zip(plane.corners, plane.classes, strict=True)]
    primitives += [(low, high, partial(_squared_distance_to_rectangle, low, high), c)
                   for (low, high), c in zip(plane.rectangles, plane.rectangle_classes, strict=True)]
    for low, high, squared_distance, primitive_class in primitives:
        start, stop = _node_range(low, high, reach, origin, grid.cell, shape)
        u = (origin[0] + grid.cell * np.arange(start[0], stop[0]))[:, None]
        v = (origin[1] + grid.cell * np.arange(start[1], stop[1]))[None, :]
        part = (slice(start[0] - lo[0], stop[0] - lo[0]), slice(start[1] - lo[1], stop[1] - lo[1]))
        squared = squared_distance(u, v)
        nearer = squared < in_plane[part]
        in_plane[part][nearer] = squared[nearer]
        classes[part][nearer] = primitive_class
    value = np.array([plane.value])
    (first,), (stop_across,) = _node_range(value, value, reach, grid.origin[[plane.axis]], grid.cell,
                                           np.asarray(grid.shape)[[plane.axis]])
    across = grid.origin[plane.axis] + grid.cell * np.arange(first, stop_across) - plane.value
    box_lo, box_hi = np.insert(lo, plane.axis, first), np.insert(hi, plane.axis, stop_across)
    return _PlaneTable(plane.axis, box_lo, box_hi, (across * across).astype(np.float32),
                       in_plane.astype(np.float32), classes)


def _node_range(lo: np.ndarray, hi: np.ndarray, reach: float, origin: np.ndarray, cell: float,
                shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index ranges [start, stop) of the nodes with coordinates lo - reach to hi + reach in each axis, within
    the grid, and a node more on either side: rounding never leaves one out."""
    start = np.floor((lo - reach - origin) / cell).astype(np.int64) - 1
    stop = np.ceil((hi + reach - origin) / cell).astype(np.int64) + 2
    return np.clip(start, 0, shape), np.clip(stop, 0, shape)


def _squared_distance_in_plane(triangle: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Squared distance [U, V] from the points (u [U, 1], v [1, V]) to a triangle ([3, 2] corners) in their
    plane: 0 inside it, else to the nearest of its edges (a degenerate triangle has no inside)."""
    nearest = np.full(np.broadcast_shapes(u.shape, v.shape), np.inf)
    sides = []
    for (pu, pv), (qu, qv) in zip(triangle, np.roll(triangle, -1, axis=0), strict=True):
        eu, ev = qu - pu, qv - pv
        wu, wv = u - pu, v - pv
        length2 = eu * eu + ev * ev
        t = np.clip((wu * eu + wv * ev) / length2, 0.0, 1.0) if length2 > 0 else np.zeros_like(nearest)
        du, dv = wu - t * eu, wv - t * ev
        np.minimum(nearest, du * du + dv * dv, out=nearest)
        sides.append(eu * wv - ev * wu)  # > 0: left of the edge
    (au, av), (bu, bv), (cu, cv) = triangle
    area = (bu - au) * (cv - av) - (bv - av) * (cu - au)  # twice the signed area
    if area != 0:
        inside = np.logical_and.reduce([side * area >= 0 for side in sides])
        nearest[inside] = 0.0
    return nearest


def _squared_distance_to_rectangle(low: np.ndarray, high: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Squared distance [U, V] from the points (u [U, 1], v [1, V]) to an axis-aligned rectangle in their plane."""
    du = np.maximum(np.maximum(low[0] - u, u - high[0]), 0.0)
    dv = np.maximum(np.maximum(low[1] - v, v - high[1]), 0.0)
    return du * du + dv * dv


def _planes_on_rows(tables: list[_PlaneTable], grid: GridLevel, rows: slice) -> tuple[np.ndarray, np.ndarray]:
    """Squared distance [rows, Y, Z] float32 to the nearest of the planes' triangles (inf: beyond their tables)
    and its class, on these rows of a level."""
    shape = (rows.stop - rows.start, *grid.shape[1:])
    squared = np.full(shape, np.inf, np.float32)
    classes = np.zeros(shape, np.uint8)
    rows_lo, rows_hi = np.array([rows.start, 0, 0]), np.array([rows.stop, *grid.shape[1:]])
    boxes_lo = np.array([table.lo for table in tables]).reshape(-1, 3)
    boxes_hi = np.array([table.hi for table in tables]).reshape(-1, 3)
    crossing = np.all(np.minimum(boxes_hi, rows_hi) > np.maximum(boxes_lo, rows_lo), axis=1)  # one test for all planes
    for t in np.flatnonzero(crossing):
        table = tables[t]
        lo, hi = np.maximum(table.lo, rows_lo), np.minimum(table.hi, rows_hi)
        a = table.axis
        others = [b for b in range(3) if b != a]
        across = table.across[lo[a] - table.lo[a]:hi[a] - table.lo[a]]
        part = tuple(slice(lo[b] - table.lo[b], hi[b] - table.lo[b]) for b in others)
        layer = [1, 1, 1]
        layer[a] = len(across)
        plane_shape = list(hi - lo)
        plane_shape[a] = 1
        candidate = across.reshape(layer) + table.in_plane[part].reshape(plane_shape)
        target = tuple(slice(lo[b] - rows_lo[b], hi[b] - rows_lo[b]) for b in range(3))
        nearer = candidate < squared[target]
        np.copyto(squared[target], candidate, where=nearer)
        np.copyto(classes[target], table.classes[part].reshape(plane_shape), where=nearer)
    return squared, classes
