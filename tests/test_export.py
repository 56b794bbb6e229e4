"""GLB export (design 7): Khronos validation, a round trip through the file's own skin, and a headless three.js view."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest
from scipy.spatial.transform import Rotation
from test_body import _synthetic_smplx

from paak.body import pose_clip
from paak.cli import main
from paak.io.clips import load_clip, save_clip_npz, save_mesh_clip_npz
from paak.io.gltf_export import PlacedBody, export_glb, scene_export_meshes
from paak.io.scenes import load_scene_mesh
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, placed_vertices

ROOT = Path(__file__).resolve().parents[1]
CLIPS = ROOT / "paak" / "resources" / "clips"
DEMO_CLIPS = ("sit_down", "lie_back", "walk", "reach_table")
TOOLS = ROOT / "tools" / "gltf"
COMPONENTS = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}

needs_node = pytest.mark.skipif(
    shutil.which("node") is None or not (TOOLS / "node_modules").is_dir(),
    reason="needs node and tools/gltf/node_modules (npm ci in tools/gltf)",
)


def _transform(yaw_deg: float, translation: tuple[float, float, float]) -> np.ndarray:
    """A placement as design 2 defines it: yaw about z, then a translation."""
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    transform[:3, 3] = translation
    return transform


def _node(script: str, *args: str) -> dict:
    done = subprocess.run(["node", str(TOOLS / script), *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _assert_valid(path: Path) -> dict:
    """Run the Khronos validator; no errors and no warnings."""
    issues = _node("validate.mjs", str(path))["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    return issues


# ---------------------------------------------------------------- reading a GLB back, evaluated by hand


class _Glb:
    """A GLB read with pygltflib, evaluated as the glTF specification says: scene graph, skins, morph targets."""

    def __init__(self, path: Path) -> None:
        self.gltf = gl.GLTF2.load(str(path))
        self.blob = self.gltf.binary_blob()

    def data(self, index: int) -> np.ndarray:
        accessor = self.gltf.accessors[index]
        view = self.gltf.bufferViews[accessor.bufferView]
        assert view.byteStride is None
        width = WIDTHS[accessor.type]
        flat = np.frombuffer(self.blob, COMPONENTS[accessor.componentType], accessor.count * width,
                             view.byteOffset + (accessor.byteOffset or 0))
        if accessor.type == "MAT4":
            return flat.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)  # stored column-major
        return flat.reshape(accessor.count, width) if width > 1 else flat.copy()

    def _animated(self, time: float) -> dict[tuple[int, str], np.ndarray]:
        """Every channel's value at ``time`` (LINEAR: slerp for rotations, lerp otherwise)."""
        values = {}
        for animation in self.gltf.animations:
            for channel in animation.channels:
                sampler = animation.samplers[channel.sampler]
                assert sampler.interpolation == "LINEAR"
                times, output = self.data(sampler.input), self.data(sampler.output).astype(np.float64)
                output = output.reshape(len(times), -1)
                k = int(np.clip(np.searchsorted(times, time, side="right") - 1, 0, max(len(times) - 2, 0)))
                if len(times) == 1:
                    value = output[0]
                else:
                    alpha = float(np.clip((time - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0))
                    value = _slerp(output[k], output[k + 1], alpha) if channel.target.path == "rotation" \
                        else (1 - alpha) * output[k] + alpha * output[k + 1]
                values[channel.target.node, channel.target.path] = value
        return values

    def world_matrices(self, time: float) -> tuple[np.ndarray, dict[tuple[int, str], np.ndarray]]:
        """Global matrices [nodes, 4, 4] of the default scene at ``time``, and the animated values."""
        animated = self._animated(time)
        world = np.full((len(self.gltf.nodes), 4, 4), np.nan)
        stack = [(index, np.eye(4)) for index in self.gltf.scenes[self.gltf.scene].nodes]
        while stack:
            index, parent = stack.pop()
            world[index] = parent @ self._local(index, animated)
            stack.extend((child, world[index]) for child in self.gltf.nodes[index].children)
        return world, animated

    def _local(self, index: int, animated: dict) -> np.ndarray:
        node = self.gltf.nodes[index]
        if node.matrix is not None:
            return np.asarray(node.matrix, float).reshape(4, 4).T
        local = np.eye(4)
        rotation = animated.get((index, "rotation"), node.rotation or [0, 0, 0, 1])
        local[:3, :3] = Rotation.from_quat(rotation).as_matrix() * np.asarray(node.scale or [1, 1, 1])
        local[:3, 3] = animated.get((index, "translation"), node.translation or [0, 0, 0])
        return local

    def posed(self, time: float) -> dict[str, np.ndarray]:
        """World (z up) vertices of every skinned or morphed mesh node at ``time``, by node name."""
        world, animated = self.world_matrices(time)
        result = {}
        for index, node in enumerate(self.gltf.nodes):
            if node.mesh is None:
                continue
            mesh = self.gltf.meshes[node.mesh]
            (primitive,) = mesh.primitives if node.skin is not None or mesh.weights else (None,)
            if primitive is None:
                continue
            positions = self.data(primitive.attributes.POSITION).astype(np.float64)
            if node.skin is not None:  # the mesh node's own transform does not apply to a skinned mesh
                skin = self.gltf.skins[node.skin]
                joint_matrices = world[skin.joints] @ self.data(skin.inverseBindMatrices)
                joints = self.data(primitive.attributes.JOINTS_0)
                weights = self.data(primitive.attributes.WEIGHTS_0).astype(np.float64)
                blended = np.einsum("nk,nkab->nab", weights, joint_matrices[joints])
                vertices = np.einsum("nab,nb->na", blended[:, :3, :3], positions) + blended[:, :3, 3]
            else:
                morph = animated.get((index, "weights"), mesh.weights)
                for weight, target in zip(morph, primitive.targets, strict=True):  # targets load as dicts
                    if weight:
                        positions = positions + weight * self.data(target["POSITION"])
                vertices = positions @ world[index][:3, :3].T + world[index][:3, 3]
            result[node.name] = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)  # y up -> z up
        return result


