"""BVH motion retargeted onto the body: a skeleton's motion (``paak.io.bvh``) as a SMPL-X parameter clip of the
mean-shape mannequin.

The retarget (docs/bvh.md): the source joints are posed by forward kinematics, turned to the project's
world (z up, metres; the up axis is read from the rest skeleton) and scaled so their leg length becomes the
mannequin's. Then, parent first, every SMPL-X bone of the mean-shape mannequin is turned so it points where
the matching source bone points: a swing onto the source direction on top of the source joint's own
rotation (which carries the twist), and for the pelvis and the upper spine, which branch, the rotation that
best fits several child directions at once. The pelvis is put where the source's hip centre is, and the
lowest point of the body over the first second is put on the floor (z = 0).
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from paak.body.model import MannequinBody
from paak.errors import InputError
from paak.io.bvh import Bvh, drop_rest_frame, forward_kinematics, read_bvh, rest_pose
from paak.io.clips import DEFAULT_FPS, POSE_DIM, Clip
from paak.joints import BODY_PARENTS, JOINT, NUM_BODY_JOINTS
from paak.resample import lerp_frames, resample_times, slerp_frames
from paak.transforms import unit

DEGENERATE_M = 1e-3  # a source bone shorter than this (scaled to the body) has no direction
FLOOR_WINDOW_S = 1.0

# Source names (lower case, namespace such as ``mixamorig:`` removed) of each SMPL-X joint, best first: the
# project's own (what ``paak export-bvh`` writes and mannequin-x calls them), Mixamo, CMU (cgspeed and the
# original ASF-derived names). The spine between pelvis and neck is matched by its place in the chain.
_LEFT_NAMES: dict[str, tuple[str, ...]] = {
    "hip": ("left_hip", "l_hip", "leftupleg", "lefthip", "leftthigh", "leftupperleg"),
    "knee": ("left_knee", "l_knee", "leftleg", "leftknee", "leftshin", "leftlowerleg"),
    "ankle": ("left_ankle", "l_ankle", "leftfoot", "leftankle"),
    "foot": ("left_foot", "l_foot", "lefttoebase", "lefttoe", "lefttoes"),
    "shoulder": ("left_shoulder", "l_shoulder", "leftarm", "leftupperarm", "leftshoulder"),
    "collar": ("left_collar", "l_collar", "leftcollar", "leftclavicle", "leftshoulder"),
    "elbow": ("left_elbow", "l_elbow", "leftforearm", "leftelbow", "leftlowerarm"),
    "wrist": ("left_wrist", "l_wrist", "lefthand", "leftwrist"),
}
SPINE = ("spine1", "spine2", "spine3")
REQUIRED = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
# The joints that branch: their rotation is fitted to several directions (the shoulders, not the collars,
# for the upper spine: a CMU collar starts where the spine ends, so its direction from there is nothing).
FRAME_POINTS: dict[int, tuple[int, ...]] = {
    JOINT["pelvis"]: (JOINT["left_hip"], JOINT["right_hip"], JOINT["spine1"]),
    JOINT["spine3"]: (JOINT["neck"], JOINT["left_shoulder"], JOINT["right_shoulder"]),
}


def _mirror(name: str) -> str:
    return name.replace("left", "right").replace("l_", "r_")


# Shoulders before collars: "LeftShoulder" is the upper arm beside "LeftCollar" (CMU) but the collar beside
# "LeftArm" (Mixamo, cgspeed), and a name serves one joint only.
NAME_CANDIDATES: dict[str, tuple[str, ...]] = {
    "pelvis": ("pelvis", "hips", "hip"),
    "neck": ("neck",),
    "head": ("head",),
    **{f"{side}_{part}": names if side == "left" else tuple(_mirror(n) for n in names)
       for part, names in _LEFT_NAMES.items() for side in ("left", "right")},
}



@dataclass(frozen=True)
class BvhImport:
    """A BVH file retargeted: the clip, and the source joints it follows, for checking and reporting."""

    clip: Clip
    targets: np.ndarray  # [T, 22, 3] source joint positions (world, metres, scaled, on the clip's floor)
    sources: tuple[str | None, ...]  # the source joint of each SMPL-X joint; None: in between, or not moved
    scale: float  # metres per file unit that gives the source the body's leg length
    up: str  # the file's up axis, "+y" for most


def load_bvh(path: str | os.PathLike[str], fps: float = DEFAULT_FPS) -> Clip:
    """Read a BVH file as a SMPL-X parameter clip of the mean-shape body at ``fps``."""
    return import_bvh(path, fps).clip


def import_bvh(path: str | os.PathLike[str], fps: float = DEFAULT_FPS) -> BvhImport:
    """Read, retarget onto the SMPL-X body joints, resample to ``fps`` and put on the floor."""
    bvh = read_bvh(path)
    bvh, dropped = drop_rest_frame(bvh)
    warnings = ["dropped frame 0: every rotation is zero there (the rest pose before the motion)"] if dropped else []
    rotations, positions = forward_kinematics(bvh)
    rest_rotations, rest_positions = forward_kinematics(rest_pose(bvh))
    sources = map_joints(path, bvh)
    up_rotation, up = _up_axis(rest_positions[0], sources)
    body_rest = _body_rest_joints()
    source_leg = _leg_length(rest_positions[0], sources)
    if source_leg <= 0:
        raise InputError(path, "the legs of the skeleton have zero length in its rest pose (the OFFSETs)")
    scale = _leg_length(body_rest, range(NUM_BODY_JOINTS)) / source_leg
    world_positions = scale * np.einsum("ij,fkj->fki", up_rotation, positions)
    world_rotations = up_rotation @ rotations @ up_rotation.T
    rest_world = scale * rest_positions[0] @ up_rotation.T
    chain = _chain(sources, body_rest)
    targets = _targets(world_positions, chain)
    rest_targets = _targets(rest_world[None], chain)[0]
    owners = _owners(bvh, sources, chain)
    globals_ = _solve(targets, rest_targets, body_rest, world_rotations, owners, chain)
    poses, trans = _parameters(globals_, targets, body_rest)
    times, source_frames = resample_times(len(poses), bvh.fps, fps)
    poses = slerp_frames(poses.reshape(len(poses), -1, 3), times).reshape(-1, POSE_DIM)
    trans, targets = lerp_frames(trans, times), lerp_frames(targets, times)
    floor = _lowest_point(poses, trans, fps)
    trans[:, 2] -= floor
    targets[..., 2] -= floor
    clip = Clip(path=str(path), kind="smplx", fps=float(fps), source_fps=bvh.fps,
                source_frames=source_frames + dropped, poses=poses.astype(np.float32),
                trans=trans.astype(np.float32), betas=np.zeros(10, np.float32), warnings=tuple(warnings))
    names = tuple(None if index is None else bvh.names[index] for index in sources)
    return BvhImport(clip, targets, names, float(scale), up)


def map_joints(path: str | os.PathLike[str], bvh: Bvh) -> list[int | None]:
    """The source joint of each SMPL-X body joint (None: not in the file); InputError without hips and legs."""
    plain = [re.sub(r"^.*[:|]", "", name).lower() for name in bvh.names]
    used: set[int] = set()
    sources: list[int | None] = [None] * NUM_BODY_JOINTS
    for joint, candidates in NAME_CANDIDATES.items():
        found = next((plain.index(name) for name in candidates if name in plain and plain.index(name) not in used),
                     None)
        if found is not None:
            sources[JOINT[joint]] = found
            used.add(found)
    missing = [joint for joint in REQUIRED if sources[JOINT[joint]] is None]
    if missing:
        shown = ", ".join(bvh.names[:8]) + (", ..." if len(bvh.names) > 8 else "")
        raise InputError(path, f"no {', '.join(missing)} to map onto the SMPL-X body (hips, knees and ankles are "
                               f"needed, by CMU or Mixamo names); the file has {shown}")
    for joint, source in zip(SPINE, _spine(bvh, sources), strict=False):
        sources[JOINT[joint]] = source
    return sources


def _spine(bvh: Bvh, sources: list[int | None]) -> list[int]:
    """The source joints strictly between the hips and the neck (or head) that are not on top of their parent,
    one for each of spine1..3 (spread over a longer chain, the top ones left to interpolation on a shorter one)."""
    top = sources[JOINT["neck"]] if sources[JOINT["neck"]] is not None else sources[JOINT["head"]]
    pelvis = sources[JOINT["pelvis"]]
    chain: list[int] = []
    while top is not None and top >= 0 and top != pelvis:
        top = int(bvh.parents[top])
        chain.insert(0, top)
    if not chain or chain[0] != pelvis:
        return []
    lengths = np.linalg.norm(bvh.offsets[chain[1:]], axis=1)
    between = [joint for joint, length in zip(chain[1:], lengths, strict=True) if length > 1e-9 * lengths.sum()]
    if len(between) <= len(SPINE):
        return between
    return [between[int(index)] for index in np.round(np.linspace(0, len(between) - 1, len(SPINE)))]


def _up_axis(rest: np.ndarray, sources: list[int | None]) -> tuple[np.ndarray, str]:
    """The rotation that turns the file's up axis (ankles to hips in the rest pose, to the nearest axis) to +z."""
    ankles = rest[[_at(sources, "left_ankle"), _at(sources, "right_ankle")]].mean(axis=0)
    rising = rest[_at(sources, "pelvis")] - ankles
    axis = int(np.argmax(np.abs(rising)))
    up = np.zeros(3)
    up[axis] = np.sign(rising[axis]) or 1.0
    return _swing(up, np.array([0.0, 0.0, 1.0])), f"{'+' if up[axis] > 0 else '-'}{'xyz'[axis]}"


