"""Scene loading (glTF/PLY/OBJ, labels, bad input), the format registry and the sdf/class/floor grids."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import open3d as o3d
import pytest
import trimesh

import paak.grid_cache
import paak.grid_distance
import paak.grids
import paak.scene
from paak import readers
from paak.classes import CLASS_INDEX, CLASS_NAMES, FLOOR
from paak.errors import InputError
from paak.io import formats
from paak.io.clips import Clip
from paak.io.labels import LabelRules, keyword_table, label_rules, override_rules, sidecar_path, tokens
from paak.io.scenes import load_scene_mesh
from paak.scene import build_scene, load_scene

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "paak" / "resources" / "demo" / "living_room.glb"
KENNEY = Path(__file__).resolve().parent / "data" / "kenney"  # CC0 models copied from the kit (README there)
KENNEY_SCALE = 0.64



def names_of(classes: np.ndarray) -> list[str]:
    """Class names of class indices."""
    return [CLASS_NAMES[c] for c in classes]


def test_demo_scene_objects_and_classes() -> None:
    mesh = load_scene_mesh(DEMO)
    counts = Counter(names_of(mesh.object_classes))
    assert counts["floor"] == 12 and counts["wall"] == 17
    assert counts["sofa"] == 1 and counts["bed"] == 1 and counts["chair"] == 6 and counts["table"] == 3
    assert {"lighting", "plant", "shelving", "tv_monitor", "cabinet"} <= set(counts)
    named = dict(zip(mesh.object_names, names_of(mesh.object_classes), strict=True))
    assert named["sofa"] == "sofa" and named["coffee_table"] == "table" and named["dining_chair_1"] == "chair"
    assert mesh.warnings == []
    assert mesh.vertices.dtype == np.float32 and np.isfinite(mesh.vertices).all()
    assert len(mesh.face_class) == len(mesh.faces) == len(mesh.face_object) == len(mesh.face_material)
    low, high = mesh.bounds
    assert low[2] == pytest.approx(-0.093, abs=0.01) and 2.3 < high[2] < 2.5  # floor top at z = 0, walls
    assert 7.0 < high[0] - low[0] < 8.0 and 5.0 < high[1] - low[1] < 5.5


def test_demo_scene_keeps_materials() -> None:
    mesh = load_scene_mesh(DEMO)
    sofa = mesh.object_names.index("sofa")
    colours = {mesh.materials[m].base_color for m in np.unique(mesh.face_material[mesh.face_object == sofa])}
    assert len(colours) == 2 and all(len(c) == 4 for c in colours)


def test_gltf_y_up_becomes_z_up() -> None:
    mesh = load_scene_mesh(KENNEY / "chair.glb", scale=KENNEY_SCALE)
    assert mesh.object_names == ["chair"] and names_of(mesh.object_classes) == ["chair"]
    low, high = mesh.bounds
    assert low[2] == pytest.approx(0.0, abs=1e-4) and 0.8 < high[2] < 0.9  # backrest top
    # the front (glTF +z) faces world -y: the seat reaches further towards -y than towards +y
    assert -low[1] > high[1]
    seat_z = _seat_height(mesh.vertices, mesh.faces)
    assert seat_z == pytest.approx(0.45, abs=0.03)


def _seat_height(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Height of the largest-area up-facing horizontal surface below 0.7 m (the seat)."""
    tri = vertices[faces].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(normal, axis=1)
    z = tri[:, :, 2].mean(axis=1)
    up = (normal[:, 2] > 0.99 * area) & (z > 0.2) & (z < 0.7)
    heights = np.round(z[up], 2)
    totals = {h: area[up][heights == h].sum() for h in np.unique(heights)}
    return float(max(totals, key=totals.get))


def test_keyword_priorities_on_kenney_names() -> None:
    expected = {"cabinetBed": "cabinet", "tableCoffee": "table", "chairDesk": "chair", "loungeSofa": "sofa",
                "bedDouble": "bed", "lampRoundFloor": "lighting", "wallDoorway": "wall", "floorFull": "floor",
                "cabinetTelevision": "cabinet", "televisionModern": "tv_monitor", "bookcaseOpen": "shelving",
                "pottedPlant": "plant", "kitchenFridge": "appliances", "loungeSofaOttoman": "seating"}
    for asset, name in expected.items():
        mesh = load_scene_mesh(KENNEY / f"{asset}.glb")
        assert names_of(mesh.object_classes) == [name], asset


