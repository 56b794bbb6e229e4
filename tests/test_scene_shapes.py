"""Scenes as designers get them (issue 25): no names, y up, centimetres, one-mesh scans; real files throughout."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from rooms import FURNITURE, furnished_room, write_scene
from scipy.spatial import cKDTree

from paak.classes import CLASS_NAMES
from paak.cli import main
from paak.grid_cache import wait_for_cache_writes
from paak.grids import FOOT_WIDTH, standable
from paak.io.mesh_export import write_obj, write_ply
from paak.io.scenes import load_scene_mesh
from paak.placement.search import FURNITURE_REACH, floor_under_furniture
from paak.resources import resource
from paak.scene import load_scene

ROOMS = Path(str(resource("rooms")))
NAMED_ROOMS = ("living", "bedroom", "kitchen", "dining", "office", "cluttered")
# Classes that are neither architecture nor something a body sits, lies or leans on: any of them may be read as
# any other ('objects': a lamp, a plant, a television).
OTHER = {"objects", "lighting", "plant", "tv_monitor", "appliances", "furniture", "misc", "sink"}


def _group(name: str) -> str:
    return "other" if name in OTHER else name


@given(kinds=st.lists(st.sampled_from(FURNITURE), min_size=1, max_size=6),
       yaw=st.floats(-np.pi, np.pi), floor_top=st.sampled_from([0.0, 0.013, 0.5, -0.72]),
       slab=st.sampled_from([0.02, 0.1, 0.3]), up=st.sampled_from(["y", "z"]), unit=st.sampled_from([1.0, 0.01]),
       one_mesh=st.booleans())
def test_generated_rooms_read_right(tmp_path_factory: pytest.TempPathFactory, kinds: list[str], yaw: float,
                                    floor_top: float, slab: float, up: str, unit: float, one_mesh: bool) -> None:
    """Whatever the up axis, unit, turn and height of the floor, a room with no names reads z up, in metres, with
    its floor, walls and every piece of furniture in its class (each piece's own faces, even in one mesh)."""
    objects = furnished_room(kinds, [yaw + 0.7 * i for i in range(len(kinds))], floor_top, slab)
    path = tmp_path_factory.mktemp("room") / ("room.ply" if one_mesh else "room.obj")
    write_scene(path, objects, up, unit, names=False)
    mesh = load_scene_mesh(path)
    assert mesh.up is not None and mesh.up.axis == up, mesh.up
    assert mesh.unit.scale == unit
    low = mesh.vertices.min(axis=0)
    assert abs(float(low[2]) - (floor_top - slab)) < 1e-3
    start = 0
    for cls, _, piece in objects:
        faces = np.arange(start, start + len(piece.faces))
        start += len(piece.faces)
        found = {CLASS_NAMES[c] for c in np.unique(mesh.face_class[faces])}
        assert found == {cls}, (cls, found, mesh.class_rows())


@pytest.mark.parametrize("room", NAMED_ROOMS)
def test_validation_rooms_without_names(tmp_path: Path, room: str) -> None:
    """The named rooms with every name replaced by 'Mesh.000'..., as a y-up OBJ in centimetres and as one y-up
    PLY: their seats, beds, tables and counters are found where the names put them (docs/architecture.md has the
    agreement measured per room)."""
    named = load_scene_mesh(ROOMS / f"{room}.glb")
    obj, ply = tmp_path / f"{room}.obj", tmp_path / f"{room}.ply"
    write_obj(obj, named, up="y", unit=0.01, names=[f"Mesh.{i:03d}" for i in range(len(named.object_names))])
    write_ply(ply, named, up="y")
    area = _areas(named)
    for path in (obj, ply):
        mesh = load_scene_mesh(path)
        assert mesh.up is not None and mesh.up.axis == "y"
        np.testing.assert_allclose(mesh.vertices[mesh.faces], named.vertices[named.faces], atol=2e-5)
        same = np.array([_group(CLASS_NAMES[a]) == _group(CLASS_NAMES[b])
                         for a, b in zip(named.face_class, mesh.face_class, strict=True)])
        # measured 0.88 (the kitchen: its sink, stove and fridge read as counters) to 0.99
        assert area[same].sum() / area.sum() > 0.85, path.name
        for kind in ("chair", "sofa", "bed", "table", "stool"):
            wanted = named.face_class == CLASS_NAMES.index(kind)
            if wanted.any():  # most of each kind's area is read as that kind
                assert area[wanted & same].sum() > 0.7 * area[wanted].sum(), (path.name, kind)


def _areas(mesh) -> np.ndarray:
    corners = mesh.vertices[mesh.faces].astype(np.float64)
    return np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) / 2


def test_names_still_win(tmp_path: Path) -> None:
    """A scene that mixes names and 'Mesh.001': named objects keep the name's class, the others are measured."""
    objects = furnished_room(["chair", "table"], [0.0, 0.3])
    objects[-1] = ("cabinet", "cabinet", objects[-1][2])  # a table the designer named 'cabinet'
    path = tmp_path / "mixed.obj"
    write_scene(path, objects, "z", 1.0, names=True)
    mesh = load_scene_mesh(path)
    sources = {name.rsplit("_", 1)[0]: (CLASS_NAMES[c], s.kind)
               for name, c, s in zip(mesh.object_names, mesh.object_classes, mesh.object_sources, strict=True)}
    assert sources["cabinet"] == ("cabinet", "name") and sources["chair"] == ("chair", "name")
    mesh = load_scene_mesh(path, labels={"chair*": "stool"})
    assert CLASS_NAMES[mesh.object_classes[5]] == "stool" and mesh.object_sources[5].kind == "labels"


