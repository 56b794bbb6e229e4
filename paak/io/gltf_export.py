"""GLB export of a populated scene (design 7): scene meshes and placed, animated bodies, y up.

A body with a skeleton becomes a skinned mesh (joints, inverse bind matrices, at most four weights per
vertex) with one animation of rotation and translation channels at the clip's frame rate; a mesh
sequence becomes morph targets with a weight animation. The clip-to-world placement and the z-up to
y-up change sit on the body's root node, so the skin and the animation stay in clip coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pygltflib as gl
from scipy.spatial.transform import Rotation

from paak.body import BodySequence
from paak.io.atomic import write_atomic
from paak.io.scene_mesh import SceneMesh

# World (z up) to glTF (y up): (x, y, z) -> (x, z, -y), the inverse of design 2's reading rule.
Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)
BODY_COLOUR = (0.78, 0.6, 0.42, 1.0)
FLOAT, UINT, USHORT = 5126, 5125, 5123
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


@dataclass(frozen=True)
class ExportPrimitive:
    """Triangles of one material: world-frame vertices (z up), faces and a base colour RGBA."""

    vertices: np.ndarray  # [V, 3]
    faces: np.ndarray  # [F, 3]
    colour: tuple[float, float, float, float]
    material: str


@dataclass(frozen=True)
class ExportMesh:
    """One static scene object, written as one node."""

    name: str
    primitives: list[ExportPrimitive]


def scene_export_meshes(mesh: SceneMesh) -> list[ExportMesh]:
    """The scene's objects with their node names and materials as read, one primitive per material."""
    meshes = []
    for index, name in enumerate(mesh.object_names):
        primitives = []
        in_object = mesh.face_object == index
        for material in np.unique(mesh.face_material[in_object]):
            faces = mesh.faces[in_object & (mesh.face_material == material)]
            used, compact = np.unique(faces, return_inverse=True)
            primitives.append(ExportPrimitive(
                vertices=mesh.vertices[used], faces=compact.reshape(-1, 3),
                colour=mesh.materials[material].base_color, material=mesh.materials[material].name,
            ))
        meshes.append(ExportMesh(name=name, primitives=primitives))
    return meshes


@dataclass(frozen=True)
class PlacedBody:
    """A body sequence and its placement; the name prefixes its nodes, skin, mesh and animation."""

    name: str
    body: BodySequence
    transform: np.ndarray  # 4x4 clip -> world
    colour: tuple[float, float, float, float] = BODY_COLOUR  # base colour RGBA
    start_frame: int = 0  # the scene frame its first frame plays at: its keys start start_frame / fps later


class _Builder:
    """Accumulates buffer views and accessors in one binary blob."""

    def __init__(self) -> None:
        self.gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator="PAAK Studio"))
        self.gltf.scenes = [gl.Scene(nodes=[])]
        self.gltf.scene = 0
        self.blob = bytearray()

    def accessor(self, data: np.ndarray, component: int, kind: str, target: int | None = None,
                 bounds: bool = False) -> int:
        data = np.ascontiguousarray(data)
        while len(self.blob) % 4:
            self.blob.append(0)
        view = gl.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=data.nbytes, target=target)
        self.blob.extend(data.tobytes())
        self.gltf.bufferViews.append(view)
        accessor = gl.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                               count=len(data), type=kind)
        if bounds:
            flat = data.reshape(len(data), -1)
            accessor.min = flat.min(axis=0).tolist()
            accessor.max = flat.max(axis=0).tolist()
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def material(self, name: str, colour: tuple[float, float, float, float]) -> int:
        pbr = gl.PbrMetallicRoughness(baseColorFactor=list(map(float, colour)), metallicFactor=0.0,
                                      roughnessFactor=0.8)
        self.gltf.materials.append(gl.Material(name=name, pbrMetallicRoughness=pbr, doubleSided=True))
        return len(self.gltf.materials) - 1

    def node(self, node: gl.Node, root: bool = False) -> int:
        self.gltf.nodes.append(node)
        index = len(self.gltf.nodes) - 1
        if root:
            self.gltf.scenes[0].nodes.append(index)
        return index

    def finish(self) -> gl.GLTF2:
        self.gltf.buffers = [gl.Buffer(byteLength=len(self.blob))]
        self.gltf.set_binary_blob(bytes(self.blob))
        return self.gltf


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, unit length (up where a vertex has no area)."""
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 1e-12, normals / np.maximum(length, 1e-12), [0.0, 1.0, 0.0]).astype(np.float32)


def _primitive(builder: _Builder, vertices: np.ndarray, faces: np.ndarray, material: int,
               extra: dict[str, int] | None = None) -> gl.Primitive:
    attributes = gl.Attributes(
        POSITION=builder.accessor(vertices.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, bounds=True),
        NORMAL=builder.accessor(vertex_normals(vertices, faces), FLOAT, "VEC3", ARRAY_BUFFER),
    )
    for key, value in (extra or {}).items():
        setattr(attributes, key, value)
    indices = builder.accessor(faces.astype(np.uint32).reshape(-1), UINT, "SCALAR", ELEMENT_ARRAY_BUFFER)
    return gl.Primitive(attributes=attributes, indices=indices, material=material)


def _add_scene_mesh(builder: _Builder, mesh: ExportMesh, materials: dict) -> None:
    primitives = []
    for part in mesh.primitives:
        key = (part.material, part.colour)
        if key not in materials:
            materials[key] = builder.material(part.material, part.colour)
        vertices = part.vertices @ Z_UP_TO_Y_UP[:3, :3].T
        primitives.append(_primitive(builder, vertices, part.faces, materials[key]))
    builder.gltf.meshes.append(gl.Mesh(name=mesh.name, primitives=primitives))
    builder.node(gl.Node(name=mesh.name, mesh=len(builder.gltf.meshes) - 1), root=True)


def local_transforms(world: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Per-frame parent-relative transforms [T, J, 4, 4] from world transforms [T, J, 4, 4]."""
    local = world.astype(np.float64).copy()
    has_parent = parents >= 0
    parent_world = world[:, np.where(has_parent, parents, 0)].astype(np.float64)
    local[:, has_parent] = np.linalg.inv(parent_world[:, has_parent]) @ world[:, has_parent]
    return local


