"""The scene grids: signed distance with a sign right for non-watertight assets, classes, walkable floor.

Kept apart from ``paak.scene`` so that Open3D and libigl are imported only when grids are built, not
when they come from the cache (a saving of about 2 s on every command and at the application's start).

Built coarse to fine on a pyramid of grids (each level's cells twice the size of the next): exact
queries follow the surfaces, not the volume, so empty space costs little (docs/architecture.md, Scene).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.io.scene_mesh import SceneMesh
from paak.open3d_import import import_open3d
from paak.parallel import chunks, map_on_threads
from paak.progress import ReportLoading
from paak.winding import WindingObjects

import_open3d()  # without its machine-learning package and Plotly viewer (paak.open3d_import)
import open3d as o3d  # noqa: E402 (after import_open3d)

SLAB_CELLS = 1_000_000  # cells of a level searched for band nodes at a time: index arrays stay small
EXACT_BAND_CELLS = 4.0  # fine cells this many cells or less from a surface have their exact distance
COARSE_LEVELS = 2  # the coarsest grid's cells are 2**COARSE_LEVELS fine cells: exact distance everywhere
SIGN_BAND_CELLS = 1.75  # beyond this many cells (> sqrt 3) no surface lies between a cell and its parent node
CLEAR_MARGIN = 1e-5  # metres: a segment this much shorter than an end's distance to the surface needs no ray
# metres: a node this near a surface has no sign to give (its winding number is about a half, and a ray to it may
# or may not hit the surface it lies on, by rounding): far above float32 rounding of room coordinates (1e-6 m)
SURFACE_TOLERANCE = 1e-4
# |winding number| this near a half: the node lies on a surface or in the opening of an open shell (a box without its
# bottom, its rim on a node), and gives no sign to its neighbours either
DOUBTFUL_WINDING = 0.05
FARTHER_MARGIN = 1e-3  # metres: a group's bound must beat the nearest so far by this to skip its query (Open3D: 8e-5 m)
ARCHITECTURE_CLASSES = ("wall", "floor", "ceiling", "stairs", "column", "beam")  # a group of their own for distances
UP_NORMAL_Z = 0.5  # a floor triangle faces up when its unit normal has z above this (60 degrees)
FLOOR_SKIN = 0.04  # metres below a floor top where cells keep their exact distance and class (feet sink that far)
FLOOR_CLEARANCE = 0.1  # metres above a floor surface that must be free for it to count as walkable
FOOT_WIDTH = 0.1  # metres: a floor narrower than this in either direction is no place to stand
LEVEL_STEP = 0.02  # metres: neighbouring floor within this height of a cell's is the same floor
STOREY = 3.0  # metres: without stairs, a floor this far above the lowest is no floor to stand on
STAIRS = [CLASS_INDEX["stairs"]]
COARSEST_REACH = 2.0  # metres: the coarsest level's planar tables reach this far, Open3D answers beyond (demo: 0.2 %)
PLANE_TOLERANCE = 1e-6  # metres: a triangle whose corners differ no more along an axis lies in a plane across it


def _slabs(shape: tuple[int, ...]) -> list[slice]:
    """Consecutive row ranges along the first axis of about SLAB_CELLS cells, each starting on an even row."""
    per_row = int(np.prod(shape[1:]))
    rows = max(2, SLAB_CELLS // per_row // 2 * 2)
    return [slice(start, min(start + rows, shape[0])) for start in range(0, shape[0], rows)]


def _band(slab: np.ndarray, limit: float, deep: np.ndarray | None) -> np.ndarray:
    """The flat indices in a slab (starting on an even row) of the cells below ``limit``, without the nodes of the
    level above (even in all three axes: exact and signed there already) and the cells that ``deep`` marks."""
    chosen = slab < np.float64(limit)  # compared in float64: a limit rounded to float32 could move the band
    chosen[::2, ::2, ::2] = False
    if deep is not None:
        chosen &= ~deep
    return np.flatnonzero(chosen)


@dataclass(frozen=True)
class _Grid:
    """One level of the pyramid: node (i, j, k) at origin + cell * (i, j, k)."""

    origin: np.ndarray
    cell: float
    shape: tuple[int, int, int]

    def coarser(self) -> _Grid:
        """The level above: node j there is node 2j here, and it covers this grid."""
        nx, ny, nz = (n // 2 + 1 for n in self.shape)
        return _Grid(self.origin, 2 * self.cell, (nx, ny, nz))

    def centres(self, index: np.ndarray) -> np.ndarray:
        """World positions [N, 3] float32 of nodes given by flat (C-order) indices [N] or by index [3, N]."""
        if index.ndim == 1:
            index = np.stack(np.unravel_index(index, self.shape))
        out = np.empty((index.shape[1], 3), np.float32)
        for axis in range(3):
            out[:, axis] = self.origin[axis] + self.cell * index[axis]
        return out


def compute_grids(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, int, int],
                  report: ReportLoading, exact_signs: bool = False
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sdf, classes, floor_height, floor_top) of a mesh on a grid; see docs/architecture.md, section Scene.

    ``exact_signs``: every node near a surface gets its own winding number instead of a sign copied from the
    level above (slower: the path taken when the grids fail their self-check, ``paak.grid_check``)."""
    start = time.perf_counter()
    raycaster = _raycaster(mesh.vertices, mesh.faces)  # for the signs' rays
    pyramid = [_Grid(np.asarray(origin, np.float64), cell, shape)]
    for _ in range(COARSE_LEVELS):
        pyramid.append(pyramid[-1].coarser())
    floor_top = _floor_top(mesh, origin, cell, shape)
    below_floor = _BelowFloor(floor_top.astype(np.float64), origin[2] + cell * np.arange(shape[2], dtype=np.float32))
    report(0.05, "distances")
    distances, classes = _unsigned_distances(_triangle_groups(mesh), pyramid, below_floor, report)
    report(0.6, "inside/outside by winding number")
    inside = _inside_objects(mesh, raycaster, pyramid, distances, below_floor, exact_signs)
    sdf = distances[0]
    del distances
    _negate_inside(sdf, inside)
    del inside
    report(0.9, "floor")
    below_floor.apply(sdf)
    floor = _walkable(sdf, standable(floor_top, cell, bool(np.isin(mesh.face_class, STAIRS).any())), origin, cell)
    report(0.99, f"grids computed in {time.perf_counter() - start:.1f} s")
    return sdf, classes, floor, floor_top