def _paak(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_too_large_grids_refused_before_allocating(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A room in centimetres read as metres (--scale 1) is 700 m wide: refused with the size and a hint, exit 2."""
    path = tmp_path / "room_cm.obj"
    write_scene(path, furnished_room(["chair"], [0.0]), "y", 0.01, names=False)
    code, _, err = _paak(capsys, "info", str(path), "--scale", "1")
    assert code == 2, err
    assert "room_cm.obj" in err and "GB" in err and "--scale" in err


def test_info_lists_classes_and_sources(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "scan.ply"
    write_scene(path, furnished_room(["sofa", "table"], [0.2, 1.0]), "y", 1.0, names=False)
    code, out, err = _paak(capsys, "info", str(path))
    assert code == 0, err
    assert "up axis: y (detected" in out
    for cls in ("floor", "wall", "sofa", "table"):
        assert any(cls in line and "geometry" in line for line in out.splitlines()), (cls, out)


@given(boxes=st.lists(st.tuples(st.integers(0, 30), st.integers(0, 30), st.integers(1, 14), st.integers(1, 14),
                                st.sampled_from([0.0, 0.01, 0.45, 3.2])), min_size=1, max_size=4),
       cell=st.sampled_from([0.02, 0.025, 0.05]))
def test_standable_floor_is_the_floor_shrunk_by_half_a_foot(boxes: list, cell: float) -> None:
    """Exact answer on generated floors (rectangles of cells at four heights): a cell is standable when every cell
    within half a foot (in both directions) is floor of its height (within 2 cm), and, without stairs, when it is
    at most 3 m above the lowest standable floor."""
    top = np.full((48, 48), np.nan, np.float32)
    for x, y, w, h, z in boxes:
        top[x:x + w, y:y + h] = z
    reach = int(np.ceil(FOOT_WIDTH / 2 / cell - 1e-9))
    expected = np.zeros(top.shape, bool)
    for i in range(48):
        for j in range(48):
            window = top[max(i - reach, 0):i + reach + 1, max(j - reach, 0):j + reach + 1]
            whole = i - reach >= 0 and j - reach >= 0 and i + reach < 48 and j + reach < 48
            expected[i, j] = whole and bool(np.all(np.abs(window - top[i, j]) <= 0.02))
    if expected.any():
        expected &= top <= top[expected].min() + 3.0
    got = standable(top, cell)
    np.testing.assert_array_equal(np.isfinite(got), expected)
    np.testing.assert_array_equal(got[expected], top[expected])
    assert np.isfinite(standable(top, cell, stairs=True)).sum() >= expected.sum()


def test_no_standing_on_a_strip_or_a_floor_up_in_the_air(tmp_path: Path) -> None:
    """Surfaces named floor that no one could stand on: a strip 6 cm wide, a platform 3.5 m up (no stairs)."""
    objects = furnished_room([], [])
    strip = trimesh.creation.box(extents=(2.0, 0.06, 0.04))
    strip.apply_translation((0, 1.0, 0.9))
    high = trimesh.creation.box(extents=(2.0, 2.0, 0.1))
    high.apply_translation((0, -1.0, 3.5))
    path = tmp_path / "room.obj"
    write_scene(path, [*objects, ("floor", "floor_strip", strip), ("floor", "floor_high", high)], "z", 1.0, names=True)
    scene = load_scene(path, cache_dir=tmp_path)
    heights = scene.floor_height[np.isfinite(scene.floor_height)]
    assert np.abs(heights).max() < 1e-4  # only the room's floor is a floor to stand on
    assert np.isfinite(scene.floor_height).mean() > 0.5


@settings(max_examples=6)  # each example builds a room's grids
@given(kinds=st.lists(st.sampled_from(FURNITURE), min_size=1, max_size=6), yaw=st.floats(0.0, 2 * np.pi),
       floor_top=st.sampled_from([0.0, 0.013, -0.72]))
def test_columns_under_furniture_take_the_nearest_free_floor_within_reach(kinds: list[str], yaw: float,
                                                                         floor_top: float) -> None:
    """The search's floor under furniture (from the nearest floor column cached with the grids) is the free floor's
    height where a free column is within FURNITURE_REACH, by brute force over every free column, and NaN beyond (the
    grid padded 1.6 m beyond the walls); the nearest columns read back from the cache are the ones built."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "room.obj"
        write_scene(path, furnished_room(kinds, [yaw] * len(kinds), floor_top), "z", 1.0, names=True)
        built = load_scene(path, cell=0.05, padding=1.6, cache_dir=Path(folder) / "cache")
        wait_for_cache_writes()
        scene = load_scene(path, cell=0.05, padding=1.6, cache_dir=Path(folder) / "cache")
    assert np.array_equal(scene.floor_nearest, built.floor_nearest) and not scene.grid_warnings
    free = np.argwhere(np.isfinite(scene.floor_height))
    (height,) = np.unique(scene.floor_height[tuple(free.T)])  # one floor: any nearest column has its height
    under = np.argwhere(~np.isfinite(scene.floor_height))
    reach = cKDTree(free).query(under)[0] * scene.cell
    filled = floor_under_furniture(scene)
    np.testing.assert_array_equal(filled[tuple(under.T)], np.where(reach <= FURNITURE_REACH, height, np.nan))
    np.testing.assert_array_equal(filled[tuple(free.T)], height)
    assert np.isnan(filled).any() and (reach <= FURNITURE_REACH).any()  # both sides of the reach are seen