def _slerp(a: np.ndarray, b: np.ndarray, alpha: float) -> np.ndarray:
    if np.dot(a, b) < 0:
        b = -b
    angle = np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))
    if angle < 1e-9:
        return a
    return (np.sin((1 - alpha) * angle) * a + np.sin(alpha * angle) * b) / np.sin(angle)


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def placed_demo(tmp_path_factory) -> dict:
    """``paak place`` of the demo clip in the demo scene (the arguments ``paak demo`` uses) with every output."""
    out = tmp_path_factory.mktemp("place")
    paths = {"json": out / "placement.json", "npz": out / "placed.npz", "glb": out / "populated.glb"}
    assert main(["place", str(DEMO_SCENE), str(DEMO_CLIP), "--json", str(paths["json"]),
                 "--npz", str(paths["npz"]), "--glb", str(paths["glb"])]) == 0
    with np.load(paths["npz"]) as npz:
        vertices = npz["vertices"]
    return {**paths, "record": json.loads(paths["json"].read_text()), "vertices": vertices}


@pytest.fixture(scope="module")
def bodies() -> dict:
    return {name: pose_clip(load_clip(CLIPS / f"{name}.npz")) for name in DEMO_CLIPS}


@pytest.fixture(scope="module")
def scene_meshes() -> list:
    return scene_export_meshes(load_scene_mesh(DEMO_SCENE))


# ---------------------------------------------------------------- tests


