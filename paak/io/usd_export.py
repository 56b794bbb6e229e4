"""USD export of a populated scene (issue 29): USDZ for Apple's AR Quick Look and visionOS, USDA to read.

The same content as the GLB (``paak.io.gltf_export``), from the same ``ExportMesh`` and ``PlacedBody`` lists and
the same z-up to y-up change: the scene's objects as meshes with a UsdPreviewSurface material each, and each
actor as a ``SkelRoot`` holding a ``Skeleton`` (the clip's joints, bind and rest transforms), its
``SkelAnimation`` (parent-relative rotations and translations per frame, at the clip's frame rate from the
actor's start frame) and the skinned body mesh (bind vertices, four influences per vertex). The placement and
the z-up to y-up change sit on the ``SkelRoot``, so skeleton, mesh and animation stay in clip coordinates as
in the GLB. Bodies whose mesh, skin and skeleton are the same (every mean-shape actor) share one copy: an
abstract ``class`` prim that each actor's ``SkelRoot`` references. A mesh sequence (no skeleton) is a mesh with
time-sampled points. Stage: y up, metres, ``/World`` the default prim. ``pxr`` (the ``usd-core`` wheel) is
imported with this module, which the command line and the application import only to write USD.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from paak.errors import InputError

try:
    from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt
except ImportError:  # an optional extra: the command line and the application show this line
    raise InputError(None, "USD export needs Pixar's usd-core: pip install 'paak-studio[usd]'") from None

from paak.io.atomic import atomic_path
from paak.io.gltf_export import (
    Z_UP_TO_Y_UP,
    ExportMesh,
    PlacedBody,
    distinct_names,
    local_transforms,
    normalised_weights,
    vertex_normals,
)

USD_SUFFIXES = (".usdz", ".usda", ".usdc")
WORLD = "/World"
SCENE, LOOKS = "Scene", "Looks"  # /World's scopes of the scene's objects and of the materials
PROTOTYPES = "/Prototypes"  # abstract (class) prims: the shared bodies, referenced by the actors, never drawn
DEFAULT_FPS = 30.0  # the time codes per second of a scene with no actor


def export_usd(path: str | Path, meshes: list[ExportMesh], bodies: list[PlacedBody]) -> None:
    """Write the scene meshes and the placed bodies as ``.usdz`` (a package with one binary layer), ``.usda``
    (text) or ``.usdc`` (binary), by the suffix of ``path``, atomically."""
    target = check_target(path)
    suffix = target.suffix.lower()
    stage = build_stage(meshes, bodies)
    layer = stage.GetRootLayer()
    if suffix != ".usdz":
        with atomic_path(target) as temporary:
            if not layer.Export(str(temporary)):
                raise OSError(f"{target}: USD could not write the layer")
        return
    with tempfile.TemporaryDirectory(prefix="paak-usdz-") as folder:
        # The package's root layer is binary (usdc), as the usdz rules for AR Quick Look ask.
        inner = Path(folder) / f"{prim_name(target.stem, 'scene')}.usdc"
        if not layer.Export(str(inner)):
            raise OSError(f"{target}: USD could not write the layer")
        with atomic_path(target) as temporary:
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(inner)), str(temporary)):
                raise OSError(f"{target}: USD could not write the package")


def check_target(path: str | Path, suffix: str | None = None) -> Path:
    """The path, if it ends in ``suffix`` (any USD suffix when None), else the one-line error; the command line
    checks its outputs before the placement runs."""
    target = Path(path)
    wanted = USD_SUFFIXES if suffix is None else (suffix,)
    if target.suffix.lower() not in wanted:
        raise InputError(target, f"a USD export must end in {' or '.join(wanted)}")
    return target


def build_stage(meshes: list[ExportMesh], bodies: list[PlacedBody]) -> Any:
    """The in-memory ``Usd.Stage`` that ``export_usd`` writes."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.LinearUnits.meters)
    world = UsdGeom.Xform.Define(stage, WORLD).GetPrim()
    Usd.ModelAPI(world).SetKind("assembly")
    stage.SetDefaultPrim(world)
    fps = bodies[0].body.fps if bodies else DEFAULT_FPS
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    writer = _StageWriter(stage, fps)
    scene = UsdGeom.Scope.Define(stage, f"{WORLD}/{SCENE}").GetPath()
    names = _Names()
    for mesh in meshes:
        writer.scene_object(scene.AppendChild(names.take(mesh.name, "object")), mesh)
    ends = []
    actor_names = _Names({SCENE, LOOKS})  # beside the scope of the scene's objects and that of the materials
    for placed in distinct_names(bodies, {mesh.name for mesh in meshes}):
        actor = Sdf.Path(WORLD).AppendChild(actor_names.take(placed.name, "actor"))
        ends.append(writer.actor(actor, placed))
    if ends:
        stage.SetStartTimeCode(min(start for start, _ in ends))
        stage.SetEndTimeCode(max(end for _, end in ends))
    return stage


