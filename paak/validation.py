"""Judging a placement by rules a designer would state, on the scene's meshes, apart from the objective.

A rule says which body region must touch which classes in which frames (the buttocks on a seat while
sitting, the palms on a counter while reaching), that the soles stand on the floor while standing, that no
bone passes through a surface and that every frame is free of collisions. The judge measures each on the
triangles themselves: Open3D closest points (distance and the class of the touched surface), rays cast
from both ends of every bone, and libigl's generalised winding number of each object for inside/outside.
None of it goes through the placement's grids, its sampled vertices or its energy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import igl
import numpy as np
import open3d as o3d

from paak.body import BodySequence
from paak.body.bones import bone_segments
from paak.body.parts import PART_INDEX
from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.io.json_file import read_json
from paak.io.scene_mesh import SceneMesh
from paak.passthrough import PASS_MARGIN
from paak.resources import resource
from paak.transforms import transform_points

TOUCH_DISTANCE = 0.04  # metres from a region vertex to a surface that counts as touching it (a cushion gives)
REGION_BAND = 0.02  # a region's touching vertices: within this of its lowest vertex in the frame
TOUCH_SHARE = 0.3  # of a region's touching vertices that must be on an accepted surface
FLOOR_DISTANCE = 0.03
DEEP = 0.015  # metres inside a solid that a vertex counts as colliding
DEEP_SHARE = 0.01  # a frame collides when more of its vertices than this are deeper than DEEP...
MAX_DEPTH = 0.04  # ...or any vertex is deeper than this
VERTEX_STRIDE = 3  # every third body vertex is tested for collisions (24 k -> 8 k on the mannequin)
REGIONS: dict[str, tuple[str, ...]] = {
    "buttocks": ("pelvis",),
    "back": ("torso", "pelvis"),
    "hand_l": ("hand_l",),
    "hand_r": ("hand_r",),
    "soles": ("foot_l", "foot_r"),
}


@dataclass(frozen=True)
class Touch:
    """``region`` must touch one of ``classes`` in at least ``share`` of the frames of ``postures``."""

    region: str
    classes: tuple[str, ...]
    postures: tuple[str, ...]
    share: float = 0.8


@dataclass(frozen=True)
class Rule:
    """What a correct placement of a clip does."""

    touches: tuple[Touch, ...] = ()
    feet_on_floor: tuple[str, ...] = ("standing", "walking", "crouching")  # postures with the soles on a floor
    feet_share: float = 0.9


@dataclass(frozen=True)
class Case:
    """One clip in one room under one rule."""

    room: Path
    clip: Path
    rule_name: str
    rule: Rule
    scale: float = 1.0  # the room file's units in metres (a room in centimetres: 0.01)
    family: str = "matched"  # "matched" furniture heights, "mismatched" (2-10 cm off the clip's), "real" recordings

    @property
    def name(self) -> str:
        return f"{self.room.stem}/{self.clip.stem}"


@dataclass(frozen=True)
class Verdict:
    """A rule judged on one placement; ``success`` when every part holds."""

    touch: float  # worst share of frames with the required touch (1 when the rule asks none)
    feet_on_floor: float  # share of the feet-on-floor frames with the lowest sole on a floor
    collision_free: float  # share of frames without a collision
    worst_depth: float  # metres, deepest body vertex inside the scene over all frames
    pass_through_frames: int
    success: bool
    reasons: tuple[str, ...] = field(default_factory=tuple)


VALIDATION = resource("validation")
ROOMS = resource("rooms")


def load_cases(path: str | Path = VALIDATION / "cases.json") -> list[Case]:
    """The validation set: cases of ``cases.json`` with rooms in ``paak/resources/rooms`` and clips beside it.

    A case is [room, clip, rule] or [room, clip, rule, {"scale": s, "family": f}]; a room named without a suffix
    is a GLB, a clip without one an .npz of the clips folder (a clip with one, such as a real BVH recording, is a
    path from that folder)."""
    data = read_json(path)
    rules = {}
    for name, spec in data["rules"].items():
        touches = tuple(Touch(t["region"], tuple(t["classes"]), tuple(t["postures"]), t.get("share", 0.8))
                        for t in spec["touches"])
        feet = tuple(spec["feet_on_floor"]) if "feet_on_floor" in spec else Rule.feet_on_floor
        rules[name] = Rule(touches=touches, feet_on_floor=feet)
    clips = Path(path).parent / "clips"
    cases = []
    for room, clip, rule, *options in data["cases"]:
        room_path = ROOMS / (room if Path(room).suffix else f"{room}.glb")
        clip_path = clips / (clip if Path(clip).suffix else f"{clip}.npz")
        cases.append(Case(room_path, clip_path, rule, rules[rule], **(options[0] if options else {})))
    return cases


# A named room as designers also get it (issue 25): its nodes renamed 'Mesh.000'..., as Blender's y-up OBJ, as one
# y-up PLY mesh with no objects (a scan), as a y-up OBJ in centimetres (Maya's unit). Every variant reads back in
# the named room's world frame, so the named room's judge (its names: the truth) judges them all.
VARIANTS = ("named", "stripped", "y-up OBJ", "one-mesh PLY", "centimetres")


def write_variant(mesh: SceneMesh, variant: str, folder: str | Path) -> Path:
    """Write one variant of a named room into ``folder``; the named one is its own file."""
    from paak.io.gltf_export import export_glb, scene_export_meshes
    from paak.io.mesh_export import write_obj, write_ply

    stem, folder = Path(mesh.source).stem, Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    nameless = [f"Mesh.{index:03d}" for index in range(len(mesh.object_names))]
    if variant == "named":
        return Path(mesh.source)
    if variant == "stripped":
        path = folder / f"{stem}_stripped.glb"
        meshes = [replace(m, name=name) for m, name in zip(scene_export_meshes(mesh), nameless, strict=True)]
        export_glb(path, meshes, [])
    elif variant == "y-up OBJ":
        path = folder / f"{stem}_yup.obj"
        write_obj(path, mesh, up="y")
    elif variant == "one-mesh PLY":
        path = folder / f"{stem}_one.ply"
        write_ply(path, mesh, up="y")
    elif variant == "centimetres":
        path = folder / f"{stem}_yup_cm.obj"
        write_obj(path, mesh, up="y", unit=0.01)
    else:
        raise ValueError(f"unknown variant {variant!r}; one of {', '.join(VARIANTS)}")
    return path


def authored_postures(path: str | Path, source_frames: np.ndarray) -> np.ndarray:
    """The authored posture names [T] of a clip file written by ``paak.synth`` at the clip's source frames."""
    with np.load(path) as data:
        return data["postures"].astype(str)[source_frames]


