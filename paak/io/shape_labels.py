"""Classes from geometry where names give none (issue 25): the floor, walls, and what a body sits, lies or leans on.

Asset-store downloads name their nodes 'Mesh.001', scans are one mesh with no objects; either way the floor, a sofa
and a table are plain to see in the triangles. Everything is measured from the floor (the lowest large upward
surface, within a slab's thickness of the scene's bottom), in metres, z up:

- a *piece* of furniture is an object with no name rule, or, inside an object as large as a room (a scan, a
  merged export), a group of welded pieces that touch, once the floor and the walls are taken out of it;
- its *levels* are its upward faces grouped by height; the main level (the largest from 0.25 to 1.2 m) and the
  rest of the shape decide: a 0.45 m level with something rising behind it is a seat with a backrest (a chair, or
  a sofa when long), one as large as a mattress a bed, a 0.75 m level on thin legs a table, one on a closed box a
  cabinet, a 0.9 m one a counter, many levels a shelving unit, a thin slab 2 m high a wall.

Hand rules, not a learned classifier: eight rooms of labelled furniture are too few to train one that would
generalise, and every rule here is one a designer can read and check (docs/architecture.md, Scene, has the
measured agreement with the named rooms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.classes import CLASS_INDEX, CLASS_NAMES, FLOOR
from paak.io.orientation import cell_keys, pieces

UP = 0.9  # unit normal's z from which a face faces up
SIDE = 0.3  # |z| under which a face is a side (vertical)
FLOOR_AREA = 1.0  # m^2: the floor's layer is at least this large
FLOOR_SHARE = 0.25  # ... and at least this share of the largest upward layer
SLAB = 0.35  # m: the floor's top is at most this far above the scene's bottom
ON_FLOOR = 0.03  # m: a piece whose top is this close to the floor is floor (a rug, a tile)
ROOM_SIZE = 2.0  # m: an object this wide in both horizontal directions is a room (or a scan of one), not a piece
WALL_HEIGHT = 1.8  # m above the floor a wall reaches
WALL_THICKNESS = 0.4  # m: a wall is thinner than this
LEVEL_STEP = 0.02  # m: upward faces within this of each other's height are one level
MIN_LEVEL = 0.02  # m^2: a smaller level is a detail (a knob, a rim)
TOUCH = 0.025  # m: pieces with surfaces this close are one piece of furniture (a cushion on its frame)
SAMPLE = 0.0125  # m: spacing of the points that find touching pieces (half a TOUCH cell: touching surfaces share one)
SHELVING_HEIGHT = 1.2  # m: three shelves or more up to this height are a shelving unit (a counter has drawers)
COUNTER = 0.82  # m: a surface for the hands from this height up is a counter's (interaction.HIGH_HAND is 0.85)
DESK_DEPTH = 0.6  # m: a closed piece at table height this deep is a desk (sideboards and dressers are shallower)
SMALLEST_SURFACE = 0.08  # m^2: a smaller top is not sat, lain or leant on (a plant's pot, a bin's lid)
SHELF_DEPTH = 0.5  # m: shelving is shallow (a fridge, a run of kitchen units is deeper)
HIDDEN = 0.15  # m: an upward face with the piece this close above it is covered (a frame under a cushion)
RAISED = 0.2  # m: a piece whose bottom is this high stands on something (a laptop, a television)


@dataclass(frozen=True)
class ShapeLabel:
    """A class read from geometry, how sure the rule is (0.5-0.95) and why, in words."""

    cls: int
    confidence: float
    reason: str

    def __str__(self) -> str:
        return f"{CLASS_NAMES[self.cls]} ({self.confidence:.2f}: {self.reason})"


@dataclass(frozen=True)
class Region:
    """Faces of one object classed together from geometry (a piece of furniture, the floor, walls)."""

    object: int
    faces: np.ndarray  # [k] face indices
    label: ShapeLabel
    centre: tuple[float, float, float]


@dataclass(frozen=True)
class ShapeLabels:
    """What the geometry says: the floor's height (None if no floor) and the classified regions."""

    floor: float | None
    regions: list[Region]