class _Names:
    """Valid, distinct USD prim names among one parent's children."""

    def __init__(self, taken: set[str] | None = None) -> None:
        self.used: set[str] = set(taken or ())

    def take(self, wanted: str, fallback: str) -> str:
        base = prim_name(wanted, fallback)
        name, count = base, 1
        while name in self.used:
            count += 1
            name = f"{base}_{count}"
        self.used.add(name)
        return name


def prim_name(wanted: str, fallback: str) -> str:
    """``wanted`` made a valid USD prim name (``sit_down 2`` -> ``sit_down_2``), or ``fallback`` if nothing is left."""
    name = Tf.MakeValidIdentifier(wanted) if wanted else fallback
    return name if name.strip("_") else fallback


@dataclass(frozen=True)
class _Prototype:
    """A shared body: its path under ``/Prototypes`` and its joints' USD paths."""

    path: Any  # Sdf.Path
    joints: list[str]


class _StageWriter:
    """Writes scene objects and actors into one stage, the materials and shared bodies each once."""

    def __init__(self, stage: Any, fps: float) -> None:
        self.stage = stage
        self.fps = fps
        self.materials: dict[tuple[str, tuple[float, ...]], Any] = {}
        self.material_names = _Names()
        self.prototypes: dict[str, _Prototype] = {}

    def material(self, name: str, colour: tuple[float, float, float, float]) -> Any:
        """A UsdPreviewSurface material of this base colour (RGBA, linear), made once per name and colour."""
        key = (name, tuple(map(float, colour)))
        if key not in self.materials:
            looks = UsdGeom.Scope.Define(self.stage, f"{WORLD}/{LOOKS}").GetPath()
            material = UsdShade.Material.Define(self.stage, looks.AppendChild(self.material_names.take(name,
                                                                                                     "material")))
            shader = UsdShade.Shader.Define(self.stage, material.GetPath().AppendChild("PreviewSurface"))
            shader.CreateIdAttr("UsdPreviewSurface")
            shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*map(float, colour[:3])))
            shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(float(colour[3]))
            shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)  # as the GLB's
            shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
            material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
            self.materials[key] = material
        return self.materials[key]

    def bind(self, prim: Any, name: str, colour: tuple[float, float, float, float]) -> None:
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(self.material(name, colour))

    def mesh(self, path: Any, vertices: np.ndarray, faces: np.ndarray, normals: bool = True) -> Any:
        """A triangle mesh, drawn as authored (no subdivision), with vertex normals unless ``normals`` is False
        (the viewer computes them)."""
        mesh = UsdGeom.Mesh.Define(self.stage, path)
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.astype(np.int32).reshape(-1)))
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vertices, np.float32)))
        if normals:
            mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(vertex_normals(vertices, faces)))
            mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(mesh.GetPointsAttr().Get()))
        return mesh

    def scene_object(self, path: Any, source: ExportMesh) -> None:
        """One scene object: an Xform with a mesh per material, its points turned to y up."""
        UsdGeom.Xform.Define(self.stage, path)
        names = _Names()
        for part in source.primitives:
            mesh = self.mesh(path.AppendChild(names.take(part.material, "mesh")),
                             part.vertices @ Z_UP_TO_Y_UP[:3, :3].T, part.faces)
            mesh.CreateDisplayColorPrimvar().Set([tuple(map(float, part.colour[:3]))])
            self.bind(mesh.GetPrim(), part.material, part.colour)

    def time_codes(self, placed: PlacedBody) -> np.ndarray:
        """The time code of each of the body's frames: its start frame on, at the stage's rate."""
        frames = placed.start_frame + np.arange(placed.body.num_frames)
        return frames * (self.fps / placed.body.fps)

    def actor(self, path: Any, placed: PlacedBody) -> tuple[float, float]:
        """One placed body; its first and last time codes."""
        placement = Gf.Matrix4d((Z_UP_TO_Y_UP @ placed.transform).T.tolist())  # USD's matrices act on rows
        times = self.time_codes(placed)
        if placed.body.skeleton is None:
            xform = UsdGeom.Xform.Define(self.stage, path)
            xform.AddTransformOp().Set(placement)
            # No normals: the first frame's would be wrong for the others (time-sampling them would double the size).
            mesh = self.mesh(path.AppendChild("Body"), placed.body.vertices[0], placed.body.faces, normals=False)
            points = mesh.GetPointsAttr()
            for time, frame in zip(times, placed.body.vertices, strict=True):
                points.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(frame, np.float32)), float(time))
            mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(_box(placed.body.vertices)))
            self.bind(mesh.GetPrim(), f"{placed.name}_material", placed.colour)
            return float(times[0]), float(times[-1])
        prototype = self.prototype(placed)
        root = UsdSkel.Root.Define(self.stage, path)
        root.GetPrim().GetReferences().AddInternalReference(prototype.path)
        root.AddTransformOp().Set(placement)
        # The box of every frame (the mesh's own extent is its bind pose), for viewers that cull by extent.
        root.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(_box(placed.body.vertices)))
        self.animation(path, placed, prototype, times)
        body = self.stage.GetPrimAtPath(path.AppendChild("Body"))
        self.bind(body, f"{placed.name}_material", placed.colour)
        return float(times[0]), float(times[-1])

    def prototype(self, placed: PlacedBody) -> _Prototype:
        """The shared skeleton and skinned mesh for this body, written the first time it is seen."""
        skeleton = placed.body.skeleton
        assert skeleton is not None  # actor() writes bodies without one as point samples
        key = _body_key(placed)
        if key in self.prototypes:
            return self.prototypes[key]
        path = Sdf.Path(PROTOTYPES).AppendChild(f"Body_{len(self.prototypes)}")
        if not self.stage.GetPrimAtPath(PROTOTYPES):
            self.stage.CreateClassPrim(PROTOTYPES)
        UsdSkel.Root.Define(self.stage, path)
        joints = _joint_paths(skeleton.joint_names, skeleton.parents)
        usd_skeleton = UsdSkel.Skeleton.Define(self.stage, path.AppendChild("Skeleton"))
        usd_skeleton.CreateJointsAttr(joints)
        usd_skeleton.CreateJointNamesAttr(list(skeleton.joint_names))
        bind = np.linalg.inv(skeleton.inverse_bind.astype(np.float64))
        usd_skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.transpose(bind, (0, 2, 1)).copy()))
        mesh = self.mesh(path.AppendChild("Body"), skeleton.bind_vertices, placed.body.faces)
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([usd_skeleton.GetPath()])
        indices = np.where(skeleton.skin_weights > 0, skeleton.skin_joints, 0).astype(np.int32)
        influences = indices.shape[1]
        binding.CreateJointIndicesPrimvar(False, influences).Set(Vt.IntArray.FromNumpy(indices.reshape(-1)))
        binding.CreateJointWeightsPrimvar(False, influences).Set(
            Vt.FloatArray.FromNumpy(normalised_weights(skeleton.skin_weights).reshape(-1)))
        binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))  # the bind mesh is in the skeleton's frame
        self.prototypes[key] = _Prototype(path, joints)
        return self.prototypes[key]

    def animation(self, path: Any, placed: PlacedBody, prototype: _Prototype, times: np.ndarray) -> None:
        """The actor's SkelAnimation (joint-local rotations and translations per frame), bound to its skeleton."""
        skeleton = placed.body.skeleton
        assert skeleton is not None
        motion = UsdSkel.Animation.Define(self.stage, path.AppendChild("Motion"))
        motion.CreateJointsAttr(prototype.joints)
        local = local_transforms(skeleton.world_transforms, skeleton.parents)
        frames, joints = local.shape[:2]
        quaternions = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat()  # x, y, z, w as Vt's
        quaternions = quaternions.reshape(frames, joints, 4).astype(np.float32)
        translations = local[..., :3, 3].astype(np.float32)
        rotations_attr, translations_attr = motion.CreateRotationsAttr(), motion.CreateTranslationsAttr()
        for t, time in enumerate(times):
            rotations_attr.Set(Vt.QuatfArray.FromNumpy(quaternions[t]), float(time))
            translations_attr.Set(Vt.Vec3fArray.FromNumpy(translations[t]), float(time))
        motion.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * joints))
        skeleton_prim = self.stage.GetPrimAtPath(path.AppendChild("Skeleton"))
        UsdSkel.BindingAPI.Apply(skeleton_prim).CreateAnimationSourceRel().SetTargets([motion.GetPath()])
        # The rest pose (the clip's first frame, as the GLB's joint nodes) differs per clip: the actor's, not shared.
        UsdSkel.Skeleton(skeleton_prim).CreateRestTransformsAttr(
            Vt.Matrix4dArray.FromNumpy(np.transpose(local[0], (0, 2, 1)).copy()))