def test_multi_node_asset_is_one_object() -> None:
    mesh = load_scene_mesh(KENNEY / "bedDouble.glb")  # a root node with pillow and cover children
    assert mesh.object_names == ["bedDouble"] and set(mesh.face_object) == {0}


def test_sidecar_and_labels_argument_override(tmp_path: Path) -> None:
    scene = tmp_path / "room.glb"
    scene.write_bytes((KENNEY / "loungeSofa.glb").read_bytes())
    (tmp_path / "room.labels.json").write_text(json.dumps({"LOUNGE*": "bed"}))
    assert names_of(load_scene_mesh(scene).object_classes) == ["bed"]
    assert names_of(load_scene_mesh(scene, labels={"*sofa": "seating"}).object_classes) == ["seating"]


# ---------------------------------------------------------------- grids


@pytest.fixture(scope="module")
def demo_scene(tmp_path_factory: pytest.TempPathFactory) -> paak.scene.Scene:
    return load_scene(DEMO, cell=0.04, cache_dir=tmp_path_factory.mktemp("grids"))


def test_sdf_sign_on_non_watertight_assets(demo_scene: paak.scene.Scene) -> None:
    sofa_seat = [0.5, 3.3, 0.3]  # sofa at (0.45, 3.3) facing +x, seat top at 0.43 m
    points = np.array([sofa_seat, [0.5, 3.3, 0.53], [3.0, 2.5, -0.05], [3.0, 2.5, -0.25],
                       [6.1, 3.8, 0.35], [1.4, 1.75, 0.42]])
    sdf = demo_scene.sdf_at(points)
    assert sdf[0] < -0.05  # inside the cushion
    assert 0.05 < sdf[1] < 0.15  # 10 cm above the seat
    assert sdf[2] < 0 and sdf[3] < -0.2  # below the floor top surface
    assert sdf[4] < 0  # inside the mattress
    assert sdf[5] < 0  # inside a dining chair's seat


def test_sdf_at_is_trilinear_interpolation_of_the_grid(demo_scene: paak.scene.Scene) -> None:
    from scipy import ndimage

    lo, hi = demo_scene.bounds
    points = np.random.default_rng(0).uniform(lo, hi, (20_000, 3))
    cells = ((points - demo_scene.origin) / demo_scene.cell).T
    expected = ndimage.map_coordinates(demo_scene.sdf.astype(np.float64), cells, order=1)
    assert np.allclose(demo_scene.sdf_at(points), expected, atol=1e-9)


def test_sdf_in_free_space_is_the_distance(demo_scene: paak.scene.Scene) -> None:
    point = np.array([[3.0, 2.5, 1.0]])
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(demo_scene.mesh.vertices),
                            o3d.core.Tensor(demo_scene.mesh.faces.astype(np.uint32)))
    exact = raycaster.compute_distance(o3d.core.Tensor(point.astype(np.float32))).numpy()
    assert demo_scene.sdf_at(point)[0] == pytest.approx(exact[0], abs=0.01)
    assert demo_scene.sdf_at(np.array([[20.0, 2.5, 1.0]]))[0] > 10  # grows outside the grid


def test_grids_agree_with_exact_queries(demo_scene: paak.scene.Scene) -> None:
    """Grid nodes against Open3D's exact distance and libigl's winding number computed here, node by node."""
    import igl

    mesh = demo_scene.mesh
    rng = np.random.default_rng(3)
    flat = rng.choice(demo_scene.sdf.size, 60_000, replace=False)
    index = np.stack(np.unravel_index(flat, demo_scene.shape), axis=1)
    points = demo_scene.origin + demo_scene.cell * index
    above_floors = points[:, 2] > 1e-3  # below the demo's floor top (z = 0) the sdf is the depth (test above)
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    exact = raycaster.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
    grid = np.abs(demo_scene.sdf.reshape(-1)[flat])
    cells = exact / demo_scene.cell
    error = np.abs(grid - exact) / demo_scene.cell  # in cells
    near = above_floors & (cells <= paak.grids.EXACT_BAND_CELLS)
    assert near.sum() > 2000 and error[near].max() < 1e-3  # contact, clearance and capsules: exact
    ring = above_floors & (cells > paak.grids.EXACT_BAND_CELLS) & (cells <= 2 * paak.grids.EXACT_BAND_CELLS)
    assert error[ring].max() < 1.0 and np.percentile(error[ring], 99) < 0.4
    far = above_floors & (cells > 2 * paak.grids.EXACT_BAND_CELLS)  # interpolated from coarser levels
    assert far.sum() > 10_000 and error[far].max() < 2.5 and np.percentile(error[far], 99) < 1.25
    winding = np.stack([igl.fast_winding_number(mesh.vertices.astype(np.float64), mesh.object_faces(o), points)
                        for o in range(len(mesh.object_names))])
    clear = above_floors & np.all(np.abs(np.abs(winding) - 0.5) > 0.1, axis=0)  # open shells give w ~ 0.5
    inside = np.any(np.abs(winding) > 0.5, axis=0)
    assert clear.sum() > 50_000 and inside[clear].sum() > 500
    # An open shell's winding number also varies away from its surface, where a sign copied from a coarser
    # node can differ: the bed's open mattress holds the few such nodes (as it did before the pyramid).
    wrong = (demo_scene.sdf.reshape(-1)[flat] < 0) != inside
    assert wrong[clear].mean() < 3e-4