@dataclass(frozen=True)
class _Faces:
    """Per-face geometry of the whole scene."""

    vertices: np.ndarray  # [V, 3] float64
    faces: np.ndarray
    corners: np.ndarray  # [F, 3, 3]
    normal_z: np.ndarray  # [F] z of the unit normal
    area: np.ndarray  # [F] m^2

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> _Faces:
        vertices = np.asarray(vertices, np.float64)
        corners = vertices[faces]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(cross, axis=1)
        return cls(vertices, faces, corners, cross[:, 2] / np.maximum(length, 1e-30), length / 2)


def floor_height(geometry: _Faces, known_floor: np.ndarray | None = None) -> float | None:
    """The top of the floor: the named floor's upward faces when there are any, else the lowest upward layer of at
    least FLOOR_AREA (and FLOOR_SHARE of the largest) within SLAB of the scene's bottom; None if there is none."""
    up = geometry.normal_z > UP
    z = geometry.corners[:, :, 2].mean(axis=1)
    if known_floor is not None and (known_floor & up).any():
        chosen = known_floor & up
        return float(np.average(z[chosen], weights=geometry.area[chosen] + 1e-12))
    if not up.any():
        return None
    bins = np.round(z[up] / 0.01).astype(np.int64)
    keys, inverse = np.unique(bins, return_inverse=True)
    area = np.bincount(inverse.reshape(-1), weights=geometry.area[up])
    # a layer and its neighbour bins: a floor's top rounds into one or two of them
    layer = area + np.concatenate([[0], area[:-1]]) * (np.diff(keys, prepend=keys[0] - 2) == 1)
    bottom = float(geometry.vertices[:, 2].min())
    large = (layer >= FLOOR_AREA) & (layer >= FLOOR_SHARE * layer.max()) & (keys * 0.01 - bottom <= SLAB)
    if not large.any():
        return None
    first = int(np.flatnonzero(large)[0])
    chosen = up.copy()
    chosen[up] = np.abs(bins - keys[first]) <= 1
    return float(np.average(z[chosen], weights=geometry.area[chosen] + 1e-12))


def label_by_shape(vertices: np.ndarray, faces: np.ndarray, face_object: np.ndarray, unknown: np.ndarray,
                   known_floor: np.ndarray | None = None) -> ShapeLabels:
    """Classes for the objects marked ``unknown`` [O] (bool), from their geometry; ``known_floor`` [F] marks faces
    already known to be floor (named), whose top then is the floor's."""
    geometry = _Faces.of(vertices, faces)
    floor = floor_height(geometry, known_floor)
    base = floor if floor is not None else float(geometry.vertices[:, 2].min())
    regions: list[Region] = []
    for index in np.flatnonzero(unknown):
        own = np.flatnonzero(face_object == index)
        if len(own) == 0:
            continue
        if _room_sized(geometry, own):
            regions += _split_room(geometry, own, int(index), base, floor is not None)
        else:
            regions.append(_region(geometry, own, int(index), _classify_piece(geometry, own, base)))
    return ShapeLabels(floor, regions)


def _region(geometry: _Faces, own: np.ndarray, index: int, label: ShapeLabel) -> Region:
    centre = geometry.corners[own].reshape(-1, 3).mean(axis=0)
    return Region(index, own, label, (float(centre[0]), float(centre[1]), float(centre[2])))


def _room_sized(geometry: _Faces, own: np.ndarray) -> bool:
    points = geometry.corners[own].reshape(-1, 3)
    extent = points.max(axis=0) - points.min(axis=0)
    return bool(min(extent[0], extent[1]) >= ROOM_SIZE)