def _times(builder: _Builder, frames: int, fps: float, start_frame: int = 0) -> int:
    times = ((start_frame + np.arange(frames)) / fps).astype(np.float32)
    return builder.accessor(times, FLOAT, "SCALAR", bounds=True)


def _add_skinned_body(builder: _Builder, placed: PlacedBody, animation: gl.Animation) -> None:
    body, skeleton = placed.body, placed.body.skeleton
    assert skeleton is not None  # export_glb sends bodies without one to _add_morph_body
    root = builder.node(gl.Node(name=placed.name,
                                matrix=(Z_UP_TO_Y_UP @ placed.transform).T.reshape(-1).tolist()), root=True)
    local = local_transforms(skeleton.world_transforms, skeleton.parents)
    first = len(builder.gltf.nodes)
    joints = []
    for j, name in enumerate(skeleton.joint_names):
        rest = local[0, j]
        quaternion = Rotation.from_matrix(rest[:3, :3]).as_quat()  # x, y, z, w as glTF
        joints.append(builder.node(gl.Node(name=f"{placed.name}_{name}", translation=rest[:3, 3].tolist(),
                                           rotation=quaternion.tolist())))
    for j, parent in enumerate(skeleton.parents):
        owner = builder.gltf.nodes[root] if parent < 0 else builder.gltf.nodes[first + parent]
        owner.children.append(first + j)

    inverse_bind = np.transpose(skeleton.inverse_bind, (0, 2, 1)).astype(np.float32)  # column-major
    skin = gl.Skin(name=f"{placed.name}_skin", joints=joints,
                   inverseBindMatrices=builder.accessor(inverse_bind, FLOAT, "MAT4"), skeleton=joints[0])
    builder.gltf.skins.append(skin)
    extra = {
        # A joint slot with zero weight must name joint 0 (the validator flags anything else).
        "JOINTS_0": builder.accessor(np.where(skeleton.skin_weights > 0, skeleton.skin_joints, 0).astype(np.uint16),
                                     USHORT, "VEC4", ARRAY_BUFFER),
        "WEIGHTS_0": builder.accessor(normalised_weights(skeleton.skin_weights), FLOAT, "VEC4", ARRAY_BUFFER),
    }
    primitive = _primitive(builder, skeleton.bind_vertices, body.faces,
                           builder.material(f"{placed.name}_material", placed.colour), extra)
    builder.gltf.meshes.append(gl.Mesh(name=f"{placed.name}_mesh", primitives=[primitive]))
    builder.node(gl.Node(name=f"{placed.name}_mesh", mesh=len(builder.gltf.meshes) - 1,
                         skin=len(builder.gltf.skins) - 1), root=True)

    times = _times(builder, len(local), body.fps, placed.start_frame)
    rotations = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(*local.shape[:2], 4)
    rotations = _continuous(rotations)
    translations = local[..., :3, 3]
    for j in range(len(joints)):
        _channel(builder, animation, times, joints[j], "rotation", rotations[:, j].astype(np.float32), "VEC4")
        if np.ptp(translations[:, j], axis=0).max() > 1e-6:
            _channel(builder, animation, times, joints[j], "translation",
                     translations[:, j].astype(np.float32), "VEC3")