def test_planar_triangles_give_open3d_distances_and_classes() -> None:
    """The in-plane tables of triangles across an axis (slanted ones within, a degenerate one among them) against
    Open3D's closest points at every node of a small grid, within and beyond the tables' reach."""
    rng = np.random.default_rng(5)
    triangles = rng.uniform(0.0, 1.0, (60, 3, 3))
    axis = np.arange(60) % 3
    triangles[np.arange(60), :, axis] = rng.uniform(0.0, 1.0, (60, 1))  # each in a plane across its axis
    triangles[0:18:3, :, 0] = triangles[0, 0, 0]  # six sharing a plane (x)
    triangles[7] = [[0.2, 0.3, 0.5], [0.6, 0.3, 0.5], [0.4, 0.3, 0.5]]  # degenerate: a segment
    triangles[8, :, axis[8]] += [0.0, 5e-7, -5e-7]  # within PLANE_TOLERANCE of a plane
    corner = np.array([[0.1, 0.6, 0.2], [0.7, 0.6, 0.2], [0.7, 0.6, 0.9], [0.1, 0.6, 0.9]])  # a rectangle at y = 0.6
    triangles = np.concatenate([triangles, corner[[[0, 1, 2], [0, 2, 3]]],  # its two halves: one rectangle
                                corner[[[0, 1, 2], [0, 1, 3]]] + [0.1, 0.1, 0.0]])  # overlapping halves: not one
    classes = rng.integers(1, 40, len(triangles)).astype(np.uint8)
    classes[60] = classes[61]
    planar = paak.grid_distance.PlanarTriangles(triangles, classes)
    assert sum(len(plane.rectangles) for plane in planar.planes) == 1
    grid = paak.grid_distance.GridLevel(np.array([-0.3, -0.3, -0.3]), 0.05, (33, 33, 33))
    flat = np.arange(np.prod(grid.shape))
    reach = 0.12
    distance, found_class = planar.exact(grid, reach)(flat)
    points = grid.centres(flat)
    raycaster = o3d.t.geometry.RaycastingScene()
    vertices = triangles.reshape(-1, 3).astype(np.float32)
    faces = np.arange(len(vertices)).reshape(-1, 3)
    raycaster.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(faces.astype(np.uint32)))
    result = raycaster.compute_closest_points(o3d.core.Tensor(points))
    exact = np.linalg.norm(result["points"].numpy() - points, axis=1)
    assert np.abs(distance - exact).max() < 2e-6
    near = exact < reach
    assert near.mean() > 0.2 and (~near).mean() > 0.2  # both the tables and Open3D's queries answered
    import igl

    for c in np.unique(found_class[near]):  # a triangle of the class found is nearest (ties: either's class)
        at = near & (found_class == c)
        squared, _, _ = igl.point_mesh_squared_distance(points[at].astype(np.float64), vertices.astype(np.float64),
                                                        faces[classes == c])
        assert np.abs(np.sqrt(squared) - exact[at]).max() < 2e-6


@pytest.mark.slow
def test_open3d_is_imported_without_its_machine_learning_package() -> None:
    """The grids skip open3d.ml's import (scikit-learn and more, 1.5-2 s), and a later import still gets it."""
    check = ("import sys; import paak.grids; assert 'open3d' in sys.modules and 'sklearn' not in sys.modules; "
             "import open3d.ml; assert hasattr(open3d.ml, 'datasets') and 'sklearn' in sys.modules")
    subprocess.run([sys.executable, "-c", check], check=True, cwd=ROOT, timeout=120)


@pytest.mark.parametrize(("first", "variable", "expected"), [("paak", None, False), ("numpy", None, False),
                                                               ("paak", "1", True)])