class MeshJudge:
    """The scene's triangles with the queries the rules need."""

    def __init__(self, mesh: SceneMesh) -> None:
        self.mesh = mesh
        self.raycaster = o3d.t.geometry.RaycastingScene()
        self.raycaster.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                     o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        self.vertices = mesh.vertices.astype(np.float64)
        self.objects = []
        for index in range(len(mesh.object_names)):
            faces = mesh.object_faces(index)
            if len(faces):
                used = self.vertices[np.unique(faces)]
                self.objects.append((faces, used.min(axis=0), used.max(axis=0)))

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance [N] to the nearest triangle and that triangle's class [N]."""
        result = self.raycaster.compute_closest_points(o3d.core.Tensor(points.astype(np.float32)))
        distance = np.linalg.norm(result["points"].numpy() - points, axis=1)
        return distance, self.mesh.face_class[result["primitive_ids"].numpy().astype(np.int64)]

    def depth_inside(self, points: np.ndarray) -> np.ndarray:
        """Metres [N] each point lies inside an object (winding number > 0.5 of its own triangles), else 0."""
        inside = np.zeros(len(points), bool)
        for faces, low, high in self.objects:
            near = np.flatnonzero(((points >= low) & (points <= high)).all(axis=1) & ~inside)
            if len(near):
                inside[near] |= np.abs(igl.fast_winding_number(self.vertices, faces, points[near])) > 0.5
        depth = np.zeros(len(points))
        if inside.any():
            depth[inside] = self.closest(points[inside])[0]
        return depth

    def bones_through(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment crosses a surface with PASS_MARGIN to spare at both ends: the first hit from
        each end lies at least the margin away and the two hits leave no gap (a surface between them)."""
        direction = ends - starts
        length = np.linalg.norm(direction, axis=1)
        unit = direction / np.maximum(length, 1e-9)[:, None]
        rays = np.concatenate([np.concatenate([starts, unit], axis=1), np.concatenate([ends, -unit], axis=1)])
        hits = self.raycaster.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        forward, backward = hits[: len(starts)], hits[len(starts):]
        return (forward >= PASS_MARGIN) & (backward >= PASS_MARGIN) & (forward + backward <= length + 1e-4)


def _region_mask(body: BodySequence, region: str) -> np.ndarray:
    return np.isin(body.parts, [PART_INDEX[name] for name in REGIONS[region]])


def judge(judge_mesh: MeshJudge, body: BodySequence, transform: np.ndarray, postures: np.ndarray,
          rule: Rule) -> Verdict:
    """Judge the body placed by ``transform`` (clip -> world) against ``rule``; ``postures`` [T] are the
    clip's authored posture names per frame."""
    placed = transform_points(body.vertices, transform)  # [T, N, 3]
    frames = len(placed)
    reasons = []

    touch = 1.0
    for requirement in rule.touches:
        wanted = np.isin(postures, requirement.postures)
        if not wanted.any():
            continue
        accepted = np.isin(np.arange(len(CLASS_INDEX)), [CLASS_INDEX[name] for name in requirement.classes])
        regions = ["hand_l", "hand_r"] if requirement.region == "hands" else [requirement.region]
        ok = np.ones(int(wanted.sum()), bool)
        for region in regions:
            points = placed[wanted][:, _region_mask(body, region)]  # [W, R, 3]
            low = points[..., 2] <= points[..., 2].min(axis=1, keepdims=True) + REGION_BAND
            distance, classes = judge_mesh.closest(points[low])
            on = np.zeros(low.shape)
            on[low] = (distance <= TOUCH_DISTANCE) & accepted[classes]
            ok &= on.sum(axis=1) >= TOUCH_SHARE * low.sum(axis=1)
        share = float(ok.mean())
        touch = min(touch, share)
        if share < requirement.share:
            reasons.append(f"{requirement.region} on {'/'.join(requirement.classes)} in {share:.0%} of "
                           f"{'/'.join(requirement.postures)} frames")

    feet_on_floor = 1.0
    standing = np.isin(postures, rule.feet_on_floor)
    if standing.any():
        soles = placed[standing][:, _region_mask(body, "soles")]
        lowest = soles[np.arange(len(soles)), soles[..., 2].argmin(axis=1)]
        distance, classes = judge_mesh.closest(lowest)
        floor_ids = [CLASS_INDEX[name] for name in FLOOR_CLASSES]
        feet_on_floor = float(((distance <= FLOOR_DISTANCE) & np.isin(classes, floor_ids)).mean())
        if feet_on_floor < rule.feet_share:
            reasons.append(f"soles on the floor in {feet_on_floor:.0%} of standing frames")

    tested = placed[:, ::VERTEX_STRIDE]
    depth = judge_mesh.depth_inside(tested.reshape(-1, 3)).reshape(frames, -1)
    colliding = ((depth > DEEP).mean(axis=1) > DEEP_SHARE) | (depth.max(axis=1) > MAX_DEPTH)
    collision_free = float(1.0 - colliding.mean())
    if colliding.any():
        reasons.append(f"collisions in {int(colliding.sum())} frames (first {int(np.argmax(colliding))})")

    starts, ends = bone_segments(transform_points(body.joints, transform))
    through = judge_mesh.bones_through(starts.reshape(-1, 3), ends.reshape(-1, 3)).reshape(frames, -1).any(axis=1)
    if through.any():
        reasons.append(f"bones through surfaces in {int(through.sum())} frames (first {int(np.argmax(through))})")

    return Verdict(touch=touch, feet_on_floor=feet_on_floor, collision_free=collision_free,
                   worst_depth=float(depth.max()), pass_through_frames=int(through.sum()),
                   success=not reasons, reasons=tuple(reasons))
