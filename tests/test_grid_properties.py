"""The grids against exact answers on generated rooms (issue 24): property-based, with Hypothesis.

Each example is a room written as an OBJ file (in metres or in centimetres, loaded with ``scale``): a floor slab
of any thickness from 1 mm to 30 cm whose top lies on a node of the fine or the coarse grids, within rounding of
one, or anywhere; walls, and furniture of closed boxes turned about z, thin slabs and open shells (a box without
its bottom, as many assets are). Every check is against an answer computed apart from the grids: the distance
from Open3D's closest-point query over all triangles, inside from the boxes' own geometry (the open shells: libigl's
exact winding number), below the floor from the slab's top. ``make test`` runs the bounded profile (HYPOTHESIS
profile "quick"), ``make test-all`` the larger one ("thorough"); both are derandomized, so CI sees the same rooms
each run (``--hypothesis-seed`` or the "explore" profile for new ones).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import igl
import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st
from rooms import Room, slab_room

import paak.grids
from paak.classes import CLASS_INDEX
from paak.grid_cache import wait_for_cache_writes
from paak.open3d_import import import_open3d
from paak.scene import Scene, load_scene

import_open3d()
import open3d as o3d  # noqa: E402 (after import_open3d)

CELL = 0.02  # the default fine cell (metres)
COARSEST_CELL = 4 * CELL  # the pyramid's coarsest cells
PADDING = 0.3  # the grid's padding around the scene: the floor's bottom + PADDING is the grid's origin in z
BAND = 0.08  # within this of a surface every node's distance is exact (docs/architecture.md, Scene)
DISTANCE_TOLERANCE = 1e-4  # metres, at nodes within the band (float32 coordinates of a room a few metres wide)
SURE = 2e-3  # metres: a node nearer than this to a surface may have either sign
# Beyond the band a node's distance is the trilinear interpolation of exact coarser nodes, and the distance is
# 1-Lipschitz: it is off by at most the distance from a coarsest cell's centre to its corners.
BEYOND_BAND_BOUND = math.sqrt(3) / 2 * COARSEST_CELL
OFF_NODE_SURE = CELL / 2  # metres: between nodes, trilinear interpolation may move the zero up to this far


def _thickness() -> st.SearchStrategy[float]:
    """Round thicknesses (what modelling tools produce), exact multiples of the cells, and any from 1 mm to 30 cm."""
    return st.one_of(st.sampled_from([0.001, 0.005, 0.01, 0.02, 0.05, 0.08, 0.1, 0.16, 0.2, 0.3]),
                     st.floats(0.001, 0.3))


@st.composite
def rooms(draw: st.DrawFn) -> Room:
    """A room: its floor slab's top on a fine or coarse node, within rounding of one, or anywhere."""
    thickness = draw(_thickness())
    # The grid's origin is the floor's bottom less the padding: a top at a multiple of a cell from there is a node.
    nodes_above_origin = (thickness + PADDING) / draw(st.sampled_from([CELL, COARSEST_CELL]))
    aligned = draw(st.sampled_from(["node", "near node", "anywhere"]))
    if aligned == "anywhere":
        shift = draw(st.floats(0.0, 1.0)) * CELL
    else:
        shift = (math.ceil(nodes_above_origin) - nodes_above_origin) * (thickness + PADDING) / nodes_above_origin
        shift += draw(st.sampled_from([0.0, 1e-7, -1e-7, 1e-6, -1e-6])) if aligned == "near node" else 0.0
    thickness = max(0.001, thickness + shift)
    top = draw(st.sampled_from([0.0, 0.013, 0.5, -0.72])) + draw(st.sampled_from([0.0, COARSEST_CELL, 0.3]))
    width, depth = draw(st.floats(1.2, 2.4)), draw(st.floats(1.2, 2.4))
    room = Room(top, (-width / 2, -depth / 2, width / 2, depth / 2))
    room.add_box("floor", np.array([0.0, 0.0, top - thickness / 2]), np.array([width, depth, thickness]))
    wall = 0.0
    if draw(st.booleans()):
        wall, height = draw(_thickness()), draw(st.sampled_from([1.0, 1.4]))
        for sign in (-1, 1):
            room.add_box("wall", np.array([sign * (width / 2 - wall / 2), 0.0, top + height / 2]),
                         np.array([wall, depth, height]))
    for index in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["box", "slab", "shell"]))
        size_xy = np.array([draw(st.floats(0.3, 0.9)), draw(st.floats(0.3, 0.9))])
        yaw = draw(st.sampled_from([0.0, math.pi / 2, draw(st.floats(0.0, math.pi))]))
        # Inside the room, clear of its walls, as furniture stands: an open shell's opening then lies on the floor.
        # (An opening in the air or through a wall is the case the self-check's exact signs are for: docs.)
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        footprint = np.array([c * size_xy[0] + s * size_xy[1], s * size_xy[0] + c * size_xy[1]]) / 2
        room_half = np.array([width / 2 - wall, depth / 2]) - 0.02
        size_xy *= min(1.0, float(np.min(room_half / footprint)))
        footprint *= min(1.0, float(np.min(room_half / footprint)))
        centre_xy = np.array([draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0))]) * (room_half - footprint)
        if kind == "slab":  # a table top or a shelf, in the air
            height, z = draw(_thickness()) / 3, top + draw(st.sampled_from([0.4, 0.72, draw(st.floats(0.2, 0.9))]))
        else:  # standing on the floor
            height = draw(st.sampled_from([0.4, 0.45, draw(st.floats(0.1, 0.9))]))
            z = top + height / 2
        name = ("table", "cabinet", "sofa")[index % 3]
        room.add_box(name, np.array([*centre_xy, z]), np.array([*size_xy, height]), yaw, open_bottom=kind == "shell")
    return room