def test_numpy_writes_big_arrays_without_huge_pages(first: str, variable: str | None, expected: bool) -> None:
    """Importing paak turns numpy's transparent huge pages off (their first write is 25 times slower on this
    VM), whether numpy came first or not, unless the user asked for them."""
    environment = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if variable is not None:
        environment["NUMPY_MADVISE_HUGEPAGE"] = variable
    other = "numpy" if first == "paak" else "paak"
    check = (f"import {first}, {other}; from numpy._core import multiarray; "
             f"assert multiarray._get_madvise_hugepage() is {expected}")
    subprocess.run([sys.executable, "-c", check], check=True, cwd=ROOT, timeout=60, env=environment)


def test_class_grid_and_floor_height(demo_scene: paak.scene.Scene) -> None:
    classes = demo_scene.class_at(np.array([[0.5, 3.3, 0.45], [3.0, 2.5, 0.03], [6.1, 3.5, 0.55]]))
    assert names_of(classes) == ["sofa", "floor", "bed"]
    heights = demo_scene.floor_height_at(np.array([[3.0, 2.5], [6.1, 3.8], [-0.05, 2.5], [50.0, 0.0]]))
    assert heights[0] == pytest.approx(0.0, abs=1e-4)
    assert np.isnan(heights[1:]).all()  # under the bed, under a wall, off the grid
    assert demo_scene.sdf.dtype == np.float32 and demo_scene.classes.dtype == np.uint8
    assert demo_scene.floor_height.shape == demo_scene.sdf.shape[:2]