def _split_room(geometry: _Faces, own: np.ndarray, index: int, base: float, has_floor: bool) -> list[Region]:
    """An object as large as a room: its floor, its walls and each piece of furniture in it."""
    z = geometry.corners[own][:, :, 2]
    regions = []
    if has_floor:
        # what lies within ON_FLOOR of the floor's top, but the undersides of what stands on it (a wall's foot)
        low = z.max(axis=1)
        on_floor = (low <= base + ON_FLOOR) & ((geometry.normal_z[own] > -UP) | (low < base - 0.005))
        if on_floor.any():
            regions.append(_region(geometry, own[on_floor], index,
                                   ShapeLabel(FLOOR, 0.9, f"the lowest large upward surface, at {base:.2f} m")))
        own = own[~on_floor]
    walls = _wall_faces(geometry, own, base)
    if walls.any():  # a wall's foot and its hidden faces go with it: every welded piece that is mostly wall
        piece = pieces(geometry.vertices, geometry.faces[own], np.zeros(len(own), np.int64))
        area = geometry.area[own]
        share = np.bincount(piece, weights=area * walls) / np.maximum(np.bincount(piece, weights=area), 1e-30)
        walls |= share[piece] >= 0.5
        regions.append(_region(geometry, own[walls], index,
                               ShapeLabel(CLASS_INDEX["wall"], 0.8,
                                          f"upright planes reaching {WALL_HEIGHT:g} m above the floor")))
        own = own[~walls]
    for group in _touching_groups(geometry, own):
        regions.append(_region(geometry, group, index, _classify_piece(geometry, group, base)))
    return regions


def _wall_faces(geometry: _Faces, own: np.ndarray, base: float) -> np.ndarray:
    """[len(own)] faces of upright planes that span from near the floor to WALL_HEIGHT above it, and their tops."""
    corners = geometry.corners[own]
    side = np.abs(geometry.normal_z[own]) < SIDE
    if not side.any():
        return np.zeros(len(own), bool)
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    horizontal = cross[:, :2] / np.maximum(np.linalg.norm(cross[:, :2], axis=1, keepdims=True), 1e-30)
    angle = np.round(np.degrees(np.arctan2(horizontal[:, 1], horizontal[:, 0])) / 2.0).astype(np.int64) % 180
    offset = np.round(np.einsum("fi,fi->f", horizontal, corners[:, 0, :2]) / 0.02).astype(np.int64)
    key = angle * 1_000_003 + offset
    low, high = corners[:, :, 2].min(axis=1), corners[:, :, 2].max(axis=1)
    wall = np.zeros(len(own), bool)
    for plane in np.unique(key[side]):
        members = side & (key == plane)
        if low[members].min() <= base + 0.3 and high[members].max() >= base + WALL_HEIGHT:
            wall |= members
    # the wall's top and its thin end faces go with it: every face of the object above the furniture's reach
    wall |= low >= base + WALL_HEIGHT
    return wall


def _touching_groups(geometry: _Faces, own: np.ndarray) -> list[np.ndarray]:
    """Faces of ``own`` grouped into pieces of furniture: welded pieces, joined where their surfaces touch."""
    # Here: every scene load imports this module, and scipy.sparse costs 0.2 s that a cached, named room does without.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(own) == 0:
        return []
    piece = pieces(geometry.vertices, geometry.faces[own], np.zeros(len(own), np.int64))
    count = int(piece.max()) + 1
    points, owners = _surface_samples(geometry.corners[own], piece)
    cells = np.floor(points / TOUCH).astype(np.int64)
    _, cell = np.unique(cell_keys(cells), return_inverse=True)
    cell = cell.reshape(-1)
    graph = coo_matrix((np.ones(len(owners), np.int8), (owners, count + cell)),
                       shape=(count + int(cell.max()) + 1,) * 2)
    _, group = connected_components(graph, directed=False)
    group = group[:count][piece]
    return [own[group == g] for g in np.unique(group)]