@dataclass(frozen=True)
class Truth:
    """Exact answers at points: distance to the nearest triangle, its class, signed distance, and where either
    sign is right (on a surface, or where an open shell's winding number is near a half)."""

    distance: np.ndarray
    nearest_class: np.ndarray
    other_class_distance: np.ndarray  # to the nearest triangle of a class other than the nearest's
    class_sure: np.ndarray
    signed: np.ndarray
    sign_unsure: np.ndarray


def exact(room: Room, scene: Scene, points: np.ndarray) -> Truth:
    """Exact answers at world points [N, 3], by means apart from the grids."""
    mesh = scene.mesh
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    query = o3d.core.Tensor(points.astype(np.float32))
    closest = raycaster.compute_closest_points(query)
    distance = np.linalg.norm(closest["points"].numpy() - points, axis=1)
    nearest_class = mesh.face_class[closest["primitive_ids"].numpy()]
    others = np.full(len(points), np.inf)  # the distance to the nearest triangle of another class
    for c in np.unique(mesh.face_class):
        of_class = o3d.t.geometry.RaycastingScene()
        faces = mesh.faces[mesh.face_class == c]
        of_class.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(faces.astype(np.uint32)))
        d = of_class.compute_distance(query).numpy()
        others = np.where(nearest_class != c, np.minimum(others, d), others)
    inside = np.zeros(len(points), bool)
    for centre, half, yaw in room.solids:
        local = points - centre
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.column_stack([c * local[:, 0] + s * local[:, 1], -s * local[:, 0] + c * local[:, 1], local[:, 2]])
        inside |= np.all(np.abs(local) < half, axis=1)
    unsure = distance < SURE
    for shell in room.shells:
        winding = igl.winding_number(shell.vertices.astype(np.float64), shell.faces.astype(np.int64),
                                     points.astype(np.float64))
        inside |= np.abs(winding) > 0.5
        unsure |= np.abs(np.abs(winding) - 0.5) < 0.1
    x0, y0, x1, y1 = room.floor_extent
    on_floor = (points[:, 0] > x0) & (points[:, 0] < x1) & (points[:, 1] > y0) & (points[:, 1] < y1)
    below = on_floor & (points[:, 2] < room.floor_top)
    signed = np.where(inside, -distance, distance)
    signed = np.where(below, points[:, 2] - room.floor_top, signed)  # the depth rule below a floor's top
    # A column at the slab's edge is a floor's or not as a ray down it grazes the edge: either sign is right there.
    inside_grown = (points[:, 0] > x0 - CELL) & (points[:, 0] < x1 + CELL) & (points[:, 1] > y0 - CELL) & (
        points[:, 1] < y1 + CELL)
    edge = inside_grown & (np.minimum.reduce([np.abs(points[:, 0] - x0), np.abs(x1 - points[:, 0]),
                                              np.abs(points[:, 1] - y0), np.abs(y1 - points[:, 1])]) < CELL)
    return Truth(distance, nearest_class, others, others > distance + SURE, signed,
                 unsure | edge | (np.abs(points[:, 2] - room.floor_top) < SURE))