def test_cache_is_used_and_identical(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "stool.ply"
    trimesh.creation.box((0.4, 0.4, 0.45)).export(path)
    mesh = load_scene_mesh(path, labels={"stool": "stool"})
    first = build_scene(mesh, cell=0.04, cache_dir=tmp_path)

    def no_rebuild(*args: object) -> None:
        raise AssertionError("grids rebuilt although cached")

    monkeypatch.setattr(paak.grids, "compute_grids", no_rebuild)
    second = build_scene(mesh, cell=0.04, cache_dir=tmp_path)  # waits for the first one's cache file, if need be
    assert [file.name for file in tmp_path.iterdir() if file.suffix == ".npz"] == [paak.grid_cache.cache_path(
        mesh, 0.04, 0.3, tmp_path).name]  # and no temporary file left
    for name in ("sdf", "classes", "floor_height", "origin"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    with pytest.raises(AssertionError, match="rebuilt"):
        build_scene(mesh, cell=0.05, cache_dir=tmp_path)  # other grid parameters: another key


def test_the_cache_is_written_behind_the_grids(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "stool.ply"
    trimesh.creation.box((0.4, 0.4, 0.45)).export(path)
    mesh = load_scene_mesh(path)
    disk_free = threading.Event()
    write = paak.grid_cache.write_cache

    def slow_disk(*args: Any) -> None:
        assert disk_free.wait(30)
        write(*args)

    monkeypatch.setattr(paak.grid_cache, "write_cache", slow_disk)
    scene = build_scene(mesh, cell=0.04, cache_dir=tmp_path)  # returns while the disk is still busy
    cached = paak.grid_cache.cache_path(mesh, 0.04, 0.3, tmp_path)
    assert scene.sdf.shape == paak.scene.grid_box(mesh, 0.04)[1] and not cached.exists()
    disk_free.set()
    paak.grid_cache.wait_for_cache_writes()
    with np.load(cached) as data:
        np.testing.assert_array_equal(data["sdf"], scene.sdf)


def test_a_process_that_built_grids_leaves_their_cache_file_when_it_ends(tmp_path: Path) -> None:
    path = tmp_path / "stool.ply"
    trimesh.creation.box((0.4, 0.4, 0.45)).export(path)
    build = f"from paak.scene import load_scene; load_scene({str(path)!r}, cell=0.04, cache_dir={str(tmp_path)!r})"
    subprocess.run([sys.executable, "-c", build], check=True, timeout=120)
    assert paak.grid_cache.cache_path(load_scene_mesh(path), 0.04, 0.3, tmp_path).is_file()


def test_cache_dir_from_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PAAK_CACHE_DIR", str(tmp_path))
    assert paak.grid_cache.cache_path(load_scene_mesh(DEMO), 0.02, 0.3).parent == tmp_path


def test_small_box_floor_and_ply_labels(tmp_path: Path) -> None:
    floor = trimesh.creation.box((2.0, 2.0, 0.1))
    floor.apply_translation((0, 0, -0.05))
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    box.apply_translation((0, 0, 0.2))
    both = trimesh.util.concatenate([floor, box])
    labels = np.concatenate([np.full(len(floor.faces), FLOOR), np.full(len(box.faces), CLASS_INDEX["stool"])])
    path = tmp_path / "scan.ply"
    _write_labelled_ply(path, both, labels)
    mesh = load_scene_mesh(path)
    assert sorted(names_of(mesh.object_classes)) == ["floor", "stool"] and mesh.warnings == []
    scene = build_scene(mesh, cell=0.04, cache_dir=tmp_path)
    sdf = scene.sdf_at(np.array([[0, 0, 0.2], [0, 0, 0.6], [0.8, 0.8, -0.2], [0.8, 0.8, 0.5]]))
    assert sdf[0] < -0.15 and sdf[1] == pytest.approx(0.2, abs=0.01) and sdf[2] < 0
    assert sdf[3] == pytest.approx(0.5, abs=0.01)
    assert names_of(scene.class_at(np.array([[0, 0, 0.45], [0.8, 0.8, 0.05]]))) == ["stool", "floor"]


def _write_labelled_ply(path: Path, mesh: trimesh.Trimesh, face_labels: np.ndarray) -> None:
    """An ASCII PLY with an integer 'label' property per face."""
    lines = ["ply", "format ascii 1.0", f"element vertex {len(mesh.vertices)}", "property float x",
             "property float y", "property float z", f"element face {len(mesh.faces)}",
             "property list uchar int vertex_indices", "property int label", "end_header"]
    lines += [f"{x} {y} {z}" for x, y, z in mesh.vertices]
    lines += [f"3 {a} {b} {c} {lab}" for (a, b, c), lab in zip(mesh.faces, face_labels, strict=True)]
    path.write_text("\n".join(lines) + "\n")


def test_obj_groups_are_objects(tmp_path: Path) -> None:
    path = tmp_path / "room.obj"
    scene = trimesh.Scene({"sofa_1": trimesh.creation.box((1, 1, 1)), "thing": trimesh.creation.icosphere()})
    scene.export(path)
    mesh = load_scene_mesh(path)
    named = dict(zip(mesh.object_names, names_of(mesh.object_classes), strict=True))
    assert named["sofa_1"] == "sofa" and named["thing"] == "misc"
    assert any("thing" in w for w in mesh.warnings)


def test_scale_multiplies_coordinates() -> None:
    base = load_scene_mesh(DEMO)
    double = load_scene_mesh(DEMO, scale=2.0)
    np.testing.assert_allclose(double.vertices, 2 * base.vertices, rtol=1e-6)
    assert double.digest != base.digest


# ---------------------------------------------------------------- bad input


def _assert_input_error(path: Path, match: str, **kwargs: object) -> InputError:
    with pytest.raises(InputError, match=match) as caught:
        load_scene_mesh(path, **kwargs)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)
    return caught.value


def test_missing_file(tmp_path: Path) -> None:
    _assert_input_error(tmp_path / "nope.glb", "not found")


def test_unsupported_extension(tmp_path: Path) -> None:
    path = tmp_path / "scene.fbx"
    path.write_bytes(b"whatever")
    _assert_input_error(path, "unsupported")


def test_not_a_mesh(tmp_path: Path) -> None:
    path = tmp_path / "notes.glb"
    path.write_text("hello, I am text")
    _assert_input_error(path, "not a GLB")
    obj = tmp_path / "notes.obj"
    obj.write_text("hello, I am text\n")
    _assert_input_error(obj, "no triangles|not a readable mesh")


def test_corrupt_glb(tmp_path: Path) -> None:
    data = DEMO.read_bytes()
    path = tmp_path / "cut.glb"
    path.write_bytes(data[: len(data) // 3])
    _assert_input_error(path, "corrupt")
    garbled = tmp_path / "garbled.glb"
    garbled.write_bytes(data[:20] + bytes(range(256)) * 8)
    _assert_input_error(garbled, "corrupt")


def test_a_gltf_of_the_wrong_structure_names_the_file(tmp_path: Path) -> None:
    """Members of the wrong type or pointing nowhere, as a damaged or hand-written file has them."""
    triangle = {"attributes": {"POSITION": 0}}
    damaged = [
        [1, 2, 3],  # not an object
        {"nodes": "chair"},
        {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "meshes": [{"primitives": [triangle]}]},  # no accessor
        {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "meshes": [{"primitives": [triangle]}],
         "accessors": [{"bufferView": 0, "componentType": 5126, "type": "VEC3", "count": 3}],
         "bufferViews": [{"buffer": 0, "byteLength": 36}], "buffers": [{"byteLength": 36}]},  # no binary chunk
        {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "meshes": [{"primitives": [triangle]}],
         "accessors": [{"bufferView": 0, "componentType": 1, "type": "VEC3", "count": 3}],
         "bufferViews": [{"buffer": 0, "byteLength": 36}],
         "buffers": [{"uri": "data:application/octet-stream;base64," + "A" * 48, "byteLength": 36}]},  # bad type
    ]
    for i, document in enumerate(damaged):
        path = tmp_path / f"damaged{i}.gltf"
        path.write_text(json.dumps(document))
        _assert_input_error(path, "corrupt")


def test_empty_scene(tmp_path: Path) -> None:
    path = tmp_path / "empty.gltf"
    gltf = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"name": "chair"}]}
    path.write_text(json.dumps(gltf))
    _assert_input_error(path, "no triangles")


def test_nan_vertices(tmp_path: Path) -> None:
    box = trimesh.creation.box()
    vertices = box.vertices.copy()
    vertices[0, 0] = np.nan
    path = tmp_path / "nan.ply"
    trimesh.Trimesh(vertices, box.faces, process=False).export(path)
    _assert_input_error(path, "NaN")


def test_bad_sidecar_json(tmp_path: Path) -> None:
    path = tmp_path / "room.glb"
    path.write_bytes(DEMO.read_bytes())
    (tmp_path / "room.labels.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON") as caught:
        load_scene_mesh(path)
    assert "room.labels.json" in str(caught.value)


def test_unknown_class_in_sidecar(tmp_path: Path) -> None:
    path = tmp_path / "room.glb"
    path.write_bytes(DEMO.read_bytes())
    (tmp_path / "room.labels.json").write_text(json.dumps({"sofa": "spaceship"}))
    with pytest.raises(InputError, match="unknown class 'spaceship'") as caught:
        load_scene_mesh(path)
    assert "room.labels.json" in str(caught.value)
    with pytest.raises(InputError, match="unknown class"):
        load_scene_mesh(DEMO, labels={"sofa": "spaceship"})


def test_ply_without_labels_is_classed_by_shape(tmp_path: Path) -> None:
    path = tmp_path / "scan.ply"
    box = trimesh.creation.box(extents=(0.6, 0.6, 0.95))  # a closed box standing 0.95 m high: a counter's top
    box.apply_translation((0, 0, 0.475))
    box.export(path)
    mesh = load_scene_mesh(path)
    assert [CLASS_NAMES[c] for c in mesh.object_classes] == ["counter"]
    assert mesh.object_sources[0].kind == "geometry"
    assert len(mesh.warnings) == 1 and "scan.ply" in mesh.warnings[0] and "geometry" in mesh.warnings[0]


def test_ply_label_out_of_range(tmp_path: Path) -> None:
    path = tmp_path / "scan.ply"
    box = trimesh.creation.box()
    _write_labelled_ply(path, box, np.full(len(box.faces), 99))
    _assert_input_error(path, "outside the mpcat40 range")


def test_ply_binary_labels_and_vertex_votes(tmp_path: Path) -> None:
    floor = trimesh.creation.box((2.0, 2.0, 0.1))
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    box.apply_translation((0, 0, 0.3))
    both = trimesh.util.concatenate([floor, box])
    stool = CLASS_INDEX["stool"]
    face_labels = np.concatenate([np.full(len(floor.faces), FLOOR), np.full(len(box.faces), stool)])
    vertex_labels = np.concatenate([np.full(len(floor.vertices), FLOOR), np.full(len(box.vertices), stool)])
    for endian in "<>":
        faces_path, vertices_path = tmp_path / f"faces{endian == '>'}.ply", tmp_path / f"vertices{endian == '>'}.ply"
        _write_binary_ply(faces_path, both, endian, face_labels=face_labels)
        _write_binary_ply(vertices_path, both, endian, vertex_labels=vertex_labels)
        for path in (faces_path, vertices_path):
            mesh = load_scene_mesh(path)
            np.testing.assert_array_equal(mesh.face_class, face_labels)
            assert names_of(mesh.object_classes) == ["floor", "stool"] and mesh.warnings == []


def _write_binary_ply(path: Path, mesh: trimesh.Trimesh, endian: str, face_labels: np.ndarray | None = None,
                      vertex_labels: np.ndarray | None = None) -> None:
    """A binary PLY with a uchar face 'label' or a ushort vertex 'category' property."""
    encoding = "binary_little_endian" if endian == "<" else "binary_big_endian"
    vertex_type = [("x", f"{endian}f4"), ("y", f"{endian}f4"), ("z", f"{endian}f4")]
    face_type = [("n", "u1"), ("indices", f"{endian}i4", 3)]
    head = ["ply", f"format {encoding} 1.0", f"element vertex {len(mesh.vertices)}", "property float x",
            "property float y", "property float z"]
    if vertex_labels is not None:
        head.append("property ushort category")
        vertex_type.append(("category", f"{endian}u2"))
    head += [f"element face {len(mesh.faces)}", "property list uchar int vertex_indices"]
    if face_labels is not None:
        head.append("property uchar label")
        face_type.append(("label", "u1"))
    vertices, faces = np.zeros(len(mesh.vertices), vertex_type), np.zeros(len(mesh.faces), face_type)
    vertices["x"], vertices["y"], vertices["z"] = mesh.vertices.T
    faces["n"], faces["indices"] = 3, mesh.faces
    if vertex_labels is not None:
        vertices["category"] = vertex_labels
    if face_labels is not None:
        faces["label"] = face_labels
    path.write_bytes(("\n".join([*head, "end_header"]) + "\n").encode() + vertices.tobytes() + faces.tobytes())


def test_ply_label_must_be_an_integer_per_triangle(tmp_path: Path) -> None:
    path = tmp_path / "scan.ply"
    box = trimesh.creation.box()
    _write_labelled_ply(path, box, np.full(len(box.faces), FLOOR))
    text = path.read_text()
    path.write_text(text.replace("property int label", "property float label"))
    _assert_input_error(path, "must hold one integer")
    lines = text.splitlines()
    first_face = lines.index("end_header") + 1 + len(box.vertices)
    lines[first_face] = "4 0 1 2 3 2"  # one quad among triangles: no label per triangle
    path.write_text("\n".join(lines) + "\n")
    _assert_input_error(path, "cannot read face property 'label' .*mixes lists")


def test_gltf_node_with_a_bad_rotation(tmp_path: Path) -> None:
    path = tmp_path / "bad.gltf"
    gltf = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"name": "chair", "rotation": [0, 1]}]}
    path.write_text(json.dumps(gltf))
    _assert_input_error(path, "corrupt glTF node 'chair'")