def _negate_inside(sdf: np.ndarray, inside: np.ndarray) -> None:
    """sdf = -sdf where ``inside``, in place, slab by slab on the threads."""
    map_on_threads(lambda rows: np.negative(sdf[rows], out=sdf[rows], where=inside[rows]), _slabs(sdf.shape))


def _raycaster(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """Open3D's ray and closest-point queries over these triangles."""
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    return raycaster


ExactDistance = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""Flat indices [N] of a level's nodes -> (exact distance [N] float32 to a group's triangles, their class [N] uint8)."""


@dataclass(frozen=True)
class _Triangles:
    """A group of the scene's triangles for Open3D's closest-point queries, and the class of each."""

    raycaster: o3d.t.geometry.RaycastingScene
    face_class: np.ndarray  # [F of the group] uint8

    def exact(self, grid: _Grid, reach: float) -> ExactDistance:
        """The exact distance at nodes of ``grid``, by a query per node (``reach`` does not matter)."""
        return lambda flat: _closest(self, grid, flat)


def _triangle_groups(mesh: SceneMesh) -> list[_Triangles | _PlanarTriangles]:
    """The architecture's triangles in planes across an axis, its others, and the rest (each group that has any).

    Walls and floors bound the room, furniture stands apart from them: most cells near a surface are near
    only one of the groups, and a query over one group's triangles costs about half of one over all of them
    (measured, demo room). Modelled walls and floors are mostly axis-aligned boxes: their distance comes from
    in-plane tables (``_PlanarTriangles``), about an eighth of the cost of Open3D's queries (demo room)."""
    architecture = np.isin(mesh.face_class, [CLASS_INDEX[name] for name in ARCHITECTURE_CLASSES])
    planar = _plane_axis(mesh.vertices[mesh.faces].astype(np.float64)) >= 0  # as _PlanarTriangles tests them
    groups: list[_Triangles | _PlanarTriangles] = []
    if (architecture & planar).any():
        chosen = architecture & planar
        groups.append(_PlanarTriangles(mesh.vertices[mesh.faces[chosen]], mesh.face_class[chosen].astype(np.uint8)))
    groups += [_Triangles(_raycaster(mesh.vertices, mesh.faces[chosen]), mesh.face_class[chosen].astype(np.uint8))
               for chosen in (architecture & ~planar, ~architecture) if chosen.any()]
    return groups