def _leg_length(positions: np.ndarray, sources: Sequence[int | None]) -> float:
    """Mean hip-knee-ankle length of the two legs."""
    total = 0.0
    for side in ("left", "right"):
        hip, knee, ankle = (positions[_at(sources, f"{side}_{part}")] for part in ("hip", "knee", "ankle"))
        total += float(np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee))
    return total / 2


def _at(sources: Sequence[int | None], joint: str) -> int:
    """The source joint of a joint map_joints guarantees (pelvis, hips, knees, ankles)."""
    index = sources[JOINT[joint]]
    if index is None:
        raise ValueError(f"{joint} is not mapped")
    return index


@dataclass(frozen=True)
class _Link:
    """Where a SMPL-X joint's target comes from: a source joint, or a point between two SMPL-X joints."""

    source: int | None  # the source joint (mapped)
    between: tuple[int, int, float] | None  # (ancestor, descendant, fraction) of an unmapped joint in a chain


def _chain(sources: list[int | None], rest: np.ndarray) -> list[_Link | None]:
    """Each SMPL-X joint's link; None for an unmapped joint with nothing mapped below it (it keeps its rest)."""
    links: list[_Link | None] = []
    for joint, source in enumerate(sources):
        if source is not None:
            links.append(_Link(source, None))
            continue
        above = [joint]
        while sources[above[-1]] is None:
            above.append(BODY_PARENTS[above[-1]])
        below = _mapped_below(sources, joint)
        if below is None:
            links.append(None)
            continue
        path = [*reversed(above), *_primary_path(joint, below)[1:]]
        lengths = np.linalg.norm(np.diff(rest[path], axis=0), axis=1)
        fraction = lengths[: len(above) - 1].sum() / max(lengths.sum(), 1e-9)
        links.append(_Link(None, (above[-1], below, float(fraction))))
    return links