# ---------------------------------------------------------------- labels


def test_tokens_split_camel_case_digits_and_separators() -> None:
    assert tokens("cabinetBed_2") == ["cabinet", "bed", "2"]
    assert tokens("TVStand-left") == ["tv", "stand", "left"]
    assert tokens("dining chair.001") == ["dining", "chair", "001"]


def test_keyword_table_order_is_the_priority() -> None:
    rules = LabelRules((), keyword_table())
    expected = {"cabinetBed": "cabinet", "lampRoundFloor": "lighting", "chairDesk": "chair", "wallDoorway": "wall",
                "benches": "seating", "chairs": "chair", "diningchair": "chair", "televisionModern": "tv_monitor"}
    for name, cls in expected.items():
        assert CLASS_NAMES[rules.classify([name])] == cls, name
    assert rules.classify(["Cube.001"]) is None
    assert CLASS_NAMES[rules.classify(["Cube", "sofa"])] == "sofa"  # the mesh name when the node name says nothing
    assert CLASS_NAMES[rules.classify(["sofa", "bed"])] == "sofa"  # the node name first


def test_overrides_come_before_keywords_in_their_order() -> None:
    overrides = override_rules(None, {"*bed*": "cabinet", "sofa*": "seating"})
    rules = LabelRules(overrides, keyword_table())
    assert CLASS_NAMES[rules.classify(["sofa", "BedMesh"])] == "cabinet"  # the first pattern, on either name
    assert CLASS_NAMES[rules.classify(["Sofa_2"])] == "seating"  # case-insensitive