def normalised_weights(weights: np.ndarray) -> np.ndarray:
    weights = np.asarray(weights, np.float32)
    return (weights / weights.sum(axis=1, keepdims=True)).astype(np.float32)


def _continuous(quaternions: np.ndarray) -> np.ndarray:
    """Flip quaternions [T, J, 4] so consecutive keys take the short way round when interpolated."""
    result = quaternions.copy()
    for t in range(1, len(result)):
        flip = np.sum(result[t] * result[t - 1], axis=-1) < 0
        result[t, flip] *= -1
    return result


def _channel(builder: _Builder, animation: gl.Animation, times: int, node: int, path: str,
             values: np.ndarray, kind: str) -> None:
    animation.samplers.append(gl.AnimationSampler(input=times, output=builder.accessor(values, FLOAT, kind),
                                                  interpolation="LINEAR"))
    animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                  target=gl.AnimationChannelTarget(node=node, path=path)))


def _add_morph_body(builder: _Builder, placed: PlacedBody, animation: gl.Animation) -> None:
    body = placed.body
    base = body.vertices[0]
    targets = [
        gl.Attributes(POSITION=builder.accessor((frame - base).astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER,
                                                bounds=True))
        for frame in body.vertices
    ]
    primitive = _primitive(builder, base, body.faces, builder.material(f"{placed.name}_material", placed.colour))
    primitive.targets = targets
    frames = len(body.vertices)
    builder.gltf.meshes.append(gl.Mesh(name=f"{placed.name}_mesh", primitives=[primitive],
                                       weights=[1.0] + [0.0] * (frames - 1)))
    node = builder.node(gl.Node(name=placed.name, mesh=len(builder.gltf.meshes) - 1,
                                matrix=(Z_UP_TO_Y_UP @ placed.transform).T.reshape(-1).tolist()), root=True)
    weights = np.eye(frames, dtype=np.float32).reshape(-1)  # frame t shows target t alone
    animation.samplers.append(gl.AnimationSampler(input=_times(builder, frames, body.fps, placed.start_frame),
                                                  output=builder.accessor(weights, FLOAT, "SCALAR"),
                                                  interpolation="LINEAR"))
    animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                  target=gl.AnimationChannelTarget(node=node, path="weights")))


def distinct_names(bodies: list[PlacedBody], taken: set[str]) -> list[PlacedBody]:
    """The bodies, a name already taken (by a scene node or an earlier body) suffixed _2, _3, ..."""
    used = set(taken)
    result = []
    for placed in bodies:
        name, count = placed.name, 1
        while name in used:
            count += 1
            name = f"{placed.name}_{count}"
        used.add(name)
        result.append(replace(placed, name=name))
    return result


def export_glb(path: str | Path, meshes: list[ExportMesh], bodies: list[PlacedBody],
               one_animation: str | None = None) -> None:
    """Write a GLB with the scene meshes and each placed body: each body with its own animation
    ``<name>_motion``, or all of them in one animation named ``one_animation`` (for a populated scene:
    model-viewer and most three.js viewers play one animation at a time, so everyone moves together only
    if everyone is in it; Blender makes an action per body of it all the same)."""
    builder = _Builder()
    materials: dict = {}
    for mesh in meshes:
        _add_scene_mesh(builder, mesh, materials)
    shared = None if one_animation is None else gl.Animation(name=one_animation, samplers=[], channels=[])
    for placed in distinct_names(bodies, {mesh.name for mesh in meshes}):
        animation = shared or gl.Animation(name=f"{placed.name}_motion", samplers=[], channels=[])
        if placed.body.skeleton is not None:
            _add_skinned_body(builder, placed, animation)
        else:
            _add_morph_body(builder, placed, animation)
        if shared is None:
            builder.gltf.animations.append(animation)
    if shared is not None:
        builder.gltf.animations.append(shared)
    gltf = builder.finish()
    write_atomic(path, lambda stream: stream.write(b"".join(gltf.save_to_bytes())))