def _surface_samples(corners: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points on every face about SAMPLE apart (at least its three corners and centre) and their piece."""
    u_edge, v_edge = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    longest = np.maximum(np.linalg.norm(u_edge, axis=1), np.linalg.norm(v_edge, axis=1))
    steps = np.clip(np.ceil(longest / SAMPLE), 1, 40).astype(np.int64)
    points, owners = [corners.reshape(-1, 3), corners.mean(axis=1)], [np.repeat(piece, 3), piece]
    for n in np.unique(steps[steps > 1]):
        chosen = np.flatnonzero(steps == n)
        a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = a + b <= n
        a, b = a[keep] / n, b[keep] / n
        grid = (corners[chosen, None, 0] + a[None, :, None] * u_edge[chosen, None]
                + b[None, :, None] * v_edge[chosen, None])
        points.append(grid.reshape(-1, 3))
        owners.append(np.repeat(piece[chosen], len(a)))
    return np.concatenate(points), np.concatenate(owners)


@dataclass(frozen=True)
class _Level:
    """Upward faces of a piece at one height (metres above the floor)."""

    height: float
    area: float
    length: float  # the longer side of its footprint, along the piece's own axes
    width: float
    centre: np.ndarray  # [2] xy
    direction: np.ndarray  # [2] unit vector along its length


def _levels(geometry: _Faces, own: np.ndarray, base: float, axes: np.ndarray) -> list[_Level]:
    """The piece's upward faces grouped by height, each with its area and footprint."""
    up = own[geometry.normal_z[own] > UP]
    up = up[~_hidden(geometry, own, up)]
    if len(up) == 0:
        return []
    height = geometry.corners[up][:, :, 2].mean(axis=1) - base
    order = np.argsort(height)
    up, height = up[order], height[order]
    breaks = np.flatnonzero(np.diff(height) > LEVEL_STEP) + 1
    levels = []
    for group in np.split(np.arange(len(up)), breaks):
        faces = up[group]
        area = float(geometry.area[faces].sum())
        if area < MIN_LEVEL:
            continue
        xy = geometry.corners[faces].reshape(-1, 3)[:, :2]
        along = xy @ axes
        extent = along.max(axis=0) - along.min(axis=0)
        levels.append(_Level(float(np.average(height[group], weights=geometry.area[faces] + 1e-12)), area,
                             float(extent.max()), float(extent.min()), xy.mean(axis=0),
                             axes[:, int(np.argmax(extent))]))
    return levels


def _hidden(geometry: _Faces, own: np.ndarray, up: np.ndarray) -> np.ndarray:
    """[len(up)] whether another face of the piece lies just above each upward face's middle (a sofa's frame under
    its cushion, a bed's frame under its mattress): nobody sits or lies on it. The faces that could cover a middle
    are found through a 2D grid of HIDDEN cells (each face listed in the cells its footprint's box spans)."""
    centres = geometry.corners[up].mean(axis=1)
    corners = geometry.corners[own]
    lying = np.abs(geometry.normal_z[own]) >= SIDE  # an upright face projects to a line: it covers nothing
    covering, corners = own[lying], corners[lying]
    hidden = np.zeros(len(up), bool)
    if len(covering) == 0 or len(up) == 0:
        return hidden
    low_corner = np.floor(corners[:, :, :2].min(axis=1) / HIDDEN).astype(np.int64)
    high_corner = np.floor(corners[:, :, :2].max(axis=1) / HIDDEN).astype(np.int64)
    spans = high_corner - low_corner + 1
    counts = spans[:, 0] * spans[:, 1]
    face = np.repeat(np.arange(len(covering)), counts)
    offset = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    cells = low_corner[face] + np.stack([offset // spans[face, 1], offset % spans[face, 1]], axis=1)
    query = np.floor(centres[:, :2] / HIDDEN).astype(np.int64)
    keys = cell_keys(np.concatenate([np.pad(cells, ((0, 0), (0, 1))), np.pad(query, ((0, 0), (0, 1)))]))
    cell_key, query_key = keys[:len(cells)], keys[len(cells):]
    order = np.argsort(cell_key, kind="stable")
    cell_key, face = cell_key[order], face[order]
    start, stop = np.searchsorted(cell_key, query_key), np.searchsorted(cell_key, query_key, side="right")
    found = stop - start
    pairs_query = np.repeat(np.arange(len(up)), found)
    pairs_face = face[np.repeat(start, found) + np.arange(found.sum()) - np.repeat(np.cumsum(found) - found, found)]
    low = corners[pairs_face][:, :, 2].min(axis=1)
    z = centres[pairs_query, 2]
    near = (low > z + 0.005) & (low < z + HIDDEN)
    pairs_query, pairs_face = pairs_query[near], pairs_face[near]
    inside = _inside_triangles(corners[pairs_face][:, :, :2], centres[pairs_query, :2])
    hidden[pairs_query[inside]] = True
    return hidden


def _inside_triangles(triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[K] whether each 2D point lies in its 2D triangle (row by row)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]

    def side(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (v[:, 0] - u[:, 0]) * (points[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (points[:, 0] - u[:, 0])

    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    return ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))


def _footprint_axes(points: np.ndarray) -> np.ndarray:
    """[2, 2] the piece's own horizontal axes (principal directions of its points), columns."""
    centred = points[:, :2] - points[:, :2].mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred + 1e-12 * np.eye(2))
    return vectors


def _classify_piece(geometry: _Faces, own: np.ndarray, base: float) -> ShapeLabel:
    """The class of one piece of furniture (or of a wall, a floor tile) from its levels and outline."""
    points = geometry.corners[own].reshape(-1, 3)
    axes = _footprint_axes(points)
    along = points[:, :2] @ axes
    extent = along.max(axis=0) - along.min(axis=0)
    length, width = float(extent.max()), float(extent.min())
    bottom, top = float(points[:, 2].min() - base), float(points[:, 2].max() - base)
    levels = _levels(geometry, own, base, axes)
    if top <= ON_FLOOR:
        return ShapeLabel(FLOOR, 0.85, f"lies on the floor, {top * 100:.0f} cm high")
    if bottom >= WALL_HEIGHT and levels and max(level.area for level in levels) >= 1.0:
        return ShapeLabel(CLASS_INDEX["ceiling"], 0.7, f"a large surface {bottom:.2f} m above the floor")
    shelves = [level for level in levels if 0.1 <= level.height <= top - 0.05 and level.area >= 0.05]
    if top >= WALL_HEIGHT and width <= WALL_THICKNESS and len(shelves) < 3:
        return ShapeLabel(CLASS_INDEX["wall"], 0.8, f"upright, {top:.2f} m high and {width * 100:.0f} cm thick")
    if len(shelves) >= 3 and top >= SHELVING_HEIGHT and width <= SHELF_DEPTH:
        return ShapeLabel(CLASS_INDEX["shelving"], 0.75, f"{len(shelves)} shelves up to {top:.2f} m")
    inner = [level for level in levels if 0.25 <= level.height <= 1.2 and level.area >= SMALLEST_SURFACE]
    if not inner:
        return ShapeLabel(CLASS_INDEX["objects"], 0.5, "no surface at seat, bed or table height")
    main = max(inner, key=lambda level: level.area)
    h = main.height
    if bottom > RAISED:  # stands on something: a table top on its trestles is still a table top
        if main.area >= 0.25 and 0.6 <= h <= 1.1:
            return ShapeLabel(CLASS_INDEX["counter" if h > COUNTER else "table"], 0.6,
                              f"a {main.length:.2f} x {main.width:.2f} m top {h:.2f} m high on supports")
        return ShapeLabel(CLASS_INDEX["objects"], 0.6, f"stands {bottom:.2f} m above the floor, on something")
    backrest = _backrest(geometry, own, base, main)
    solid = _solidity(geometry, own, length, width, h - max(bottom, 0.0)) >= 0.6 and not _open_below(
        geometry, own, base, main)
    shape = (f"a {main.length:.2f} x {main.width:.2f} m surface {h:.2f} m high"
             + (", a backrest" if backrest else "") + (", closed below" if solid else ""))

    def label(name: str, low: float, high: float) -> ShapeLabel:
        margin = min(h - low, high - h) / 0.05
        return ShapeLabel(CLASS_INDEX[name], round(0.55 + 0.4 * float(np.clip(margin, 0.0, 1.0)), 2), shape)

    if 0.3 <= h <= 0.75 and main.area >= 1.4 and main.width >= 0.8 and main.length >= 1.6:  # a headboard is no back
        return label("bed", 0.3, 0.75)
    if 0.3 <= h <= 0.6:
        if backrest:
            return label("sofa" if main.length >= 1.1 else "chair", 0.3, 0.6)
        if solid and h <= 0.5 and main.width <= 0.45 and main.length >= 0.7:
            return label("seating", 0.3, 0.5)  # a closed bench: too narrow for a cabinet's shelves
        if solid:
            return label("cabinet", 0.3, 0.6)
        if main.area <= 0.2:
            return label("stool", 0.3, 0.6)
        if main.width <= 0.55 and main.length >= 0.9:
            return label("seating", 0.3, 0.6)
        if main.area >= 1.4 and main.width >= 0.8:
            return label("bed", 0.3, 0.6)
        return label("table", 0.3, 0.6)
    if 0.6 < h <= COUNTER:
        if solid and main.width < DESK_DEPTH:
            return label("cabinet", 0.6, COUNTER)
        if backrest and main.area <= 0.4:
            return label("chair", 0.6, 0.86)
        if main.area <= 0.2:
            return label("stool", 0.6, 0.86)
        return label("table", 0.6, COUNTER)
    if COUNTER < h <= 1.1:
        return label("counter", COUNTER, 1.1)
    return label("cabinet", 1.1, 1.2)


def _backrest(geometry: _Faces, own: np.ndarray, base: float, level: _Level) -> bool:
    """Whether the piece rises at least 20 cm above a level along one side of it, leaving its middle open."""
    corners = geometry.corners[own]
    rising = corners[:, :, 2].max(axis=1) - base > level.height + 0.2  # a back's posts may start at the floor
    upright = rising & (np.abs(geometry.normal_z[own]) < SIDE)
    # a dining chair's back is two posts and a rail: 0.018 m^2 of upright faces above the seat
    if float(geometry.area[own][upright].sum()) < 0.01:
        return False
    above = corners[:, :, 2].min(axis=1) - base > level.height + 0.1
    return not _covers(corners[above], np.append(level.centre, 0.0))


def _open_below(geometry: _Faces, own: np.ndarray, base: float, level: _Level) -> bool:
    """Whether nothing of the piece lies under some part of a level: its middle, or a third of the way to either
    end along its length (a desk's knee space beside its drawers, a table's legs)."""
    corners = geometry.corners[own]
    below = corners[corners[:, :, 2].max(axis=1) < base + level.height - 0.05]
    probes = [level.centre + t * level.length * level.direction for t in (0.0, -1 / 3, 1 / 3)]
    return any(not _covers(below, np.append(probe, 0.0)) for probe in probes)


def _covers(triangles: np.ndarray, point: np.ndarray) -> bool:
    """Whether any triangle's horizontal projection contains the point's xy (an upright face, a line seen from
    above, covers nothing)."""
    flat = triangles[:, :, :2]
    u, v = flat[:, 1] - flat[:, 0], flat[:, 2] - flat[:, 0]
    area = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    points = np.broadcast_to(point[:2], (len(triangles), 2))
    return bool((_inside_triangles(flat, points) & (area > 1e-12)).any())


def _solidity(geometry: _Faces, own: np.ndarray, length: float, width: float, height: float) -> float:
    """The piece's upright faces' area over its outline's (perimeter x height): near 1 for a closed box (a
    cabinet's sides and front), low for a table's legs."""
    if height <= 0.05:
        return 0.0
    corners = geometry.corners[own]
    sides = own[(np.abs(geometry.normal_z[own]) < SIDE)
                & (corners[:, :, 2].max(axis=1) <= corners[:, :, 2].min() + height + 0.05)]
    return float(geometry.area[sides].sum() / (2.0 * (length + width) * height))