def _mapped_below(sources: Sequence[int | None], joint: int) -> int | None:
    """The first mapped joint down the chain of first children from ``joint`` (itself included), or None."""
    path = _primary_path(joint, None)
    return next((j for j in path if sources[j] is not None), None)


def _primary_path(joint: int, end: int | None) -> list[int]:
    """``joint`` and its first child, that one's first child, ... down to ``end`` or a leaf."""
    path = [joint]
    while path[-1] != end and _children(path[-1]):
        path.append(_children(path[-1])[0])
    return path


def _children(joint: int) -> list[int]:
    return [child for child, parent in enumerate(BODY_PARENTS) if parent == joint]


def _targets(positions: np.ndarray, links: list[_Link | None]) -> np.ndarray:
    """[F, 22, 3] where each SMPL-X joint should be (NaN for joints that keep their rest)."""
    targets = np.full((len(positions), NUM_BODY_JOINTS, 3), np.nan)
    for joint, link in enumerate(links):
        if link is not None and link.source is not None:
            targets[:, joint] = positions[:, link.source]
    for joint, link in enumerate(links):
        if link is not None and link.between is not None:
            above, below, fraction = link.between
            targets[:, joint] = targets[:, above] * (1 - fraction) + targets[:, below] * fraction
    return targets


def _owners(bvh: Bvh, sources: list[int | None], links: list[_Link | None]) -> list[int | None]:
    """The source joint whose rotation turns each SMPL-X bone (its twist): the source parent of the next mapped
    joint below; for a leaf, its own source joint."""
    owners: list[int | None] = []
    for joint, link in enumerate(links):
        children = _children(joint)
        below = _mapped_below(sources, children[0]) if link is not None and children else None
        mapped = None if below is None else sources[below]
        owners.append(sources[joint] if mapped is None else int(bvh.parents[mapped]))
    return owners