def _closest(triangles: _Triangles, grid: _Grid, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


class _PlanarTriangles:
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
        self.fallback = _Triangles(_raycaster(vertices, np.arange(len(vertices)).reshape(-1, 3)), classes)

    def exact(self, grid: _Grid, reach: float) -> ExactDistance:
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
            distance[farther], found_class[farther] = _closest(self.fallback, grid, flat[farther])
            return distance, found_class

        return closest


def _plane_table(plane: _Plane, grid: _Grid, reach: float) -> _PlaneTable:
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


def _planes_on_rows(tables: list[_PlaneTable], grid: _Grid, rows: slice) -> tuple[np.ndarray, np.ndarray]:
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


def _unsigned_distances(groups: list[_Triangles | _PlanarTriangles], pyramid: list[_Grid], below_floor: _BelowFloor,
                        report: ReportLoading) -> tuple[list[np.ndarray], np.ndarray]:
    """Distance to the nearest triangle on every level (fine first), and that triangle's class on the fine grid.

    Each group of triangles has its own distance field, exact (Open3D's queries, or a planar group's tables) on
    the coarsest level; each finer level is the coarser one upsampled trilinearly, then exact again on the cells
    whose estimate is below that level's band. The distance is 1-Lipschitz, so an estimate is off by at most
    sqrt(3) of the finer level's cells where the eight coarse nodes around it are exact: each band widens the
    finer one's by that much, and every fine cell within EXACT_BAND_CELLS of a group's triangles has its exact
    distance to them. The distance to the scene is the least of the groups'; it is exact where it is within the band
    (the nearest group's is, and the others' are exact or estimates beyond the band), elsewhere an
    interpolation (only its sign and rough size matter). The exact queries grow with the surface area, not
    with the volume, and each is over one group's triangles where only that group is near. Fine cells more
    than FLOOR_SKIN below a floor top are left out (0 there: the depth rule sets their sdf).
    """
    band = EXACT_BAND_CELLS * pyramid[0].cell
    bands = [band]
    for grid in pyramid[:-1]:
        band += np.sqrt(3.0) * grid.cell
        bands.append(band)
    coarsest = pyramid[-1]
    everywhere = np.arange(np.prod(coarsest.shape))
    exact_fields, classes_of = zip(*(group.exact(coarsest, COARSEST_REACH)(everywhere) for group in groups),
                                   strict=True)
    fields = [field.reshape(coarsest.shape) for field in exact_fields]
    nearest = np.argmin(np.stack(fields), axis=0)
    distances = [np.choose(nearest, fields)]
    classes = np.choose(nearest, [c.reshape(coarsest.shape) for c in classes_of])
    del nearest, exact_fields, classes_of
    for level in reversed(range(len(pyramid) - 1)):
        grid = pyramid[level]
        report(0.05 + 0.5 * (len(pyramid) - 1 - level) / len(pyramid), f"distances at {100 * grid.cell:.0f} cm")
        udf = np.empty(grid.shape, np.float32)  # upsampled from the level above slab by slab, on the threads
        classes = _repeat2(classes, grid.shape)
        # A limit of the band plus sqrt(k) cells for a node odd in k axes would be enough for the band, with 10 %
        # fewer queries, but it moved answers 8-11 cm from a surface and with them a placement of the quality
        # benchmark.
        exact = [group.exact(grid, bands[level + 1]) for group in groups]
        refined = _refine_level(grid, exact, distances[-1], fields, udf, classes, bands[level + 1],
                                None if level else below_floor, bool(level))
        distances.append(udf)
        fields = refined
    return distances[::-1], classes


def _refine_level(grid: _Grid, exact: list[ExactDistance], coarse: np.ndarray, fields: list[np.ndarray],
                  udf: np.ndarray, classes: np.ndarray, limit: float, below_floor: _BelowFloor | None,
                  keep_fields: bool) -> list[np.ndarray]:
    """One level of ``_unsigned_distances``, in place on its ``udf`` (the level above's distances ``coarse``
    upsampled) and ``classes`` (upsampled from the level above): the band cells' distance is the least of the
    groups' (each upsampled from its coarser ``fields``, exact where below ``limit``) and its class; the
    groups' fields on this level if ``keep_fields`` (to estimate the next one). Cells deep below a floor top
    (``below_floor``) are left out, at 0.

    An asked cell's distance to a group is at least its estimate less sqrt(3) cells: either it is under the band,
    and the coarse nodes around it are exact (1-Lipschitz), or it is at least the band, which is more. On the fine
    level, whose fields are not kept, a group is not asked where an earlier group's distance is less than that
    (the least and its class are the same)."""
    refined = [np.empty(grid.shape, np.float32) for _ in fields] if keep_fields else []
    per_row = grid.shape[1] * grid.shape[2]

    def refine(rows: slice) -> None:
        slab_shape = (rows.stop - rows.start, *grid.shape[1:])
        coarse_rows = slice(rows.start // 2, rows.stop // 2 + 1)
        udf[rows] = _upsample2(coarse[coarse_rows], slab_shape)
        deep = None if below_floor is None else below_floor.deep(rows)
        near = _band(udf[rows], limit, deep)
        if deep is not None:
            udf[rows][deep] = 0.0
        slab_udf, slab_classes = udf[rows].reshape(-1), classes[rows].reshape(-1)
        least = np.full(len(near), np.inf, np.float32)
        coarse_class = slab_classes[near]
        least_class = coarse_class.copy()
        for g, coarse_field in enumerate(fields):
            field = _upsample2(coarse_field[coarse_rows], slab_shape).reshape(-1)
            estimate = field[near]
            asked = np.flatnonzero(estimate < np.float64(limit))
            if not refined:  # the fine level: where this group is certainly farther than one before, it cannot win
                asked = asked[~(least[asked] < estimate[asked] - (np.sqrt(3.0) * grid.cell + FARTHER_MARGIN))]
            estimate[asked], exact_class = exact[g](near[asked] + rows.start * per_row)
            if refined:
                field[near[asked]] = estimate[asked]
                refined[g][rows] = field.reshape(slab_shape)
            group_class = coarse_class.copy()
            group_class[asked] = exact_class
            nearer = estimate < least
            least[nearer], least_class[nearer] = estimate[nearer], group_class[nearer]
        slab_udf[near], slab_classes[near] = least, least_class

    map_on_threads(refine, _slabs(grid.shape))  # each slab writes rows of its own
    return refined


def _repeat2(coarse: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Nearest upsampling by 2: fine cell (i, j, k) takes coarse node (i // 2, j // 2, k // 2), no temporaries,
    slab by slab on the threads."""
    fine = np.empty(shape, coarse.dtype)

    def fill(rows: slice) -> None:
        for offset in np.ndindex(2, 2, 2):
            target = fine[rows][tuple(slice(o, None, 2) for o in offset)]
            start = rows.start // 2  # slabs start on even rows
            target[...] = coarse[start:start + target.shape[0], :target.shape[1], :target.shape[2]]

    map_on_threads(fill, _slabs(shape))
    return fine


def _upsample2(coarse: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Trilinear upsampling by 2 where fine index 2j is coarse node j, cropped to shape.

    Not a lookup at arbitrary points (``paak.trilinear``): at half-cell points trilinear interpolation
    separates into one averaging pass per axis over slices, ten times faster than
    ``scipy.ndimage.zoom(order=1)``, which it equals to 6e-8."""
    out = coarse
    for axis, n in enumerate(shape):

        def along(part: slice, axis: int = axis) -> tuple[slice, ...]:
            return tuple(part if a == axis else slice(None) for a in range(3))

        fine = np.empty(out.shape[:axis] + (n,) + out.shape[axis + 1:], np.float32)
        fine[along(slice(0, n, 2))] = out[along(slice(0, (n + 1) // 2))]
        odd = fine[along(slice(1, n, 2))]
        np.add(out[along(slice(0, n // 2))], out[along(slice(1, n // 2 + 1))], out=odd)
        odd *= 0.5
        out = fine
    return out


def _inside_objects(mesh: SceneMesh, raycaster: o3d.t.geometry.RaycastingScene, pyramid: list[_Grid],
                    distances: list[np.ndarray], below_floor: _BelowFloor, exact_signs: bool) -> np.ndarray:
    """Fine cells inside any object: |generalized winding number| > 0.5 of that object's own triangles.

    The winding number is evaluated on every node of the coarsest level. A node of a finer level lies
    among up to eight nodes of the level above (one per odd index: the node before or after it); it takes
    the sign of the first of them with no triangle in between (tested by a ray, and only needed within
    sqrt(3) cells of a surface: farther, nothing lies between), and only a node walled off from all of them
    gets its own winding number. A node whose own winding number is within DOUBTFUL_WINDING of a half gives no
    sign (it is doubtful: the opening of an open shell); a node that keeps the repeated sign of the node before it
    keeps its doubt too, a node that copied a sign from a sure node is sure. Fine cells more than FLOOR_SKIN below
    a floor top are left out (the depth rule sets their sdf).
    """
    objects = WindingObjects(mesh)
    coarsest = pyramid[-1]
    winding = objects.winding(coarsest.centres(np.arange(np.prod(coarsest.shape)))).reshape(coarsest.shape)
    inside, doubtful = winding > 0.5, np.abs(winding - 0.5) < DOUBTFUL_WINDING
    del winding
    for level in reversed(range(len(pyramid) - 1)):
        grid, udf = pyramid[level], distances[level]
        above, above_doubtful = inside, doubtful
        inside, doubtful = _repeat2(above, grid.shape), _repeat2(above_doubtful, grid.shape)
        _copy_level_signs(raycaster, grid, udf, (above, above_doubtful), (inside, doubtful), objects,
                          None if level else below_floor, exact_signs)
    return inside


Signs = tuple[np.ndarray, np.ndarray]  # a level's (inside, doubtful) [X, Y, Z] bool, see _inside_objects


def _copy_level_signs(raycaster: o3d.t.geometry.RaycastingScene, grid: _Grid, udf: np.ndarray, above: Signs,
                      signs: Signs, objects: WindingObjects, below_floor: _BelowFloor | None,
                      exact_signs: bool) -> None:
    """The signs of a level's nodes near a surface (``_copy_parity_signs``, ``signs``: ``above`` repeated), slab by
    slab on the threads; the nodes walled off from every node above get their own winding number, all at once
    (libigl holds the GIL and runs on one core for fewer than about 2,000 points). With ``exact_signs`` every node
    near a surface is taken as walled off."""

    def copy_signs(rows: slice) -> np.ndarray:
        deep = None if below_floor is None else below_floor.deep(rows)
        return np.concatenate([_copy_parity_signs(raycaster, grid, rows, parity, udf, above, signs, deep,
                                                  not exact_signs)
                               for parity in np.ndindex(2, 2, 2) if any(parity)])

    walled = np.concatenate(map_on_threads(copy_signs, _slabs(grid.shape)))  # each slab writes rows of its own
    winding = objects.winding(grid.centres(walled))
    signs[0].reshape(-1)[walled] = winding > 0.5
    signs[1].reshape(-1)[walled] = np.abs(winding - 0.5) < DOUBTFUL_WINDING


def _copy_parity_signs(raycaster: o3d.t.geometry.RaycastingScene, grid: _Grid, rows: slice, parity: tuple[int, ...],
                       udf: np.ndarray, above: Signs, signs: Signs, deep: np.ndarray | None,
                       copy: bool = True) -> np.ndarray:
    """The signs of the nodes near a surface in slab ``rows`` (starting on an even row, ``deep`` [rows, Y, Z] left
    out) whose index has ``parity`` (odd along some axis): each from its first clear node ``above`` (one step
    before or after along each odd axis) that is not doubtful. Returns the flat indices of the nodes walled off
    from all of them (with ``copy`` False: of all the nodes near a surface, none copied).

    A segment shorter than the distance to the surface (``udf``, exact there) at either end lies in a ball free of
    triangles: clear without a ray (the margin keeps float rounding on the ray's side). A node farther from the
    surface than its segments are long is clear to the node before it in each odd axis, whose sign ``inside``
    holds already (``_repeat2``): it needs nothing, unless that node is doubtful."""
    odd = np.array(parity, bool)
    length = grid.cell * np.sqrt(odd.sum())
    of_parity = tuple(slice(p, None, 2) for p in parity)
    slab = udf[rows][of_parity]
    chosen = (slab < np.float64(SIGN_BAND_CELLS * grid.cell)) & (slab <= length + CLEAR_MARGIN)
    # Far from every surface too, a node whose node before is doubtful (in an open shell's opening) must not keep its
    # sign: an open shell's winding number changes away from its triangles.
    chosen |= signs[1][rows][of_parity]
    if deep is not None:
        chosen &= ~deep[of_parity]
    half = np.nonzero(chosen)  # the index halved, in the slab
    index = np.stack([2 * h + p for h, p in zip(half, parity, strict=True)]) + np.array([[rows.start], [0], [0]])
    above_inside, above_doubtful = (a.reshape(-1) for a in above)
    inside, doubtful = (a.reshape(-1) for a in signs)
    above_strides = _strides(above[0].shape)
    near, coarse, here = _strides(grid.shape) @ index, above_strides @ (index >> 1), slab[half]
    if not copy:
        return near
    for side in np.ndindex(2, 2, 2):
        after = np.array(side, bool)  # along each axis, True: the node after, False: the node before
        if np.any(after & ~odd):  # the node after along an even axis is the node before
            continue
        step = np.where(after, 1, -1) * odd
        outside = np.any(index[after] == np.array(grid.shape)[after, None] - 1, axis=0)  # after the grid's last node
        end = np.where(outside, near, near + _strides(grid.shape) @ step)
        source = np.where(outside, 0.0, udf.reshape(-1)[end])  # the node above's distance to the surface
        above_node = np.where(outside, coarse, coarse + above_strides @ after)
        # A node above on a surface (a floor's top on a node: round heights and thicknesses) must not give its sign:
        # whichever it has, the ray to it may end on that surface and be taken as clear (issue 24). Nor must one in
        # the opening of an open shell, whose winding number is a half there.
        gives = (source > SURFACE_TOLERANCE) & ~above_doubtful[above_node]
        clear = gives & (np.maximum(here, source) > length + CLEAR_MARGIN)
        unsure = np.flatnonzero(~clear & gives)
        clear[unsure] = _rays_clear(raycaster, grid, near[unsure], step, length)
        if any(side):  # the nodes before: inside holds their signs already
            inside[near[clear]] = above_inside[above_node[clear]]
            doubtful[near[clear]] = False
        near, coarse, here, index = near[~clear], coarse[~clear], here[~clear], index[:, ~clear]
    return near


def _strides(shape: tuple[int, ...]) -> np.ndarray:
    """[3] int64: the steps in a C-order flat index of one node along each axis."""
    return np.array([shape[1] * shape[2], shape[2], 1], np.int64)


def _rays_clear(raycaster: o3d.t.geometry.RaycastingScene, grid: _Grid, near: np.ndarray, step: np.ndarray,
                length: float) -> np.ndarray:
    """[N] bool: no triangle within ``length`` of the nodes ``near`` (flat) along ``step`` [3] (cells)."""
    direction = step[None].astype(np.float32)
    direction /= np.linalg.norm(direction, axis=1)[:, None]

    def cast(part: slice) -> np.ndarray:
        chosen = near[part]
        rays = np.empty((len(chosen), 6), np.float32)
        rays[:, :3], rays[:, 3:] = grid.centres(chosen), direction
        return raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy() > length + SURFACE_TOLERANCE

    return np.concatenate([np.zeros(0, bool), *map_on_threads(cast, chunks(len(near)))])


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


@dataclass(frozen=True)
class _BelowFloor:
    """The fine cells below a floor top: inside, their sdf minus the depth (the distance there is never more,
    since the floor top right above the cell is a point of the mesh)."""

    top: np.ndarray  # [X, Y] float64, NaN where there is no floor: comparisons with it are False
    heights: np.ndarray  # [Z] float64, the fine cells' z

    def deep(self, rows: slice) -> np.ndarray:
        """[rows, Y, Z] bool: the cells of these rows more than FLOOR_SKIN below a floor top."""
        return self.top[rows, :, None] > self.heights + FLOOR_SKIN

    def apply(self, sdf: np.ndarray) -> None:
        """sdf = -depth below the floor tops, in place, a layer at a time."""
        if not np.isfinite(self.top).any():
            return
        layers = int(np.searchsorted(self.heights, np.nanmax(self.top)))  # the layers with a cell below a top

        def apply_layer(k: int) -> None:
            depth = self.top - self.heights[k]
            below = depth > 0
            sdf[:, :, k][below] = -depth[below]

        map_on_threads(apply_layer, range(layers))


def standable(floor_top: np.ndarray, cell: float, stairs: bool = False) -> np.ndarray:
    """The floor top [X, Y] where a person could stand (else NaN): where the floor runs on, level, for FOOT_WIDTH
    in both directions (not a wall's top nor a strip narrower than a foot, issue 25), and, in a scene without
    stairs, not more than STOREY above the lowest floor (a surface up there that names or shapes call floor is
    nobody's floor)."""
    reach = max(1, int(np.ceil(FOOT_WIDTH / 2 / cell - 1e-9)))
    top = floor_top.astype(np.float64)
    padded = np.pad(top, reach, constant_values=np.nan)
    level = np.isfinite(top)
    for dx in range(-reach, reach + 1):
        for dy in range(-reach, reach + 1):
            near = padded[reach + dx:reach + dx + top.shape[0], reach + dy:reach + dy + top.shape[1]]
            level &= np.abs(near - top) <= LEVEL_STEP  # NaN (no floor) compares False
    if not stairs and level.any():
        level &= top <= np.nanmin(np.where(level, top, np.nan)) + STOREY
    return np.where(level, floor_top, np.nan).astype(np.float32)


def _walkable(sdf: np.ndarray, floor_top: np.ndarray, origin: np.ndarray, cell: float) -> np.ndarray:
    """Floor top where the first cell at least FLOOR_CLEARANCE above it is free space, else NaN."""
    top = np.nan_to_num(floor_top, nan=origin[2])
    k = np.ceil((top + FLOOR_CLEARANCE - origin[2]) / cell).astype(np.int64)
    k = np.clip(k, 0, sdf.shape[2] - 1)
    ix, iy = np.indices(floor_top.shape)
    free = sdf[ix, iy, k] > 0
    return np.where(free & np.isfinite(floor_top), floor_top, np.nan).astype(np.float32)
