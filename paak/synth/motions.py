"""The motion catalogue: each motion is its key poses, phase durations and support heights, performed by
one builder (``_Actor.perform``); a few add their own step (gait curves, a flight, a hop, contact labels).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from paak.body.model import MannequinBody
from paak.io.clips import save_clip_npz
from paak.synth.poses import (
    Key,
    hands_raised,
    legs_up,
    lowering,
    pose_index,
    reclining,
    rotvec,
    seated,
    set_arms_rest,
    set_head,
    set_leg,
    set_spine,
    squat,
    standing,
    supine,
)
from paak.synth.solve import (
    Regions,
    Track,
    jittered,
    key_track,
    leaning_for_height,
    minimum_jerk,
    phase_frames,
    seated_for_height,
    solve_root,
)

REACH_HOVER = 0.08  # metres above the table top the palms pass on their way onto it and off it
PERCH_SHIFT = 0.15  # metres the body shifts back onto a high seat once perched
PERCH_HOP = 0.1  # metres the body rises while it perches, over the seat's edge
BED_SCOOT = 0.35  # metres the body slides between a bed's edge and its middle, lying down or getting up


@dataclass(frozen=True)
class MotionParams:
    """Knobs shared by every motion: scene heights, timing, placement and body shape."""

    seat_height: float = 0.45
    bed_height: float = 0.45
    table_height: float = 0.74
    duration_scale: float = 1.0
    heading: float = 0.0
    start: tuple[float, float] = (0.0, 0.0)
    betas: tuple[float, ...] = (0.0,) * 10
    jitter: float = 0.0
    seed: int = 0
    fps: float = 30.0


@dataclass(frozen=True)
class Motion:
    """SMPL-X parameters in AMASS layout, with the authored posture of every frame (the truth an
    interaction estimate is checked against: names from ``paak.interaction.POSTURES``)."""

    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    fps: float
    gender: str = "neutral"
    postures: tuple[str, ...] = ()

    def save(self, path: str | Path) -> None:
        """Write the motion as an AMASS-layout .npz (atomically), its postures as the extra key ``postures``."""
        save_clip_npz(path, self.poses, self.trans, self.betas, self.fps, self.gender,
                      extra={"postures": np.asarray(self.postures, dtype=str)} if self.postures else None)


@dataclass(frozen=True)
class Drift:
    """A scripted slide of the root along the heading while seat or bed holds the pelvis (nothing rolls it):
    ``distance`` metres (negative: backwards) eased with minimum jerk over the frames of the phases from
    ``phases[0]`` up to ``phases[1]`` (None: to the end), the ease running over ``span`` of its [0, 1]."""

    distance: float
    span: tuple[float, float] = (0.0, 1.0)
    phases: tuple[int, int | None] = (0, None)

    def offsets(self, counts: list[int], heading: float) -> np.ndarray:
        """Root offsets [T, 2] for phases of ``counts`` frames (plus the last key's frame)."""
        frames = sum(counts) + 1
        first = sum(counts[: self.phases[0]])
        end = frames if self.phases[1] is None else sum(counts[: self.phases[1]])
        progress = np.zeros(frames)
        progress[first:end] = minimum_jerk(np.linspace(*self.span, end - first))
        progress[end:] = 1.0
        forward = np.array([np.cos(heading), np.sin(heading)])
        return self.distance * progress[:, None] * forward[None]


@dataclass
class _Take:
    """A motion solved onto its surfaces, open to a motion's own steps before it becomes a ``Motion``."""

    actor: _Actor
    poses: np.ndarray
    trans: np.ndarray
    postures: list[str]
    counts: list[int] = field(default_factory=list)  # frames of each key phase

    def phase(self, index: int) -> tuple[slice, np.ndarray]:
        """The frames of key phase ``index`` and the phase's progress in [0, 1) at each."""
        start, count = sum(self.counts[:index]), self.counts[index]
        return slice(start, start + count), np.arange(count) / count

    def keep_on_contact(self, posture: str, region: np.ndarray, height: float, otherwise: str,
                        tolerance: float = 0.02) -> None:
        """Keep ``posture`` only on frames where the region's lowest vertex is within ``tolerance`` of a surface
        at ``height`` (``otherwise`` elsewhere): a contact posture's truth is the contact, not the half-way
        point of the key transition into it."""
        body = self.actor.body
        lowest = body.vertices(body.transforms(self.poses, self.trans), region)[..., 2].min(axis=1)
        touching = lowest <= height + tolerance
        self.postures = [otherwise if name == posture and not touch else name
                         for name, touch in zip(self.postures, touching, strict=True)]

    def motion(self) -> Motion:
        """The finished motion."""
        params = self.actor.params
        return Motion(poses=self.poses, trans=self.trans, betas=np.asarray(params.betas, np.float32),
                      fps=params.fps, postures=tuple(self.postures))


@dataclass(frozen=True)
class _Actor:
    """The body of ``params`` with its vertex regions and the motion's random generator."""

    params: MotionParams
    body: MannequinBody
    regions: Regions
    rng: np.random.Generator

    @classmethod
    def of(cls, params: MotionParams) -> _Actor:
        body = MannequinBody(np.asarray(params.betas, np.float32))
        return cls(params, body, Regions(body), np.random.default_rng(params.seed))

    def solve(self, track: Track, heights: dict[str, float], drift: np.ndarray | None = None) -> _Take:
        """The track with its root solved onto the support ``heights``."""
        poses, trans = solve_root(self.body, self.regions, track, heights, self.params.heading, self.params.start,
                                  drift)
        return _Take(self, poses, trans, list(track.posture))

    def perform(self, keys: list[Key], durations: list[float], heights: dict[str, float],
                drift: Drift | None = None, fixed: tuple[int, ...] = ()) -> _Take:
        """Keys joined by phases of ``durations`` seconds (scaled and jittered, but for the ``fixed`` phases),
        the root on the support ``heights`` and slid by ``drift``."""
        params = self.params
        durations = jittered(durations, params.duration_scale, params.jitter, self.rng, fixed)
        counts = [phase_frames(duration, params.fps) for duration in durations]
        track = key_track(keys, durations, params.fps)
        take = self.solve(track, heights, None if drift is None else drift.offsets(counts, params.heading))
        take.counts = counts
        return take


# Sagittal gait curves (degrees) over one cycle starting at the left heel strike.
_GAIT_PHASE = np.array([0.0, 0.12, 0.3, 0.5, 0.62, 0.75, 0.88, 1.0])
_GAIT_HIP = np.array([24.0, 20.0, 6.0, -10.0, -4.0, 18.0, 27.0, 24.0])
_GAIT_KNEE = np.array([4.0, 16.0, 6.0, 8.0, 42.0, 64.0, 24.0, 4.0])
_GAIT_ANKLE = np.array([0.0, -6.0, 6.0, 8.0, -12.0, 8.0, 6.0, 0.0])


def _gait_curve(values: np.ndarray) -> CubicSpline:
    return CubicSpline(_GAIT_PHASE, values, bc_type="periodic")


def walk(params: MotionParams = MotionParams(), steps: float = 4.0, turn: float = 20.0) -> Motion:
    """A few steps from standing to standing with arm swing and a gentle ``turn`` (degrees) of heading."""
    actor = _Actor.of(params)
    period = 1.05 * params.duration_scale * (1.0 + params.jitter * actor.rng.uniform(-1.0, 1.0))
    frames = int(round((steps / 2 + 0.6) * period * params.fps))
    times = np.arange(frames) / params.fps
    ramp_time = 0.35 * period
    amplitude = minimum_jerk(times / ramp_time) * minimum_jerk((times[-1] - times) / ramp_time)
    phase = np.mod(times / period, 1.0)
    hip, knee, ankle = (_gait_curve(values) for values in (_GAIT_HIP, _GAIT_KNEE, _GAIT_ANKLE))
    stand = standing().body
    track_body = np.broadcast_to(stand, (frames, *stand.shape)).copy()
    swing = {}
    for side, offset in (("l", 0.0), ("r", 0.5)):
        local = np.mod(phase + offset, 1.0)
        swing[side] = hip(local)
        for t in range(frames):
            a = amplitude[t]
            set_leg(
                track_body[t],
                side,
                hip=2 + a * (hip(local[t]) - 2) + 1.5,
                knee=3 + a * (knee(local[t]) - 3),
                ankle=a * ankle(local[t]) + 1.5,
                abduct=3.0,
            )
    for t in range(frames):
        a = amplitude[t]
        set_arms_rest(
            track_body[t], swing_l=a * 0.6 * swing["r"][t], swing_r=a * 0.6 * swing["l"][t], elbow=14 + a * 8
        )
        twist = a * 4.0 * np.sin(2 * np.pi * phase[t])
        track_body[t, pose_index("spine2")] = rotvec(x=2.0, y=-twist)
    pitch = 3.0 * amplitude
    yaw = turn * minimum_jerk(times / times[-1])
    postures = np.where(amplitude > 0.5, "walking", "standing").tolist()
    return actor.solve(Track(track_body, pitch, yaw, [("feet", "feet", 0.0)] * frames, postures),
                       {"feet": 0.0}).motion()


def sit_down(params: MotionParams = MotionParams()) -> Motion:
    """Stand, lower onto a seat of ``seat_height`` behind the body with the feet planted, sit still."""
    actor = _Actor.of(params)
    seat = seated_for_height(actor.body, actor.regions, params.seat_height)
    keys = [standing(), standing(), lowering(seat), replace(seat, support="feet"), seat, seat]
    take = actor.perform(keys, [0.4, 0.7, 0.6, 0.25, 0.85], {"feet": 0.0, "seat": params.seat_height})
    take.keep_on_contact("sitting", actor.regions.seat, params.seat_height, otherwise="crouching")
    return take.motion()


def stand_up(params: MotionParams = MotionParams()) -> Motion:
    """Sit still on a seat of ``seat_height``, lean forward over the planted feet and rise to standing."""
    actor = _Actor.of(params)
    seat = seated_for_height(actor.body, actor.regions, params.seat_height)
    keys = [seat, seat, replace(seat, support="feet"), lowering(seat), standing(), standing()]
    take = actor.perform(keys, [0.6, 0.25, 0.6, 0.7, 0.5], {"feet": 0.0, "seat": params.seat_height})
    take.keep_on_contact("sitting", actor.regions.seat, params.seat_height, otherwise="crouching")
    return take.motion()


def lie_back(params: MotionParams = MotionParams()) -> Motion:
    """Sit on a bed edge, lie back onto the back while swinging the legs up, end supine on the bed."""
    actor = _Actor.of(params)
    seat = seated_for_height(actor.body, actor.regions, params.bed_height)
    keys = [seat, seat, reclining(), legs_up(), supine(), supine()]
    # Scoot in from the edge (backwards in the sitting body's frame) so the lying body ends on the bed.
    scoot = Drift(-BED_SCOOT, span=(-0.5, 1.3))
    heights = {"seat": params.bed_height, "lying": params.bed_height}
    return actor.perform(keys, [0.5, 0.9, 0.7, 0.6, 0.5], heights, scoot).motion()


def get_up(params: MotionParams = MotionParams()) -> Motion:
    """Lie supine on a bed of ``bed_height``, swing the legs down to sit on its edge, then stand up."""
    actor = _Actor.of(params)
    seat = seated_for_height(actor.body, actor.regions, params.bed_height)
    keys = [supine(), supine(), legs_up(), reclining(), seat, seat,
            replace(seat, support="feet"), lowering(seat), standing(), standing()]
    # The reverse of lie_back's scoot: from the middle of the bed forward to its edge while sitting up.
    scoot = Drift(BED_SCOOT, span=(-0.3, 1.5), phases=(0, 5))
    heights = {"feet": 0.0, "seat": params.bed_height, "lying": params.bed_height}
    return actor.perform(keys, [0.5, 0.6, 0.7, 0.9, 0.4, 0.25, 0.6, 0.7, 0.4], heights, scoot).motion()


def reach(params: MotionParams = MotionParams()) -> Motion:
    """Stand, lean forward and rest both palms on a table top of ``table_height``, hold, stand back up."""
    actor = _Actor.of(params)
    lean = leaning_for_height(actor.body, actor.regions, params.table_height)
    # The hands rise close to the body, reach out above the top, come down onto it, and leave it the same way:
    # a hand swung straight from hanging onto a counter would sweep through its edge from below.
    hover = leaning_for_height(actor.body, actor.regions, params.table_height + REACH_HOVER)
    keys = [standing(), standing(), hands_raised(), hover, lean, lean, hover, hands_raised(), standing(), standing()]
    take = actor.perform(keys, [0.4, 0.5, 0.5, 0.3, 0.8, 0.3, 0.5, 0.5, 0.3], {"feet": 0.0})
    take.keep_on_contact("reaching", actor.regions.hands, params.table_height, otherwise="standing",
                         tolerance=0.015)
    return take.motion()


def crouch(params: MotionParams = MotionParams()) -> Motion:
    """Squat down deep as if to pick something off the floor, stay low, rise again."""
    actor = _Actor.of(params)
    low = squat(pitch=40.0, hip=115.0, knee=125.0, arms=45.0)
    keys = [standing(), standing(), squat(25.0, 70.0, 70.0), low, low, standing(), standing()]
    return actor.perform(keys, [0.4, 0.5, 0.5, 0.8, 0.8, 0.4], {"feet": 0.0}).motion()


def jump(params: MotionParams = MotionParams(), height: float = 0.22) -> Motion:
    """Counter-movement vertical jump: dip, extend with the arms thrown up, fly ``height`` metres, land."""
    actor = _Actor.of(params)
    dip = squat(pitch=30.0, hip=75.0, knee=85.0, arms=-30.0)
    extended = standing()
    set_arms_rest(extended.body, swing_l=150, swing_r=150, elbow=10)
    for side in "lr":
        set_leg(extended.body, side, hip=2.0, knee=2.0, ankle=-30.0, abduct=3.0)
    landing = squat(pitch=20.0, hip=50.0, knee=60.0, arms=40.0)
    keys = [standing(), standing(), dip, extended, extended, landing, standing(), standing()]
    flight = float(np.sqrt(8.0 * height / 9.81))
    # Ballistic: the flight time follows from the height, not from the duration scale or the timing jitter.
    take = actor.perform(keys, [0.4, 0.5, 0.25, flight, 0.3, 0.5, 0.4], {"feet": 0.0}, fixed=(3,))
    frames, s = take.phase(3)
    take.trans[frames, 2] += (4.0 * height * s * (1.0 - s)).astype(np.float32)
    take.postures[frames] = ["airborne"] * len(s)
    return take.motion()


def idle(params: MotionParams = MotionParams()) -> Motion:
    """Stand in place shifting the weight, looking around and moving the arms a little."""
    actor = _Actor.of(params)
    rng = actor.rng
    keys = []
    for _ in range(5):
        key = standing(pitch=rng.uniform(-2.0, 4.0), knee=rng.uniform(2.0, 10.0))
        set_arms_rest(key.body, swing_l=rng.uniform(-10, 30), swing_r=rng.uniform(-10, 30), elbow=rng.uniform(10, 50))
        set_head(key.body, nod=rng.uniform(-10, 15), turn=rng.uniform(-35, 35))
        keys.append(replace(key, yaw=rng.uniform(-10.0, 10.0)))
    return actor.perform(keys, [0.8, 0.7, 0.9, 0.6], {"feet": 0.0}).motion()


def sit_high(params: MotionParams = MotionParams(), tuck: float = 20.0) -> Motion:
    """Perch on a high seat of ``seat_height`` (a bar stool) from standing: thighs level on the seat, shins
    hanging, then the feet drawn back by ``tuck`` degrees onto a footrest, and stay seated."""
    actor = _Actor.of(params)
    dangling = replace(seated(shin_tilt=0.0), support="seat")
    on_footrest = replace(seated(shin_tilt=-tuck), support="seat")
    keys = [standing(), standing(), dangling, on_footrest, on_footrest]
    # Perched, the body shifts back onto the seat, so that it stood clear of the seat's edge before.
    shift = Drift(-PERCH_SHIFT, span=(0.0, 2.0), phases=(2, None))
    take = actor.perform(keys, [0.4, 0.8, 0.6, 1.2], {"feet": 0.0, "seat": params.seat_height}, shift)
    # A small hop up onto the seat: the thighs pass over its front edge instead of through it.
    frames, s = take.phase(1)
    take.trans[frames, 2] += (PERCH_HOP * np.sin(np.pi * s)).astype(np.float32)
    take.keep_on_contact("sitting", actor.regions.seat, params.seat_height, otherwise="standing")
    take.keep_on_contact("standing", actor.regions.feet, 0.0, otherwise="airborne")
    return take.motion()


def sit_still(params: MotionParams = MotionParams(), seconds: float = 5.0) -> Motion:
    """Seated from the first frame to the last with the feet on the floor, shifting a little: looking around,
    moving the arms, leaning (as a seated mocap take)."""
    actor = _Actor.of(params)
    rng = actor.rng
    base = seated_for_height(actor.body, actor.regions, params.seat_height)
    keys = []
    for _ in range(6):
        body = base.body.copy()
        set_arms_rest(body, swing_l=rng.uniform(10, 45), swing_r=rng.uniform(10, 45), elbow=rng.uniform(30, 70))
        set_spine(body, flex=rng.uniform(0.0, 12.0))
        set_head(body, nod=rng.uniform(-10, 15), turn=rng.uniform(-35, 35))
        keys.append(replace(base, body=body))
    return actor.perform(keys, [seconds / 5] * 5, {"seat": params.seat_height}).motion()


def lie_still(params: MotionParams = MotionParams(), seconds: float = 4.0) -> Motion:
    """Lying on the back on a bed of ``bed_height`` from the first frame to the last, moving a little."""
    actor = _Actor.of(params)
    rng = actor.rng
    keys = []
    for _ in range(5):
        key = supine()
        set_arms_rest(key.body, swing_l=rng.uniform(-5, 30), swing_r=rng.uniform(-5, 30), elbow=rng.uniform(5, 40))
        set_head(key.body, nod=rng.uniform(0, 20), turn=rng.uniform(-30, 30))
        keys.append(key)
    return actor.perform(keys, [seconds / 4] * 4, {"lying": params.bed_height}).motion()


def sequence(first: Motion, second: Motion) -> Motion:
    """Two motions of one body played one after the other, the second shifted to start where the first ends."""
    shift = first.trans[-1] - second.trans[0]
    shift[2] = 0.0  # each root solve already put its support on its surface
    return replace(
        first, poses=np.concatenate((first.poses, second.poses[1:])),
        trans=np.concatenate((first.trans, second.trans[1:] + shift)),
        postures=first.postures + second.postures[1:],
    )


def walk_then_sit(params: MotionParams = MotionParams(), turn: float = 20.0) -> Motion:
    """Walk a few steps with a ``turn`` (degrees), then sit down on a seat behind the body."""
    walked = walk(params, steps=3.0, turn=turn)
    return sequence(walked, sit_down(replace(params, heading=params.heading + np.radians(turn))))


def sit_then_stand(params: MotionParams = MotionParams()) -> Motion:
    """Sit down on a seat, stay a moment and stand up again."""
    return sequence(sit_down(params), stand_up(params))


def walk_then_reach(params: MotionParams = MotionParams(), turn: float = 20.0) -> Motion:
    """Walk to a table and lean on it with both palms."""
    walked = walk(params, steps=3.0, turn=turn)
    return sequence(walked, reach(replace(params, heading=params.heading + np.radians(turn))))


def sit_stand_walk(params: MotionParams = MotionParams(), steps: float = 4.0) -> Motion:
    """Sit down on a seat, stand up again and walk away from it, straight ahead."""
    return sequence(sit_then_stand(params), walk(params, steps=steps, turn=0.0))


MOTIONS: dict[str, Callable[..., Motion]] = {
    "walk": walk,
    "sit_down": sit_down,
    "lie_back": lie_back,
    "reach": reach,
    "stand_up": stand_up,
    "get_up": get_up,
    "crouch": crouch,
    "jump": jump,
    "idle": idle,
    "walk_then_sit": walk_then_sit,
    "sit_then_stand": sit_then_stand,
    "walk_then_reach": walk_then_reach,
    "sit_high": sit_high,
    "sit_still": sit_still,
    "lie_still": lie_still,
    "sit_stand_walk": sit_stand_walk,
}