def _solve(
    targets: np.ndarray,
    rest_targets: np.ndarray,
    rest: np.ndarray,
    source_rotations: np.ndarray,
    owners: list[int | None],
    links: list[_Link | None],
) -> np.ndarray:
    """Global rotations [F, 22, 3, 3] of the SMPL-X joints that point each bone along its target, parent first.

    ``align[j]`` turns the SMPL-X rest bone onto the source rest bone (the whole body turned as the source's
    pelvis, then a swing for each bone's own rest direction, an A-pose arm, say); a frame's rotation is the
    source's rotation since its rest on top of that, swung onto the frame's direction."""
    frames = len(targets)
    globals_ = np.empty((frames, NUM_BODY_JOINTS, 3, 3))
    align = np.tile(np.eye(3), (NUM_BODY_JOINTS, 1, 1))
    for joint in range(NUM_BODY_JOINTS):
        parent = BODY_PARENTS[joint]
        points = [p for p in FRAME_POINTS.get(joint, _children(joint)[:1])
                  if links[joint] is not None and links[p] is not None
                  and np.linalg.norm(rest_targets[p] - rest_targets[joint]) > DEGENERATE_M]
        if joint in FRAME_POINTS and len(points) >= 2:
            align[joint] = _fit(rest[points] - rest[joint], rest_targets[points] - rest_targets[joint])
            moved = targets[:, points] - targets[:, joint, None]
            globals_[:, joint] = _fit(np.broadcast_to(rest_targets[points] - rest_targets[joint], moved.shape),
                                      moved) @ align[joint]
        elif points and owners[joint] is not None:
            child = points[0]
            turned = align[0] @ (rest[child] - rest[joint])
            align[joint] = _swing(turned, rest_targets[child] - rest_targets[joint]) @ align[0]
            base = source_rotations[:, owners[joint]] @ align[joint]
            pointing = base @ (rest[child] - rest[joint])
            globals_[:, joint] = _swing(pointing, targets[:, child] - targets[:, joint]) @ base
        elif links[joint] is not None and owners[joint] is not None:
            align[joint] = align[parent]
            globals_[:, joint] = source_rotations[:, owners[joint]] @ align[parent]
        else:
            align[joint] = align[parent]
            globals_[:, joint] = globals_[:, parent]
    return globals_


def _fit(rest: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Rotations [..., 3, 3] that best turn the directions ``rest`` [..., K, 3] onto ``moved`` (Kabsch)."""
    rest, moved = unit(np.broadcast_to(rest, moved.shape)), unit(moved)
    covariance = np.einsum("...ki,...kj->...ij", rest, moved)
    u, _, vt = np.linalg.svd(covariance)
    flip = np.where(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)) < 0, -1.0, 1.0)
    fix = np.broadcast_to(np.eye(3), flip.shape + (3, 3)).copy()
    fix[..., 2, 2] = flip
    return np.swapaxes(vt, -1, -2) @ fix @ np.swapaxes(u, -1, -2)


def _swing(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The shortest rotations [..., 3, 3] turning directions ``first`` onto ``second`` [..., 3]."""
    first, second = np.broadcast_arrays(unit(first), unit(second))
    axis = np.cross(first, second)
    sine, cosine = np.linalg.norm(axis, axis=-1), (first * second).sum(axis=-1)
    # Opposite directions: any axis at right angles to the first does.
    across = np.cross(first, np.where(np.abs(first[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    axis = unit(np.where((sine > 1e-9)[..., None], axis, across))
    rotvec = axis * np.arctan2(sine, cosine)[..., None]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*rotvec.shape[:-1], 3, 3)


def _parameters(globals_: np.ndarray, targets: np.ndarray, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """AMASS poses [F, 165] and trans [F, 3]: local rotations, and the pelvis put so the hip centres meet."""
    parents = np.array(BODY_PARENTS[1:])
    local = np.swapaxes(globals_[:, parents], -1, -2) @ globals_[:, 1:]
    matrices = np.concatenate((globals_[:, :1], local), axis=1).reshape(-1, 3, 3)
    poses = np.zeros((len(globals_), POSE_DIM))
    poses[:, : 3 * NUM_BODY_JOINTS] = Rotation.from_matrix(matrices).as_rotvec().reshape(len(globals_), -1)
    hips = [JOINT["left_hip"], JOINT["right_hip"]]
    hip_centre = rest[hips].mean(axis=0) - rest[0]
    pelvis = targets[:, hips].mean(axis=1) - globals_[:, 0] @ hip_centre
    return poses, pelvis - rest[0]


@lru_cache(maxsize=1)
def _mean_body() -> MannequinBody:
    """The mean-shape mannequin every BVH clip drives."""
    return MannequinBody()


def _body_rest_joints() -> np.ndarray:
    """The mean-shape mannequin's body joints [22, 3] in its rest pose (SMPL-X rest frame, y up)."""
    return np.asarray(_mean_body().rest_joints(), np.float64)


def _lowest_point(poses: np.ndarray, trans: np.ndarray, fps: float) -> float:
    """The height of the body's lowest vertex over the first second (the feet of a standing start)."""
    body = _mean_body()
    count = max(1, min(len(poses), round(FLOOR_WINDOW_S * fps)))
    return float(body.vertices(body.transforms(poses[:count], trans[:count]))[..., 2].min())