def _grid_nodes_near_surfaces(scene: Scene, rng: np.random.Generator, count: int) -> np.ndarray:
    """Flat indices of grid nodes near surfaces (surface samples moved up to 12 cm, snapped) and anywhere."""
    mesh = trimesh.Trimesh(scene.mesh.vertices, scene.mesh.faces, process=False)
    on_surface = trimesh.sample.sample_surface(mesh, count, seed=int(rng.integers(2**31)))[0]
    moved = on_surface + rng.normal(size=on_surface.shape) * rng.uniform(0, 0.12, (count, 1))
    index = np.rint((moved - scene.origin) / scene.cell).astype(np.int64)
    index = np.clip(index, 0, np.asarray(scene.shape) - 1)
    anywhere = rng.integers(0, scene.shape, (count // 4, 3))
    return np.ravel_multi_index(np.concatenate([index, anywhere]).T, scene.shape)


def _load(room: Room, unit: float, mirror: bool, folder: Path) -> tuple[Room, Scene]:
    """The room written and loaded as a user's file; the grids' self-check must not have found a fault."""
    path = folder / "room.obj"
    room.write_obj(path, unit, mirror)
    scene = load_scene(path, scale=unit, cell=CELL, padding=PADDING, cache_dir=folder / "cache")
    wait_for_cache_writes()
    assert not scene.grid_warnings
    return room.mirrored(mirror), scene


@given(room=rooms(), unit=st.sampled_from([1.0, 0.01]), mirror=st.booleans(), seed=st.integers(0, 2**16))
def test_grid_nodes_have_the_exact_sign_distance_and_class(room: Room, unit: float, mirror: bool, seed: int) -> None:
    """At nodes near the surfaces: the sign right wherever a node is more than 2 mm from a surface, the distance
    exact within the band, within the interpolation's bound beyond it, the class of the nearest triangle."""
    with tempfile.TemporaryDirectory() as folder:
        room, scene = _load(room, unit, mirror, Path(folder))
    rng = np.random.default_rng(seed)
    flat = _grid_nodes_near_surfaces(scene, rng, 4000)
    index = np.stack(np.unravel_index(flat, scene.shape), axis=1)
    points = scene.origin + scene.cell * index
    truth = exact(room, scene, points)
    sdf = scene.sdf.reshape(-1)[flat].astype(np.float64)
    wrong_sign = ~truth.sign_unsure & (np.sign(sdf) != np.sign(truth.signed))
    assert not wrong_sign.any(), _describe("sign", points, sdf, truth, wrong_sign, room)
    in_band = truth.distance < BAND
    off = np.abs(sdf - truth.signed)
    bound = np.where(in_band, DISTANCE_TOLERANCE, BEYOND_BAND_BOUND)
    bound = np.where(truth.signed < np.minimum(-truth.distance, -SURE), np.inf, bound)  # inside: |sdf| of the depth
    wrong_distance = ~truth.sign_unsure & (off > bound)
    assert not wrong_distance.any(), _describe("distance", points, sdf, truth, wrong_distance, room)
    classes = scene.classes.reshape(-1)[flat]
    wrong_class = in_band & truth.class_sure & (truth.signed > 0) & (classes != truth.nearest_class)
    assert not wrong_class.any(), _describe("class", points, classes, truth, wrong_class, room)


@given(room=rooms(), unit=st.sampled_from([1.0, 0.01]), seed=st.integers(0, 2**16))
def test_sdf_between_nodes_has_the_exact_sign(room: Room, unit: float, seed: int) -> None:
    """``sdf_at`` anywhere (between nodes): the sign right farther than half a cell from a surface, and just
    above the floor's top (1 to 8 cm) the height above it."""
    with tempfile.TemporaryDirectory() as folder:
        room, scene = _load(room, unit, False, Path(folder))
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = room.floor_extent
    lo, hi = scene.bounds
    points = rng.uniform(lo, hi, (3000, 3))
    truth = exact(room, scene, points)
    sdf = scene.sdf_at(points)
    sure = ~truth.sign_unsure & (truth.distance > OFF_NODE_SURE)
    wrong_sign = sure & (np.sign(sdf) != np.sign(truth.signed))
    assert not wrong_sign.any(), _describe("sign", points, sdf, truth, wrong_sign, room)
    heights = rng.uniform(0.01, 0.08, 1000)
    above = np.column_stack([rng.uniform(x0 + 0.05, x1 - 0.05, 1000), rng.uniform(y0 + 0.05, y1 - 0.05, 1000),
                             room.floor_top + heights])
    truth = exact(room, scene, above)
    # The floor nearest, and every other surface far enough that the interpolation's nodes are nearest it too.
    clear = (truth.distance > heights - 1e-4) & (truth.nearest_class == CLASS_INDEX["floor"]) & (
        truth.other_class_distance > heights + 2 * CELL) & (truth.signed > 0) & ~truth.sign_unsure
    sdf = scene.sdf_at(above)
    wrong = clear & (np.abs(sdf - heights) > 1e-3)
    assert not wrong.any(), _describe("height above the floor", above, sdf, truth, wrong, room)


def _describe(what: str, points: np.ndarray, values: np.ndarray, truth: Truth, wrong: np.ndarray, room: Room) -> str:
    first = np.flatnonzero(wrong)[:5]
    rows = "; ".join(f"{np.round(points[i], 4).tolist()}: grid {values[i]:+.4f}, exact {truth.signed[i]:+.4f} "
                     f"(class {truth.nearest_class[i]})" for i in first)
    return (f"{wrong.sum()} of {len(wrong)} points with a wrong {what} (floor top {room.floor_top:.6f}, "
            f"{len(room.parts)} parts): {rows}")


def test_the_classes_the_generated_rooms_use_are_known() -> None:
    """The generator's names are words of the label table (else the room's floor would be misc)."""
    assert {"floor", "wall", "table", "cabinet", "sofa"} <= set(CLASS_INDEX)


def _assert_heights_above_the_floor(scene: Scene) -> None:
    rng = np.random.default_rng(0)
    # 0.5 cm to 30 cm, the walls 80 cm off: the floor is the nearest surface at the point and at every node that
    # interpolates it, up to the coarsest cells' (a linear field: trilinear interpolation is exact).
    for height in np.arange(1, 61) * 0.005:
        points = np.column_stack([rng.uniform(-1.7, 1.7, 500), rng.uniform(-2.2, 2.2, 500), np.full(500, height)])
        np.testing.assert_allclose(scene.sdf_at(points), height, atol=1e-4, err_msg=f"{height} m above the floor")


@pytest.mark.parametrize("thickness", [0.1, 0.02, 0.05, 0.2])
def test_a_room_with_a_floor_slab_reads_the_height_above_it(thickness: float, tmp_path: Path) -> None:
    """The room reads every height above the floor from 0.5 to 30 cm (it read -0.01 to -0.06 from 1 to 6 cm above a
    10 cm slab)."""
    _, scene = _load(slab_room(thickness), 1.0, False, tmp_path)
    _assert_heights_above_the_floor(scene)


def test_a_cache_file_with_wrong_grids_is_reported_removed_and_rebuilt(tmp_path: Path) -> None:
    """A cache file of readable but wrong grids (the fault of issue 24 written into it: inside from 2 to 6 cm above
    the floor) fails the self-check at load: the load says so, and builds and caches right grids."""
    _, scene = _load(slab_room(0.1), 1.0, False, tmp_path)
    (cached,) = (tmp_path / "cache").glob("*.npz")
    with np.load(cached) as data:
        grids = {key: data[key] for key in data.files}
    floor = int(round(-scene.origin[2] / scene.cell))
    grids["sdf"][:, :, floor + 1:floor + 4] *= -1
    np.savez(cached, **grids)
    again = load_scene(tmp_path / "room.obj", cache_dir=tmp_path / "cache")
    wait_for_cache_writes()
    assert any("cached grids" in w and "failed their check" in w for w in again.grid_warnings), again.grid_warnings
    _assert_heights_above_the_floor(again)
    third = load_scene(tmp_path / "room.obj", cache_dir=tmp_path / "cache")
    assert not third.grid_warnings and np.array_equal(third.sdf, scene.sdf)  # the rebuilt file is right


def test_a_damaged_cache_file_is_rebuilt(tmp_path: Path) -> None:
    """4 KB zeroed in the middle of the cache file (a bad sector, an interrupted copy): a rebuild, no traceback."""
    _, scene = _load(slab_room(0.1), 1.0, False, tmp_path)
    (cached,) = (tmp_path / "cache").glob("*.npz")
    with cached.open("r+b") as stream:
        stream.seek(cached.stat().st_size // 2)
        stream.write(bytes(4096))
    again = load_scene(tmp_path / "room.obj", cache_dir=tmp_path / "cache")
    assert np.array_equal(again.sdf, scene.sdf)


def test_grids_that_fail_their_check_are_rebuilt_with_exact_signs(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """With the surface tolerance at 0 the sign rule is the one before issue 24's fix: the built grids fail their
    check, the load says so and rebuilds with every sign near a surface its own, and the floor reads right."""
    monkeypatch.setattr(paak.grids, "SURFACE_TOLERANCE", 0.0)
    path = tmp_path / "room.obj"
    slab_room(0.1).write_obj(path, 1.0, False)
    scene = load_scene(path, cache_dir=tmp_path / "cache")
    assert any("rebuilt with exact signs" in w for w in scene.grid_warnings), scene.grid_warnings
    assert not any("still fail" in w for w in scene.grid_warnings)
    _assert_heights_above_the_floor(scene)