@pytest.mark.slow  # the fixture runs the placement search
def test_skinned_round_trip_matches_place_npz(placed_demo) -> None:
    glb, fps = _Glb(placed_demo["glb"]), placed_demo["record"]["fps"]
    expected = placed_demo["vertices"]
    frames = len(expected)
    assert len(glb.gltf.skins) == 1 and len(glb.gltf.animations) == 1
    for frame in (0, frames // 2, frames - 1):
        (vertices,) = glb.posed(frame / fps).values()
        assert np.abs(vertices - expected[frame]).max() < 0.01, frame


@pytest.mark.slow
@needs_node
def test_demo_export_validates(placed_demo) -> None:
    _assert_valid(placed_demo["glb"])


@pytest.mark.slow
@needs_node
def test_demo_plays_in_three_headless(placed_demo) -> None:
    view = _node("view.mjs", str(placed_demo["glb"]), "--frames", "5")
    frames, fps = len(placed_demo["vertices"]), placed_demo["record"]["fps"]
    assert view["skinned_meshes"] == 1 and view["meshes"] > 1 and len(view["animations"]) == 1
    assert view["animations"][0]["duration"] == pytest.approx((frames - 1) / fps, abs=1e-4)
    boxes = [(np.array(box["min"]), np.array(box["max"])) for box in view["animated"][0]["boxes"]]
    assert max(np.abs(low - boxes[0][0]).max() for low, _ in boxes) > 0.1  # the body moves
    scene_low, scene_high = np.array(view["static_box"]["min"]), np.array(view["static_box"]["max"])
    for low, high in boxes:
        assert (low > scene_low - 0.01).all() and (high < scene_high + 0.01).all()
    # three's skinning at the first and the last key agrees with the placed vertices (y up there).
    for (low, high), frame in ((boxes[0], 0), (boxes[-1], frames - 1)):
        vertices = placed_demo["vertices"][frame][:, [0, 2, 1]] * [1, 1, -1]
        assert np.abs(low - vertices.min(axis=0)).max() < 0.01 and np.abs(high - vertices.max(axis=0)).max() < 0.01


@needs_node
@pytest.mark.parametrize("name", DEMO_CLIPS)
def test_each_demo_clip_validates_body_only(tmp_path: Path, bodies, name: str) -> None:
    path = tmp_path / f"{name}.glb"
    export_glb(path, [], [PlacedBody(name, bodies[name], _transform(30, (2.0, 1.5, 0.0)))])
    _assert_valid(path)
    glb = _Glb(path)
    assert not [node for node in glb.gltf.nodes if node.mesh is not None and node.skin is None]  # no scene
    assert len(glb.gltf.animations[0].channels) >= len(bodies[name].skeleton.joint_names)


@needs_node
def test_several_bodies_with_the_scene(tmp_path: Path, bodies, scene_meshes) -> None:
    path = tmp_path / "several.glb"
    placed = [PlacedBody("sit_down", bodies["sit_down"], _transform(30, (1.5, 1.5, 0.0))),
              PlacedBody("walk", bodies["walk"], _transform(-60, (4.0, 3.0, 0.0))),
              PlacedBody("walk", bodies["walk"], _transform(90, (5.5, 1.0, 0.0)))]
    export_glb(path, scene_meshes, placed)
    _assert_valid(path)
    gltf = _Glb(path).gltf
    names = [node.name for node in gltf.nodes]
    assert len(set(names)) == len(names) and {"sit_down", "walk", "walk_2"} <= set(names)
    assert len(gltf.skins) == 3 and len(gltf.animations) == 3
    assert len({animation.name for animation in gltf.animations}) == 3
    for skin, animation in zip(gltf.skins, gltf.animations, strict=True):  # each animation drives its own joints
        assert {channel.target.node for channel in animation.channels} <= set(skin.joints)
    view = _node("view.mjs", str(path), "--frames", "2")
    # three makes one mesh per primitive.
    assert view["skinned_meshes"] == 3 and view["meshes"] == sum(len(m.primitives) for m in scene_meshes) + 3
    durations = sorted(animation["duration"] for animation in view["animations"])
    assert durations == pytest.approx(sorted((b.num_frames - 1) / b.fps for b in (bodies["sit_down"],
                                                                                     bodies["walk"], bodies["walk"])))


@needs_node
def test_mesh_sequence_round_trip_through_morph_targets(tmp_path: Path, bodies) -> None:
    source = bodies["reach_table"]
    clip_path = tmp_path / "mesh.npz"
    save_mesh_clip_npz(clip_path, source.vertices[::20], source.faces, source.joints[::20], source.fps)
    body = pose_clip(load_clip(clip_path))
    assert body.skeleton is None
    transform = _transform(-45, (3.0, 2.0, 0.1))
    path = tmp_path / "mesh.glb"
    export_glb(path, [], [PlacedBody("mesh", body, transform)])
    _assert_valid(path)
    glb, expected = _Glb(path), placed_vertices(body, transform)
    assert len(glb.gltf.meshes[0].primitives[0].targets) == body.num_frames
    for frame in (0, body.num_frames // 2, body.num_frames - 1):
        assert np.abs(glb.posed(frame / body.fps)["mesh"] - expected[frame]).max() < 0.01, frame
    view = _node("view.mjs", str(path), "--frames", "3")
    assert view["morph_meshes"] == 1 and view["skinned_meshes"] == 0
    boxes = np.array([[box["min"], box["max"]] for box in view["animated"][0]["boxes"]])
    assert np.abs(boxes - boxes[0]).max() > 0.1  # three plays the weights: the body moves


@needs_node
def test_smplx_body_exports_like_the_mannequin(tmp_path: Path) -> None:
    _synthetic_smplx(tmp_path / "SMPLX_NEUTRAL.npz", pose_scale=0.0)
    clip = load_clip(CLIPS / "sit_down.npz")
    save_clip_npz(tmp_path / "short.npz", clip.poses[::8], clip.trans[::8], clip.betas, clip.fps)  # fast
    body = pose_clip(load_clip(tmp_path / "short.npz"), body_model=tmp_path)
    transform = _transform(30, (2.0, 1.5, 0.0))
    path = tmp_path / "smplx.glb"
    export_glb(path, [], [PlacedBody("smplx", body, transform)])
    _assert_valid(path)
    glb = _Glb(path)
    assert len(glb.gltf.skins[0].joints) == len(body.skeleton.joint_names)
    # Without pose correctives the skin reproduces the skeleton's own skinning (design: four strongest weights).
    expected = placed_vertices(body, transform)
    frame = body.num_frames // 2
    assert np.abs(glb.posed(frame / body.fps)["smplx_mesh"] - expected[frame]).max() < 0.01