def test_labels_argument_then_sidecar(tmp_path: Path) -> None:
    scene = tmp_path / "room.glb"
    assert sidecar_path(scene) == tmp_path / "room.labels.json"
    assert label_rules(scene, None)[1] == b""
    sidecar_path(scene).write_text(json.dumps({"sofa*": "bed", "desk": "table"}))
    rules, raw = label_rules(scene, {"sofa*": "seating"})
    assert raw == sidecar_path(scene).read_bytes()
    assert names_of([rules.classify(["sofa"]), rules.classify(["desk"])]) == ["seating", "table"]


def test_sidecar_must_map_patterns_to_known_classes(tmp_path: Path) -> None:
    scene = tmp_path / "room.glb"
    sidecar_path(scene).write_text("[1, 2]")
    with pytest.raises(InputError, match="must be a JSON object") as caught:
        label_rules(scene, None)
    assert "room.labels.json" in str(caught.value)
    with pytest.raises(InputError, match="unknown class 'spaceship'"):
        label_rules(tmp_path / "other.glb", {"x": "spaceship"})


# ---------------------------------------------------------------- format registry


def test_every_suffix_has_a_reader(tmp_path: Path) -> None:
    assert {f.suffix for f in formats.FORMATS} == {".glb", ".gltf", ".ply", ".obj", ".npz", ".bvh"}
    assert formats.scene_suffixes() == (".glb", ".gltf", ".ply", ".obj")
    for fmt in formats.FORMATS:
        assert fmt.suffix == fmt.suffix.lower() and fmt.description
        assert readers.reader(f"x{fmt.suffix.upper()}") is readers.READERS[fmt.kind]
        assert formats.is_scene(f"a/b{fmt.suffix}") == (fmt.kind == "scene")
        assert formats.is_clip(f"a/b{fmt.suffix}") == (fmt.kind == "clip")
    for suffix in formats.scene_suffixes():  # the scene reader decodes every registered scene suffix
        path = tmp_path / f"junk{suffix}"
        path.write_bytes(b"junk")
        with pytest.raises(InputError) as caught:
            readers.reader(path)(path)
        assert "unsupported" not in str(caught.value)
    mesh = readers.reader(DEMO)(DEMO, scale=2.0)
    assert mesh.digest == load_scene_mesh(DEMO, scale=2.0).digest
    walk = ROOT / "paak" / "resources" / "clips" / "walk.npz"
    assert isinstance(readers.reader(walk, kind="clip")(walk), Clip)