def _box(frames: np.ndarray) -> np.ndarray:
    """The extent [2, 3] (least and greatest corner) of vertices [T, N, 3] over every frame."""
    # One coordinate at a time: numpy reduces a strided [T, N] slice ~15x faster than over axes (0, 1) at once.
    return np.array([[reduce(frames[..., k]) for k in range(3)] for reduce in (np.min, np.max)], np.float32)


def _body_key(placed: PlacedBody) -> str:
    """A digest of what the shared prototype holds (mesh, skin, skeleton): equal bodies share one."""
    skeleton = placed.body.skeleton
    assert skeleton is not None
    digest = hashlib.sha256()
    for array in (skeleton.bind_vertices, placed.body.faces, skeleton.skin_joints, skeleton.skin_weights,
                  skeleton.inverse_bind, skeleton.parents):
        digest.update(np.ascontiguousarray(array).tobytes())
    digest.update("\n".join(skeleton.joint_names).encode())
    return digest.hexdigest()


def _joint_paths(names: tuple[str, ...], parents: np.ndarray) -> list[str]:
    """UsdSkel joint paths (``Pelvis/L_Hip/L_Knee``): each joint's path under its parent's (parents come first)."""
    paths: list[str] = []
    for name, parent in zip(names, parents, strict=True):
        joint = prim_name(name, "joint")
        paths.append(joint if parent < 0 else f"{paths[parent]}/{joint}")
    return paths

