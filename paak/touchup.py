"""Motion touch-up after a rigid placement: fit the clip to the furniture it was placed on (issue 26).

A rigid placement is right only when the furniture matches the one the clip was recorded on. The touch-up
keeps the placement and changes the motion a little: a per-frame vertical root offset puts the region each
support expects (the buttocks on a seat, the back on a bed) on its surface; analytic two-bone IK on the
SMPL-X legs and arms, each knee and elbow keeping its bending plane, holds the planted feet where the clip
plants them and puts resting hands on the table. Every change ramps in over the approach and out over the
release with a minimum-jerk profile (bounded root acceleration), is bounded (root and joint angle), and is
re-posed through the body model, so the skeleton that GLB and BVH export and the vertices agree. When the fit
would exceed a bound, leave a planted end unreached or add penetration or a pass-through to a frame, the
stage says why and leaves the clip as placed.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from paak.body import PART_INDEX, BodySequence, pose_clip
from paak.ik import rotation_angles, two_bone_ik
from paak.interaction import Interactions
from paak.io.clips import Clip
from paak.joints import BODY_PARENTS, JOINT, NUM_BODY_JOINTS
from paak.posture import POSTURE_INDEX
from paak.ramps import blend, held_blend, minimum_jerk, ramp_weights, runs_of
from paak.rotations import matrices_from_rotvecs, rotvecs_from_matrices
from paak.transforms import transform_points

# The metrics (and through them the scene's grids) are imported where a touch-up runs: the command line reads this
# module's default for every command.
if TYPE_CHECKING:
    from paak.metrics import Metrics, Penetration
    from paak.scene import Scene

ALREADY_FITS = 0.005  # metres: a support whose gaps are all below this is left alone (a matched placement is not
# touched)
# A frame gains penetration when its share of vertices deeper than ``paak.metrics.DEEP`` grows by more than DEEP_SHARE
# or its deepest vertex goes past MAX_DEPTH deeper than before.
DEEP_SHARE = 0.01
MAX_DEPTH = 0.04
REACH_TOLERANCE = 0.01  # metres a planted foot or resting hand may miss its target
CONTACT = 0.5  # contact probability from which a sampled vertex is in contact
TOUCHED = 1e-4  # metres or radians: a frame whose change is below this is untouched
REGION_BAND = 0.02  # metres above a region's lowest vertex its resting vertices are
PROBE = 0.2  # metres up and down from a contact vertex its support's top is looked for
PROBE_STEP = 0.005
PLANT_HEIGHT = 0.01  # metres above the clip's floor a foot's lowest vertex may be and still be planted
PLANT_SPEED = 0.1  # metres per second the stillest vertex of a planted foot moves at most
SOLE_TOUCH = 0.003  # metres above the clip's floor a sole vertex touches it (skating is measured on these)
SKATING_BOUND = 0.01  # metres a planted foot may slide within a stretch; beyond, the feet are locked (issue 26)
# The buttocks moved along the floor onto their seat when the rigid placement left them on its edge (issue 26's "small
# horizontal" root offset): by at most SEAT_SHIFT, on a grid of SHIFT_STEP, when that puts SHIFT_GAIN more of their
# resting vertices over one seat (a top within PROBE under each, within ON_SEAT of the median top).
SEAT_SHIFT = 0.06
SHIFT_STEP = 0.01
ON_SEAT = 0.02
SHIFT_GAIN = 0.2
SHARE_TIE = 0.02  # a smaller shift within this share of the best one's is taken instead
FIT_ROUNDS = 3  # fits at most, each closing what the one before left of the support gaps
RESIDUAL = 0.002  # metres of support gap left that need no further round
# The limbs as (upper joint, middle joint, end joint, the part whose contact plants the end).
LIMBS: tuple[tuple[str, str, str, str], ...] = (
    ("left_hip", "left_knee", "left_ankle", "foot_l"),
    ("right_hip", "right_knee", "right_ankle", "foot_r"),
    ("left_shoulder", "left_elbow", "left_wrist", "hand_l"),
    ("right_shoulder", "right_elbow", "right_wrist", "hand_r"),
)
# The hinge axis of each middle joint in its parent's rest frame (SMPL-X rest: y up, z forward, x to the
# left), signed so that a bend about it is the natural one: knees forward, elbows forward. Used only when a
# limb is straight and its own plane is undefined.
HINGE_AXES: dict[str, tuple[float, float, float]] = {
    "left_knee": (1.0, 0.0, 0.0), "right_knee": (1.0, 0.0, 0.0),
    "left_elbow": (0.0, -1.0, 0.0), "right_elbow": (0.0, 1.0, 0.0),
}
TOUCH_UP_DEFAULT = True  # on: measured to help, no matched case worse (bench_quality.py --touch-up: docs/placement.md)
SEAT_PARTS = ("pelvis",)  # the buttocks: the thighs tilt when the knees bend, their gap is no measure
LYING_PARTS = ("pelvis", "thigh_l", "thigh_r", "shin_l", "shin_r", "torso", "head")


@dataclass(frozen=True)
class TouchUpSettings:
    """The bounds and timing of a touch-up."""

    max_root_offset: float = 0.15  # metres
    max_joint_change_deg: float = 30.0
    ramp_s: float = 0.4  # seconds over which a change ramps in before a support and out after it


@dataclass(frozen=True)
class TouchUpReport:
    """What a touch-up changed and how the placement measures before and after (``applied`` False: unchanged)."""

    applied: bool
    reason: str  # why it was not applied ("" when it was, or when nothing needed fitting)
    frames_touched: int
    largest_root_offset_m: float
    largest_joint_change_deg: float
    largest_root_acceleration: float  # m/s^2 of the root offset
    support_gap_before_m: float  # the worst support's gap (buttocks to seat, back to bed, palms to table)
    support_gap_after_m: float
    foot_skating_before_m: float  # the worst slide of a planted foot over one planted stretch
    foot_skating_after_m: float
    metrics_before: Metrics
    metrics_after: Metrics

    def as_dict(self) -> dict:
        """The ``touch_up`` of ``place --json``."""
        record = dataclasses.asdict(self)
        record["metrics_before"] = self.metrics_before.as_dict()
        record["metrics_after"] = self.metrics_after.as_dict()
        return record

    def summary(self) -> str:
        """One line for the terminal and the application."""
        if not self.applied:
            return f"touch-up: not applied ({self.reason})" if self.reason else "touch-up: nothing to fit"
        return (f"touch-up: {self.frames_touched} frames, root moved up to {100 * self.largest_root_offset_m:.1f} cm, "
                f"joints up to {self.largest_joint_change_deg:.0f} deg; support gap "
                f"{100 * self.support_gap_before_m:.1f} -> {100 * self.support_gap_after_m:.1f} cm, foot skating "
                f"{100 * self.foot_skating_before_m:.1f} -> {100 * self.foot_skating_after_m:.1f} cm, pass-through "
                f"{self.metrics_before.pass_through:.3f} -> {self.metrics_after.pass_through:.3f}")


@dataclass(frozen=True)
class TouchUp:
    """The touched-up clip and body (the placed ones when not applied) and the report."""

    clip: Clip
    body: BodySequence
    report: TouchUpReport


def _part_mask(parts: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    return np.isin(parts, [PART_INDEX[name] for name in names])


def vertical_gaps(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Metres [N] each point lies above the top of the surface under it (negative: below the top of the solid it
    is in; NaN deeper than ``PROBE``), found along the vertical within ``PROBE`` of the point: where the sdf
    turns from inside below to outside above. The sdf itself is the distance to the nearest face, which inside a
    seat may be its side."""
    steps = np.arange(-PROBE, PROBE + 1e-9, PROBE_STEP)
    column = points[:, None, :] + steps[None, :, None] * np.array([0.0, 0.0, 1.0])
    sdf = scene.sdf_at(column.reshape(-1, 3)).reshape(len(points), len(steps))
    rises = (sdf[:, :-1] < 0) & (sdf[:, 1:] >= 0)  # a top between step k and k + 1
    crossing = steps[:-1] + PROBE_STEP * sdf[:, :-1] / np.where(rises, sdf[:, :-1] - sdf[:, 1:], 1.0)
    nearest = np.where(rises, np.abs(crossing), np.inf).argmin(axis=1)
    found = rises[np.arange(len(points)), nearest]
    gaps = -crossing[np.arange(len(points)), nearest]
    # No top within reach: far above anything (the sdf says how far), or deep inside a solid: NaN, no support to
    # fit to (a foot the rigid placement left inside a seat is not put on the seat's top).
    return np.where(found, gaps, np.where(sdf[:, len(steps) // 2] >= 0, np.maximum(sdf[:, len(steps) // 2], PROBE),
                                          np.nan))


def _support_gaps(scene: Scene, vertices: np.ndarray, transform: np.ndarray, region: np.ndarray, frames: np.ndarray,
                  floor: bool = False, shift: np.ndarray | None = None) -> np.ndarray:
    """[T] per frame of ``frames`` the least vertical gap of the region's lowest vertices (``vertices`` [T, N, 3] at
    full resolution in the clip frame, placed by ``transform`` and moved by ``shift`` [T, 3] when given; ``region``
    [N]) to the surface under them, or with ``floor`` to the walkable floor under them (a foot rests on the floor,
    not on the top of a table it walks through; NaN in other frames): how far the region's lowest point hovers
    above (or sinks into) its support."""
    gaps = np.full(len(vertices), np.nan)
    chosen = np.flatnonzero(frames)
    if not len(chosen):
        return gaps
    # Only the frames and vertices read are placed (a row is placed alike alone or among the body's).
    resting = transform_points(vertices[np.ix_(chosen, np.flatnonzero(region))], transform)  # [F, R, 3]
    if shift is not None:
        resting = resting + shift[chosen][:, None]
    heights = resting[..., 2]
    lowest = heights <= heights.min(axis=1, keepdims=True) + REGION_BAND
    points = resting[lowest]
    each = points[:, 2] - scene.floor_height_at(points[:, :2]) if floor else vertical_gaps(scene, points)
    frame_of = np.repeat(np.arange(len(chosen)), lowest.sum(axis=1))
    least = np.full(len(chosen), np.nan)
    np.fmin.at(least, frame_of, each)  # NaN (deep inside) only where every resting vertex is
    gaps[chosen] = least
    return gaps


@dataclass(frozen=True)
class _Supports:
    """Which frames rest on what (from the interaction estimate) and the full-resolution vertices that rest."""

    seated: np.ndarray  # [T] bool: the root carries the fit on a seat...
    lying: np.ndarray  # [T] bool: ...or on a bed
    hands: dict[str, np.ndarray]  # part -> [T] bool: reaching with that hand in contact
    feet: dict[str, np.ndarray]  # part -> [T] bool: the foot planted
    standing: np.ndarray  # [T] bool: on planted feet, neither seated nor lying (the feet carry the root)
    seat_region: np.ndarray  # [N] bool
    lying_region: np.ndarray  # [N] bool


def _supports(body: BodySequence, interactions: Interactions) -> _Supports:
    sampled = body.parts[body.sample]
    posture = interactions.posture

    def touching(names: tuple[str, ...]) -> np.ndarray:
        return np.asarray((interactions.contact[:, _part_mask(sampled, names)] > CONTACT).any(axis=1))

    seated = (posture == POSTURE_INDEX["sitting"]) & touching(SEAT_PARTS)
    lying = (posture == POSTURE_INDEX["lying"]) & touching(LYING_PARTS)
    feet = planted_feet(body, interactions)
    return _Supports(
        seated=seated, lying=lying,
        hands={part: (posture == POSTURE_INDEX["reaching"]) & touching((part,)) for part in ("hand_l", "hand_r")},
        feet=feet, standing=(feet["foot_l"] | feet["foot_r"]) & ~seated & ~lying,
        seat_region=_part_mask(body.parts, SEAT_PARTS), lying_region=_part_mask(body.parts, LYING_PARTS))


def _gap_tracks(scene: Scene, body: BodySequence, transform: np.ndarray, supports: _Supports,
                shift: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """[T] gaps of the body's support ("body": seat or bed, with the buttocks moved by ``shift`` [T, 3] when
    given), of the feet while standing ("standing": the lower planted foot), of each hand to its table and of each
    planted foot to the floor (NaN where a frame has no such support)."""
    vertices = body.vertices
    seat = _support_gaps(scene, vertices, transform, supports.seat_region, supports.seated, shift=shift)
    lying = _support_gaps(scene, vertices, transform, supports.lying_region, supports.lying & ~supports.seated)
    tracks = {"body": np.where(np.isnan(seat), lying, seat)}
    for part, frames in supports.hands.items():
        tracks[part] = _support_gaps(scene, vertices, transform, body.parts == PART_INDEX[part], frames)
    for part, frames in supports.feet.items():
        tracks[part] = _support_gaps(scene, vertices, transform, body.parts == PART_INDEX[part], frames, floor=True)
    feet = np.stack([tracks["foot_l"], tracks["foot_r"]])
    lower = np.where(np.isnan(feet), np.inf, feet).min(axis=0)
    tracks["standing"] = np.where(supports.standing & np.isfinite(lower), lower, np.nan)
    return tracks


def planted_feet(body: BodySequence, interactions: Interactions) -> dict[str, np.ndarray]:
    """Per foot part [T] bool: the foot is in floor contact, its lowest vertex within ``PLANT_HEIGHT`` of the
    clip's floor and some vertex of it nearly still (``PLANT_SPEED``: the heel, the ball or the toe it pivots on).
    A foot lifted for a shuffle is in soft contact but not planted, nor is a walk's foot swinging low."""
    sampled_parts = body.parts[body.sample]
    planted = {}
    for part in ("foot_l", "foot_r"):
        contact = (interactions.contact[:, sampled_parts == PART_INDEX[part]] > CONTACT).any(axis=1)
        foot = body.vertices[:, body.parts == PART_INDEX[part]]
        lowest = foot[..., 2].min(axis=1)
        speed = np.linalg.norm(np.gradient(foot[..., :2], axis=0), axis=-1).min(axis=1) * body.fps if len(foot) > 1 \
            else np.zeros(len(foot))
        planted[part] = contact & (lowest - interactions.floor_height <= PLANT_HEIGHT) & (speed <= PLANT_SPEED)
    return planted


def _sole_displacements(body: BodySequence, part: str, stretch: slice) -> Iterator[tuple[int, np.ndarray]]:
    """Per frame of a planted stretch with a sole vertex touching, those vertices' horizontal displacements [n, 2]
    from where each first touched in the stretch (the rule of ``foot_skating``)."""
    points = body.vertices[:, body.parts == PART_INDEX[part], :2]  # [T, F, 2]
    heights = body.vertices[:, body.parts == PART_INDEX[part], 2]
    touching = heights <= heights[stretch].min() + SOLE_TOUCH
    first = np.full(points.shape[1:], np.nan)
    for t in range(stretch.start, stretch.stop):
        new = touching[t] & np.isnan(first[:, 0])
        first[new] = points[t, new]
        if touching[t].any():
            yield t, points[t, touching[t]] - first[touching[t]]


def foot_skating(body: BodySequence, planted: dict[str, np.ndarray]) -> float:
    """Metres: the worst horizontal slide of a planted foot within one planted stretch. The foot's vertices within
    ``SOLE_TOUCH`` of its lowest point over the stretch touch the floor (a touch-up may have moved the feet onto
    the scene's floor, off the clip's); per frame, the median distance of the touching vertices from where each
    first touched in the stretch (rolling over the sole moves no touching vertex; a slide moves them all; mocap
    jitter does not add up). ``planted`` is ``planted_feet`` of the clip as recorded (before any touch-up)."""
    worst = 0.0
    for part, frames in planted.items():
        for stretch in runs_of(frames):
            for _, moved in _sole_displacements(body, part, stretch):
                worst = max(worst, float(np.median(np.linalg.norm(moved, axis=-1))))
    return worst


def foot_locks(body: BodySequence, planted: dict[str, np.ndarray], ramp: int) -> dict[str, np.ndarray]:
    """Per foot [T, 3] (clip frame, horizontal) the move that holds a planted foot where its sole first touched:
    within each planted stretch minus the touching vertices' median slide so far; after it, eased back to zero over
    ``ramp`` frames while the foot swings (or over the gap to the next stretch, which starts from zero)."""
    locks = {}
    for part, frames in planted.items():
        lock = np.zeros((len(frames), 3))
        pieces = runs_of(frames)
        for index, stretch in enumerate(pieces):
            last = np.zeros(2)
            for t, moved in _sole_displacements(body, part, stretch):
                last = -np.median(moved, axis=0)
                lock[t, :2] = last
            for t in range(stretch.start, stretch.stop):  # a frame with no sole touching keeps the lock before it
                if not lock[t, :2].any() and t > stretch.start:
                    lock[t, :2] = lock[t - 1, :2]
            end = pieces[index + 1].start if index + 1 < len(pieces) else len(frames)
            span = min(ramp, end - stretch.stop)
            after = np.arange(1, span + 1)
            lock[stretch.stop - 1 + after, :2] = np.multiply.outer(minimum_jerk(1 - after / (span + 1)),
                                                                    lock[stretch.stop - 1, :2])
        locks[part] = lock
    return locks


def _local_rotations(clip: Clip) -> np.ndarray:
    """[T, 22, 3, 3] the body joints' local rotations of a parameter clip (joint 0: the global orientation)."""
    poses = clip.parameters()[0][:, : 3 * NUM_BODY_JOINTS].astype(np.float64)
    return matrices_from_rotvecs(poses.reshape(len(poses), NUM_BODY_JOINTS, 3))


def _world_from_local(local: np.ndarray) -> np.ndarray:
    """[T, 22, 3, 3] world rotations of the body joints from their local rotations."""
    world = np.empty_like(local)
    for joint, parent in enumerate(BODY_PARENTS):
        world[:, joint] = local[:, joint] if parent < 0 else world[:, parent] @ local[:, joint]
    return world


def _stretch_offsets(gaps: np.ndarray) -> list[tuple[slice, float]]:
    """Each stretch of support with the offset that closes its median gap."""
    return [(stretch, -float(np.median(gaps[stretch]))) for stretch in runs_of(~np.isnan(gaps))]


def seat_share(scene: Scene, points: np.ndarray) -> float:
    """The share of ``points`` [K, 3] (a region's resting vertices) over one seat: a top found within ``PROBE`` of
    each (not the floor far below an edge, not deep inside a solid), within ``ON_SEAT`` of the median such top."""
    gaps = vertical_gaps(scene, points)
    found = np.abs(gaps) < PROBE  # NaN compares False
    if not found.any():
        return 0.0
    tops = points[found, 2] - gaps[found]
    return float(np.sum(np.abs(tops - np.median(tops)) <= ON_SEAT) / len(points))


def seat_shifts(scene: Scene, vertices: np.ndarray, transform: np.ndarray, region: np.ndarray,
                seated: np.ndarray) -> list[tuple[slice, np.ndarray]]:
    """Per seated stretch, the smallest horizontal shift (world [3], z 0) within ``SEAT_SHIFT`` that puts
    ``SHIFT_GAIN`` more of the buttocks' resting vertices (``vertices`` [T, N, 3] at full resolution in the clip
    frame, placed by ``transform``; ``region`` [N], in the stretch's middle frame) over one seat (``seat_share``),
    within ``SHARE_TIE`` of the best share (none when no shift gains that much: a body well on its seat is not
    moved)."""
    grid = np.arange(-SEAT_SHIFT, SEAT_SHIFT + 1e-9, SHIFT_STEP)
    steps = np.array([(x, y, 0.0) for x in grid for y in grid if np.hypot(x, y) <= SEAT_SHIFT + 1e-9])
    steps = steps[np.argsort(np.hypot(steps[:, 0], steps[:, 1]), kind="stable")]  # the smallest first
    shifts = []
    for stretch in runs_of(seated):
        frame = (stretch.start + stretch.stop - 1) // 2
        resting = transform_points(vertices[frame, region], transform)
        points = resting[resting[:, 2] <= resting[:, 2].min() + REGION_BAND]
        shares = np.array([seat_share(scene, points + step) for step in steps])
        best = int(np.argmax(shares >= shares.max() - SHARE_TIE))  # the smallest shift about as good as the best
        if shares[best] >= shares[0] + SHIFT_GAIN:
            shifts.append((stretch, steps[best]))
    return shifts


@dataclass(frozen=True)
class _Fit:
    clip: Clip
    body: BodySequence
    root_offset: np.ndarray  # [T, 3] metres in the world
    joint_change: np.ndarray  # [T, 22] radians of each body joint's local rotation change
    miss: float  # metres the worst held end misses its target
    metrics: Metrics | None = None  # measured once the fit is accepted

    @property
    def frames_touched(self) -> int:
        """Frames whose root or a joint changed."""
        return int(((np.linalg.norm(self.root_offset, axis=1) > TOUCHED) | (self.joint_change.max(axis=1) > TOUCHED))
                   .sum())

    def root_acceleration(self, fps: float) -> float:
        """m/s^2: the root offset's largest acceleration."""
        if len(self.root_offset) < 3:
            return 0.0
        return float(np.linalg.norm(np.diff(self.root_offset, 2, axis=0), axis=1).max() * fps**2)


def _fit(clip: Clip, body: BodySequence, transform: np.ndarray, root_offset: np.ndarray,
         end_offsets: dict[str, np.ndarray], planted: dict[str, np.ndarray], locks: dict[str, np.ndarray], ramp: int,
         body_model: str | os.PathLike[str] | None) -> _Fit:
    """The clip with the root moved by ``root_offset`` [T, 3] (world metres), the planted feet held where they were
    (moved by their ``end_offsets`` onto the floor and by their ``locks`` [T, 3], clip frame, to where their soles
    first touched), the hands moved by theirs while they rest (and held there), re-posed through the body model."""
    frames = body.num_frames
    up = np.zeros((frames, 3))
    up[:, 2] = 1.0
    to_clip = transform[:3, :3]  # rows @ R is R^T applied: a world direction in the clip frame
    offset = root_offset @ to_clip
    local = _local_rotations(clip)
    world = _world_from_local(local)
    original = body.joints.astype(np.float64)
    joints = original + offset[:, None]
    new_local = local.copy()
    miss = 0.0
    for upper, middle, end, part in LIMBS:
        i, j, k = JOINT[upper], JOINT[middle], JOINT[end]
        # A foot is held while planted, a hand only while its own correction holds it.
        plant = ramp_weights(planted[part] if part in planted else end_offsets[part] != 0, ramp)
        correction = (up * end_offsets[part][:, None]) @ to_clip
        target = original[:, k] + (1 - plant)[:, None] * offset + correction + locks.get(part, 0.0)
        fallback = np.einsum("tab,b->ta", world[:, i], np.asarray(HINGE_AXES[middle]))
        upper_turn, lower_turn, _ = two_bone_ik(joints[:, i], joints[:, j], joints[:, k], target, fallback)
        upper_world = upper_turn @ world[:, i]
        middle_world = lower_turn @ upper_turn @ world[:, j]
        new_local[:, i] = np.swapaxes(world[:, BODY_PARENTS[i]], -1, -2) @ upper_world
        new_local[:, j] = np.swapaxes(upper_world, -1, -2) @ middle_world
        new_local[:, k] = np.swapaxes(middle_world, -1, -2) @ world[:, k]  # the foot or hand keeps its orientation
        reached = _limb_end(joints, i, j, k, upper_turn, lower_turn)
        held = plant > 0.999
        if held.any():
            miss = max(miss, float(np.linalg.norm(reached[held] - target[held], axis=-1).max()))
    poses, trans, _ = clip.parameters()
    poses = poses.copy()
    rotvecs = rotvecs_from_matrices(new_local).reshape(frames, -1)
    poses[:, : 3 * NUM_BODY_JOINTS] = rotvecs.astype(poses.dtype)
    fitted = dataclasses.replace(clip, poses=poses, trans=(trans + offset).astype(trans.dtype))
    change = rotation_angles(np.swapaxes(local, -1, -2) @ new_local)
    return _Fit(fitted, pose_clip(fitted, body_model), root_offset, change, miss)


def _limb_end(joints: np.ndarray, i: int, j: int, k: int, upper_turn: np.ndarray,
              lower_turn: np.ndarray) -> np.ndarray:
    """Where the end joint lands after the two turns."""
    new_mid = joints[:, i] + np.einsum("tab,tb->ta", upper_turn, joints[:, j] - joints[:, i])
    return new_mid + np.einsum("tab,tb->ta", lower_turn @ upper_turn, joints[:, k] - joints[:, j])


def _worst_gap(tracks: dict[str, np.ndarray]) -> float:
    """The largest |median gap| over the support stretches of every track (0 when there is none)."""
    return max((abs(offset) for track in tracks.values() for _, offset in _stretch_offsets(track)), default=0.0)


def touch_up(scene: Scene, clip: Clip, body: BodySequence, interactions: Interactions, transform: np.ndarray,
             metrics_before: Metrics | None = None, body_model: str | os.PathLike[str] | None = None,
             settings: TouchUpSettings = TouchUpSettings()) -> TouchUp:
    """Fit the clip placed by ``transform`` (clip -> world) to the scene (see the module docstring);
    ``body_model`` as for ``pose_clip``; ``metrics_before`` saves measuring the rigid placement again. With the
    buttocks moved onto their seat along the floor when the rigid placement left them on its edge; when that fit is
    refused, the fit without it."""
    from paak.metrics import evaluate, penetration, placed_sdf

    before = evaluate(scene, body, interactions, transform) if metrics_before is None else metrics_before

    @cache
    def rigid_penetration() -> Penetration:
        """The placed body's penetration, for every attempt's depth test: measured with the metrics before, or
        read once (metrics from a file do not carry it)."""
        if before.penetration is not None:
            return before.penetration
        return penetration(placed_sdf(scene, body.vertices, transform)[1])

    supports = _supports(body, interactions)
    skating_before = foot_skating(body, supports.feet)
    tracks = _gap_tracks(scene, body, transform, supports)
    gap_before = _worst_gap(tracks)

    def unchanged(reason: str = "") -> TouchUp:
        return TouchUp(clip, body, TouchUpReport(
            applied=False, reason=reason, frames_touched=0, largest_root_offset_m=0.0, largest_joint_change_deg=0.0,
            largest_root_acceleration=0.0, support_gap_before_m=gap_before, support_gap_after_m=gap_before,
            foot_skating_before_m=skating_before, foot_skating_after_m=skating_before, metrics_before=before,
            metrics_after=before))

    if body.skeleton is None or clip.kind != "smplx":
        return unchanged("a mesh sequence has no skeleton to adjust")
    frames, ramp = body.num_frames, max(1, round(settings.ramp_s * body.fps))
    shifts = seat_shifts(scene, body.vertices, transform, supports.seat_region, supports.seated)
    reason = ""
    for shift in ([blend(shifts, frames, ramp)] if shifts else []) + [np.zeros((frames, 3))]:
        # The seat's gaps are read where the shift puts the buttocks.
        attempt = _attempt(scene, clip, body, interactions, transform, before, body_model, settings, supports,
                           _gap_tracks(scene, body, transform, supports, shift) if shift.any() else tracks, shift,
                           ramp, rigid_penetration)
        if isinstance(attempt, _Fit):
            assert attempt.metrics is not None  # an accepted fit is measured
            return TouchUp(attempt.clip, attempt.body, TouchUpReport(
                applied=True, reason="", frames_touched=attempt.frames_touched,
                largest_root_offset_m=float(np.linalg.norm(attempt.root_offset, axis=1).max()),
                largest_joint_change_deg=float(np.degrees(attempt.joint_change.max())),
                largest_root_acceleration=attempt.root_acceleration(body.fps), support_gap_before_m=gap_before,
                support_gap_after_m=_worst_gap(_gap_tracks(scene, attempt.body, transform, supports)),
                foot_skating_before_m=skating_before, foot_skating_after_m=foot_skating(attempt.body, supports.feet),
                metrics_before=before, metrics_after=attempt.metrics))
        reason = attempt
    return unchanged(reason)


def _attempt(scene: Scene, clip: Clip, body: BodySequence, interactions: Interactions, transform: np.ndarray,
             before: Metrics, body_model: str | os.PathLike[str] | None, settings: TouchUpSettings,
             supports: _Supports, tracks: dict[str, np.ndarray], shift: np.ndarray, ramp: int,
             rigid_penetration: Callable[[], Penetration]) -> _Fit | str:
    """One fit of ``touch_up`` with the root moved along the floor by ``shift`` [T, 3] (its metrics measured), or
    why it is refused ("" when there is nothing to fit); ``rigid_penetration`` gives the placed body's."""
    frames = body.num_frames
    # A support whose every stretch fits already is left alone; one that needs fitting gets every stretch's offset,
    # the small ones too (left out, the blend between its neighbours would move that stretch: a planted foot).
    offsets = {name: pieces if any(abs(offset) >= ALREADY_FITS for _, offset in pieces) else []
               for name, pieces in ((name, _stretch_offsets(track)) for name, track in tracks.items())}
    too_far = max((abs(offset) for pieces in offsets.values() for _, offset in pieces), default=0.0)
    if too_far > settings.max_root_offset:
        return (f"a support is {100 * too_far:.0f} cm from where the clip expects it, more than "
                f"{100 * settings.max_root_offset:.0f} cm")
    locks = foot_locks(body, supports.feet, ramp)
    sliding = foot_skating(body, supports.feet) > SKATING_BOUND
    if not any(offsets.values()) and not shift.any() and not sliding:
        return ""
    if not sliding:
        locks = {}
    fit = None
    for _ in range(FIT_ROUNDS):
        vertical = blend(offsets["body"] + offsets["standing"], frames, ramp)
        fit = _fit(clip, body, transform, shift + vertical[:, None] * [0.0, 0.0, 1.0],
                   {part: held_blend(offsets[part], frames, ramp) for part in (*supports.hands, *supports.feet)},
                   supports.feet, locks, ramp, body_model)
        # Bending the limbs moves some of the support region (the thighs) too: close what is left and fit again.
        residual = _gap_tracks(scene, fit.body, transform, supports)
        left = {name: [(stretch, offset + -float(np.median(residual[name][stretch])))
                       for stretch, offset in pieces] for name, pieces in offsets.items()}
        if all(abs(new - old) < RESIDUAL for name in offsets
               for (_, new), (_, old) in zip(left[name], offsets[name], strict=True)):
            break
        offsets = left
    assert fit is not None
    largest_change = float(np.degrees(fit.joint_change.max()))
    if largest_change > settings.max_joint_change_deg:
        return f"a joint would turn {largest_change:.0f} deg, more than {settings.max_joint_change_deg:.0f}"
    if fit.miss > REACH_TOLERANCE:
        return f"a planted foot or resting hand would miss its place by {100 * fit.miss:.1f} cm"
    largest_offset = float(np.linalg.norm(fit.root_offset, axis=1).max())
    if largest_offset > settings.max_root_offset:
        return f"the root would move {100 * largest_offset:.0f} cm, more than {100 * settings.max_root_offset:.0f} cm"
    from paak.metrics import evaluate, penetration, placed_sdf

    placed = placed_sdf(scene, fit.body.vertices, transform)
    now, rigid = penetration(placed[1]), rigid_penetration()
    gained = (now.deep_share > rigid.deep_share + DEEP_SHARE) | (now.depth > np.maximum(rigid.depth, MAX_DEPTH))
    if gained.any():
        return f"{int(gained.sum())} frames would go deeper into the scene (first {int(np.argmax(gained))})"
    after = evaluate(scene, fit.body, interactions, transform, placed)
    if after.pass_through > before.pass_through:
        return "a bone would pass through furniture in more frames"
    return dataclasses.replace(fit, metrics=after)