def test_unknown_suffix_is_one_input_error_line(tmp_path: Path) -> None:
    for path, kind, match in [(tmp_path / "scene.fbx", None, "unsupported file type '.fbx'; scenes: .glb .gltf"),
                              (tmp_path / "README", None, r"type '\(none\)'"),
                              (tmp_path / "walk.npz", "scene", "unsupported scene type '.npz'; scenes: .glb")]:
        with pytest.raises(InputError, match=match) as caught:
            readers.reader(path, kind=kind)
        assert str(path) in str(caught.value) and "\n" not in str(caught.value)
    path = tmp_path / "walk.npz"
    path.write_bytes(b"")
    _assert_input_error(path, "unsupported scene format '.npz'; use one of .glb, .gltf, .ply, .obj")


def test_file_dialog_filters_list_every_suffix() -> None:
    pytest.importorskip("PySide6")
    from app import dialogs

    for kind, file_filter in (("scene", dialogs.SCENE_FILTER), ("clip", dialogs.CLIP_FILTER)):
        first, *each, last = file_filter.split(";;")
        assert first == f"{formats.KIND_TITLES[kind]} ({' '.join('*' + s for s in formats.suffixes(kind))})"
        assert [e.rsplit("(", 1)[1] for e in each] == ([f"*{s})" for s in formats.suffixes(kind)]
                                                       if len(formats.suffixes(kind)) > 1 else [])
        assert last == "All files (*)"
    assert dialogs.SCENE_FILTER.startswith("Scenes (*.glb *.gltf *.ply *.obj);;glTF binary (*.glb);;")
    assert dialogs.CLIP_FILTER == ("Clips (*.npz *.bvh);;SMPL-X parameters or mesh sequence (*.npz);;"
                                   "BVH motion capture (*.bvh);;All files (*)")


def test_a_ray_hits_the_first_object_in_its_way_and_sees_through_skipped_ones() -> None:
    mesh = load_scene_mesh(DEMO)
    sofa = mesh.object_names.index("sofa")
    corners = mesh.vertices[mesh.object_faces(sofa).reshape(-1)]
    centre = (corners.min(axis=0) + corners.max(axis=0)) / 2
    above = centre + [0.0, 0.0, 5.0]  # from above the ceiling's height, straight down
    ceiling_free = mesh.ray_hit(above, np.array([0.0, 0.0, -1.0]))
    assert ceiling_free is not None and ceiling_free[0] == sofa and ceiling_free[1][2] <= corners[:, 2].max() + 1e-4
    through = mesh.ray_hit(above, np.array([0.0, 0.0, -1.0]), skip=frozenset({sofa}))
    assert through is not None and mesh.object_classes[through[0]] == FLOOR and through[1][2] < ceiling_free[1][2]
    assert mesh.ray_hit(above, np.array([0.0, 0.0, 1.0])) is None  # looking up: nothing (no ceiling)
