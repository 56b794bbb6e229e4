"""Procedural SMPL-X motions (AMASS layout, z up) for demo clips and training corpora.

A motion is a list of phases between key poses eased with minimum jerk; the root translation is then
solved so the supporting body region rests on its surface (soles on the floor, buttocks on a seat)
and a planted foot does not slide (the lowest sole vertex of the stance foot is held in place).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from paak.body.model import MannequinBody
from paak.body.parts import PART_INDEX, label_parts
from paak.io.clips import save_clip_npz

# Indices into the 21-joint SMPL-X body pose (pelvis excluded).
L_HIP, R_HIP, SPINE1, L_KNEE, R_KNEE, SPINE2, L_ANKLE, R_ANKLE, SPINE3 = range(9)
NECK, L_COLLAR, R_COLLAR, HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = range(11, 21)
REACH_HOVER = 0.08  # metres above the table top the palms pass on their way onto it and off it
PERCH_SHIFT = 0.15  # metres the body shifts back onto a high seat once perched
PERCH_HOP = 0.1  # metres the body rises while it perches, over the seat's edge
# SMPL-X's rest frame is y up facing +z; AMASS data is z up: a +90 degree turn about x gets there.
Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True)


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

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the motion as an AMASS-layout .npz (atomically), its postures as the extra key ``postures``."""
        save_clip_npz(path, self.poses, self.trans, self.betas, self.fps, self.gender,
                      extra={"postures": np.asarray(self.postures, dtype=str)} if self.postures else None)


@dataclass(frozen=True)
class Key:
    """A key pose: body joint rotations [21, 3] (axis-angle), pelvis pitch and heading offset in degrees."""

    body: np.ndarray
    pitch: float = 0.0
    yaw: float = 0.0
    support: str = "feet"
    posture: str = "standing"  # what the pose is, for the authored truth: a key's frames take the nearer key's


@dataclass
class Track:
    """Per-frame body rotations, pelvis pitch/yaw, support and authored posture, before the root is solved.

    ``support[t]`` is (region before, region after, cross-fade weight) so a change of support eases in.
    """

    body: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    support: list[tuple[str, str, float]] = field(default_factory=list)
    posture: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------------------------
# Key-pose library. Angles in degrees, in SMPL-X's rest frame: x is the body's left, y up, z forward.


def rotvec(x: float = 0.0, y: float = 0.0, z: float = 0.0, order: str = "xyz") -> np.ndarray:
    """Axis-angle of extrinsic Euler angles in degrees about x, y and z, applied in ``order``."""
    angles = {"x": x, "y": y, "z": z}
    return Rotation.from_euler(order, [angles[axis] for axis in order], degrees=True).as_rotvec()


def neutral() -> np.ndarray:
    """Body pose [21, 3] standing with arms relaxed at the sides."""
    body = np.zeros((21, 3))
    body[L_SHOULDER] = rotvec(z=-72)
    body[R_SHOULDER] = rotvec(z=72)
    body[L_ELBOW] = rotvec(y=-12)
    body[R_ELBOW] = rotvec(y=12)
    return body


def set_leg(body: np.ndarray, side: str, hip: float, knee: float, ankle: float, abduct: float = 0.0) -> None:
    """Hip flexion (thigh forward), knee flexion and ankle dorsiflexion (toes up), degrees."""
    hip_index, knee_index, ankle_index = (L_HIP, L_KNEE, L_ANKLE) if side == "l" else (R_HIP, R_KNEE, R_ANKLE)
    sign = 1.0 if side == "l" else -1.0
    body[hip_index] = rotvec(x=-hip, z=sign * abduct, order="zyx")
    body[knee_index] = rotvec(x=knee)
    body[ankle_index] = rotvec(x=-ankle)


def set_legs_flat(body: np.ndarray, hip: float, knee: float, pitch: float, abduct: float = 4.0) -> None:
    """Both legs with each foot in its rest orientation (flat, forward) for a pelvis pitched by ``pitch``."""
    for side in "lr":
        set_leg(body, side, hip, knee, ankle=0.0, abduct=abduct)
        hip_index, knee_index, ankle_index = (
            (L_HIP, L_KNEE, L_ANKLE) if side == "l" else (R_HIP, R_KNEE, R_ANKLE)
        )
        chain = (
            Rotation.from_euler("x", pitch, degrees=True)
            * Rotation.from_rotvec(body[hip_index])
            * Rotation.from_rotvec(body[knee_index])
        )
        body[ankle_index] = chain.inv().as_rotvec()


def set_spine(body: np.ndarray, flex: float, head: float = 0.0) -> None:
    """Forward flexion spread over the three spine joints; ``head`` nods the head on the neck."""
    for joint in (SPINE1, SPINE2, SPINE3):
        body[joint] = rotvec(x=flex / 3)
    body[NECK] = rotvec(x=head * 0.5)
    body[HEAD] = rotvec(x=head * 0.5)


def set_arm_forward(body: np.ndarray, side: str, down: float, lean: float, elbow: float = 6.0) -> None:
    """Arm raised forward and tilted ``down``; the wrist turns the hand level, palm down, under ``lean``."""
    sign = 1.0 if side == "l" else -1.0
    shoulder, elbow_index, wrist = (
        (L_SHOULDER, L_ELBOW, L_WRIST) if side == "l" else (R_SHOULDER, R_ELBOW, R_WRIST)
    )
    forward = Rotation.from_euler("y", -sign * 82, degrees=True)
    upper = Rotation.from_euler("x", down, degrees=True) * forward
    bend = Rotation.from_euler("y", -sign * elbow, degrees=True)
    level = Rotation.from_euler("x", -lean, degrees=True) * forward
    body[shoulder] = upper.as_rotvec()
    body[elbow_index] = bend.as_rotvec()
    body[wrist] = ((upper * bend).inv() * level).as_rotvec()


def set_arms_rest(body: np.ndarray, swing_l: float = 0.0, swing_r: float = 0.0, elbow: float = 12.0) -> None:
    """Arms hanging at the sides, swung forward by the given degrees, elbows slightly bent."""
    for side, swing, bend in (("l", swing_l, elbow), ("r", swing_r, elbow)):
        sign = 1.0 if side == "l" else -1.0
        shoulder, elbow_index = (L_SHOULDER, L_ELBOW) if side == "l" else (R_SHOULDER, R_ELBOW)
        hang = Rotation.from_euler("z", -sign * 72, degrees=True)
        body[shoulder] = (Rotation.from_euler("x", -swing, degrees=True) * hang).as_rotvec()
        body[elbow_index] = rotvec(y=-sign * bend)


def standing(pitch: float = 0.0, knee: float = 3.0) -> Key:
    """Upright stance, feet flat, arms relaxed."""
    body = np.zeros((21, 3))
    set_arms_rest(body)
    set_legs_flat(body, hip=pitch + knee / 2, knee=knee, pitch=pitch)
    return Key(body, pitch=pitch)


def seated(
    shin_tilt: float,
    thigh_drop: float = 0.0,
    lean: float = -4.0,
    knee_spread: float = 8.0,
    left_drop: float = 0.0,
) -> Key:
    """Sitting upright with thighs ``thigh_drop`` below horizontal and shins tilted forward, feet flat.

    ``left_drop`` lowers the left thigh further: the mannequin's hips are not level, so one foot would hover.
    """
    body = np.zeros((21, 3))
    set_arms_rest(body, swing_l=25, swing_r=25, elbow=45)
    right = body.copy()
    for pose, drop in ((body, thigh_drop + left_drop), (right, thigh_drop)):
        set_legs_flat(pose, hip=90 - drop + lean, knee=90 - drop - shin_tilt, pitch=lean, abduct=knee_spread)
    body[[R_HIP, R_KNEE, R_ANKLE]] = right[[R_HIP, R_KNEE, R_ANKLE]]
    set_spine(body, flex=4.0)
    return Key(body, pitch=lean, support="feet", posture="sitting")


# ----------------------------------------------------------------------------------------------
# Timing, easing and the root solve.


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk easing of a phase in [0, 1] (zero velocity and acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def blend_rotations(first: np.ndarray, second: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Slerp between rotation vectors [..., 3] with weights broadcast over the leading axes."""
    r0 = Rotation.from_rotvec(first.reshape(-1, 3))
    r1 = Rotation.from_rotvec(second.reshape(-1, 3))
    delta = (r0.inv() * r1).as_rotvec().reshape(first.shape)
    step = Rotation.from_rotvec((delta * weight[..., None]).reshape(-1, 3))
    return (r0 * step).as_rotvec().reshape(first.shape)


def key_track(keys: list[Key], durations: list[float], fps: float) -> Track:
    """Frames from key poses joined by minimum-jerk phases of the given durations (seconds)."""
    bodies, pitches, yaws, supports, postures = [], [], [], [], []
    for first, second, duration in zip(keys[:-1], keys[1:], durations, strict=True):
        count = max(int(round(duration * fps)), 1)
        weight = minimum_jerk(np.arange(count) / count)
        bodies.append(
            blend_rotations(
                np.broadcast_to(first.body, (count, 21, 3)).copy(),
                np.broadcast_to(second.body, (count, 21, 3)).copy(),
                np.repeat(weight[:, None], 21, axis=1),
            )
        )
        pitches.append(first.pitch + (second.pitch - first.pitch) * weight)
        yaws.append(first.yaw + (second.yaw - first.yaw) * weight)
        supports += [(first.support, second.support, float(w)) for w in weight]
        postures += [first.posture if w < 0.5 else second.posture for w in weight]
    bodies.append(keys[-1].body[None])
    pitches.append([keys[-1].pitch])
    yaws.append([keys[-1].yaw])
    supports.append((keys[-1].support, keys[-1].support, 0.0))
    postures.append(keys[-1].posture)
    return Track(np.concatenate(bodies), np.concatenate(pitches), np.concatenate(yaws), supports, postures)


def jittered(durations: list[float], params: MotionParams, rng: np.random.Generator) -> list[float]:
    """Phase durations scaled by the duration scale and a random timing jitter."""
    factors = 1.0 + params.jitter * rng.uniform(-1.0, 1.0, len(durations))
    return [
        duration * params.duration_scale * factor for duration, factor in zip(durations, factors, strict=True)
    ]


def root_orientation(pitch: np.ndarray, yaw: np.ndarray, heading: float) -> np.ndarray:
    """AMASS root_orient [T, 3]: heading yaw about world z, z-up turn, then the pelvis pitch."""
    # Heading 0 faces +x: the body faces -y after the z-up turn, so a quarter turn is added.
    turn = Rotation.from_euler("z", (np.degrees(heading) + 90 + np.asarray(yaw))[:, None], degrees=True)
    tilt = Rotation.from_euler("x", np.asarray(pitch)[:, None], degrees=True)
    return (turn * Y_UP_TO_Z_UP * tilt).as_rotvec()


class Regions:
    """Vertex subsets the root solve and tests use: soles, buttocks, the seated back and thighs."""

    def __init__(self, body: MannequinBody) -> None:
        rest = body.bind_vertices
        joints = body.rest_joints()
        parts = label_parts(rest, joints)
        self.parts = parts
        up = rest[:, 1]
        feet = {side: np.flatnonzero(parts == PART_INDEX[f"foot_{side}"]) for side in "lr"}
        self.soles = {side: index[up[index] < up[index].min() + 0.012] for side, index in feet.items()}
        pelvis = joints[0]
        behind = (parts == PART_INDEX["pelvis"]) & (rest[:, 2] < pelvis[2]) & (up < pelvis[1])
        self.buttocks = np.flatnonzero(behind)
        # The buttocks rest on the seat; the wooden thighs' undersides sink up to ~3 cm, as into a cushion.
        self.seat = self.buttocks
        lying_parts = [PART_INDEX[name] for name in ("pelvis", "thigh_l", "thigh_r", "torso", "head")]
        self.lying = np.flatnonzero(np.isin(parts, lying_parts))


def solve_root(
    body: MannequinBody,
    regions: Regions,
    track: Track,
    heights: dict[str, float],
    params: MotionParams,
    drift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """AMASS poses [T, 165] and trans [T, 3] with the support region on its surface and no foot slip."""
    frames = len(track.body)
    poses = np.zeros((frames, 165))
    poses[:, :3] = root_orientation(track.pitch, track.yaw, params.heading)
    poses[:, 3:66] = track.body.reshape(frames, 63)
    poses[:, 75:] = body.hand_mean.reshape(1, 90)
    transforms = body.transforms(poses, np.zeros((frames, 3)))
    soles = np.concatenate((regions.soles["l"], regions.soles["r"]))
    sole_points = body.vertices(transforms, soles)
    support_sets = {"feet": soles, "seat": regions.seat, "lying": regions.lying}
    used = {name for step in track.support for name in step[:2]}
    points = {name: body.vertices(transforms, support_sets[name]) for name in used}
    trans = np.zeros((frames, 3))
    pelvis = transforms[:, 0, :3, 3]
    for t in range(frames):
        before, after, weight = track.support[t]
        lift = [heights[name] - points[name][t, :, 2].min() for name in (before, after)]
        trans[t, 2] = (1 - weight) * lift[0] + weight * lift[1]
        support = before if weight < 0.5 else after
        if t == 0:
            continue
        if support == "feet":
            # Roll without slip: the sole vertex touching the floor now keeps last frame's position.
            contact = int(np.argmin(sole_points[t, :, 2]))
            step = sole_points[t - 1, contact, :2] - sole_points[t, contact, :2]
        else:
            step = pelvis[t - 1, :2] - pelvis[t, :2]
        trans[t, :2] = trans[t - 1, :2] + step
    if drift is not None:
        trans[:, :2] += drift
    trans[:, :2] += np.asarray(params.start) - trans[0, :2] - pelvis[0, :2]
    return poses.astype(np.float32), trans.astype(np.float32)


def seat_contact_height(body: MannequinBody, regions: Regions, key: Key) -> float:
    """Height of the lowest seat-region vertex when the key pose stands with its soles on z = 0."""
    track = Track(key.body[None], np.array([key.pitch]), np.array([key.yaw]), [("feet", "feet", 0.0)])
    poses, trans = solve_root(body, regions, track, {"feet": 0.0}, MotionParams())
    transforms = body.transforms(poses, trans)
    return float(body.vertices(transforms, regions.seat)[0, :, 2].min())


def seated_for_height(body: MannequinBody, regions: Regions, height: float) -> Key:
    """The seated key whose buttocks rest at ``height`` with the feet flat on the floor (bisection)."""

    def key(u: float, left_drop: float = 0.0) -> Key:
        # u < 0 drops the thighs (higher seats), u > 0 tilts the shins forward (lower seats).
        return seated(shin_tilt=max(u, 0.0) * 50.0, thigh_drop=max(-u, 0.0) * 35.0, left_drop=left_drop)

    low, high = -1.0, 1.0
    for _ in range(18):
        middle = 0.5 * (low + high)
        if seat_contact_height(body, regions, key(middle)) > height:
            low = middle
        else:
            high = middle
    u = 0.5 * (low + high)
    low, high = -8.0, 8.0
    for _ in range(12):
        middle = 0.5 * (low + high)
        left, right = sole_heights(body, regions, key(u, middle))
        if left > right:
            low = middle
        else:
            high = middle
    return replace(key(u, 0.5 * (low + high)), support="seat")


def sole_heights(body: MannequinBody, regions: Regions, key: Key) -> tuple[float, float]:
    """Lowest left and right sole heights of a key pose with the root at the origin."""
    track = Track(key.body[None], np.array([key.pitch]), np.array([key.yaw]), [("feet", "feet", 0.0)])
    poses, _ = solve_root(body, regions, track, {"feet": 0.0}, MotionParams())
    transforms = body.transforms(poses, np.zeros((1, 3)))
    left, right = (body.vertices(transforms, regions.soles[side])[0, :, 2].min() for side in "lr")
    return float(left), float(right)


# ----------------------------------------------------------------------------------------------
# Motions.


def _setup(params: MotionParams) -> tuple[MannequinBody, Regions, np.random.Generator]:
    body = MannequinBody(np.asarray(params.betas, np.float32))
    return body, Regions(body), np.random.default_rng(params.seed)


def _touching(body: MannequinBody, region: np.ndarray, poses: np.ndarray, trans: np.ndarray, height: float,
              tolerance: float = 0.02) -> np.ndarray:
    """[T] whether the region's lowest vertex is within ``tolerance`` of a surface at ``height``."""
    return body.vertices(body.transforms(poses, trans), region)[..., 2].min(axis=1) <= height + tolerance


def _contact_postures(postures: list[str], touching: np.ndarray, posture: str, otherwise: str) -> list[str]:
    """The authored postures with ``posture`` kept only where its support is touched (``otherwise`` elsewhere):
    the truth of a contact posture is the contact, not the half-way point of the key transition into it."""
    return [otherwise if name == posture and not touch else name for name, touch in zip(postures, touching,
                                                                                            strict=True)]


def _motion(poses: np.ndarray, trans: np.ndarray, params: MotionParams, postures: list[str]) -> Motion:
    return Motion(poses=poses, trans=trans, betas=np.asarray(params.betas, np.float32), fps=params.fps,
                  postures=tuple(postures))


def sit_down(params: MotionParams = MotionParams()) -> Motion:
    """Stand, lower onto a seat of ``seat_height`` behind the body with the feet planted, sit still."""
    body, regions, rng = _setup(params)
    seat = seated_for_height(body, regions, params.seat_height)
    lowering = _lowering_key(seat)
    keys = [standing(), standing(), lowering, replace(seat, support="feet"), seat, seat]
    durations = jittered([0.4, 0.7, 0.6, 0.25, 0.85], params, rng)
    track = key_track(keys, durations, params.fps)
    heights = {"feet": 0.0, "seat": params.seat_height}
    poses, trans = solve_root(body, regions, track, heights, params)
    seated = _touching(body, regions.seat, poses, trans, params.seat_height)
    return _motion(poses, trans, params, _contact_postures(track.posture, seated, "sitting", "crouching"))


def _lowering_key(seat: Key) -> Key:
    """Half-way down: hips back and the torso leaning forward over the feet for balance."""
    body = seat.body.copy()
    lean = 28.0
    set_legs_flat(body, hip=60 + lean, knee=70, pitch=lean)
    set_spine(body, flex=10.0, head=-10.0)
    set_arms_rest(body, swing_l=35, swing_r=35, elbow=30)
    return Key(body, pitch=lean, posture="crouching")


def lie_back(params: MotionParams = MotionParams()) -> Motion:
    """Sit on a bed edge, lie back onto the back while swinging the legs up, end supine on the bed."""
    body, regions, rng = _setup(params)
    seat = seated_for_height(body, regions, params.bed_height)
    keys = [seat, seat, _reclining_key(), _legs_up_key(), _supine_key(), _supine_key()]
    durations = jittered([0.5, 0.9, 0.7, 0.6, 0.5], params, rng)
    track = key_track(keys, durations, params.fps)
    heights = {"seat": params.bed_height, "lying": params.bed_height}
    # Scoot in from the edge (backwards in the sitting body's frame) so the lying body ends on the bed.
    heading = params.heading
    backward = -np.array([np.cos(heading), np.sin(heading)])
    progress = minimum_jerk(np.linspace(-0.5, 1.3, len(track.body)))
    drift = 0.35 * progress[:, None] * backward[None]
    return _motion(*solve_root(body, regions, track, heights, params, drift), params, track.posture)


def _reclining_key() -> Key:
    """Torso half-way back, thighs still on the bed, shins hanging, beginning to turn."""
    body = np.zeros((21, 3))
    set_arms_rest(body, swing_l=10, swing_r=10, elbow=25)
    for side in "lr":
        set_leg(body, side, hip=50, knee=80, ankle=-10, abduct=6)
    set_spine(body, flex=8.0, head=15.0)
    return Key(body, pitch=-45, yaw=20, support="seat", posture="sitting")


def _legs_up_key() -> Key:
    """Nearly lying, knees drawn up so the feet clear the bed's edge as the legs swing round onto it."""
    body = np.zeros((21, 3))
    set_arms_rest(body, swing_l=5, swing_r=5, elbow=20)
    for side in "lr":
        set_leg(body, side, hip=80, knee=100, ankle=-15, abduct=4)
    set_spine(body, flex=4.0, head=15.0)
    return Key(body, pitch=-80, yaw=65, support="lying", posture="lying")


def _supine_key() -> Key:
    """Lying on the back, legs straight along the bed, arms at the sides."""
    body = np.zeros((21, 3))
    set_arms_rest(body, elbow=10)
    for side in "lr":
        set_leg(body, side, hip=2, knee=4, ankle=-20, abduct=3)
    set_spine(body, flex=0.0, head=8.0)
    return Key(body, pitch=-90, yaw=90, support="lying", posture="lying")


def reach(params: MotionParams = MotionParams()) -> Motion:
    """Stand, lean forward and rest both palms on a table top of ``table_height``, hold, stand back up."""
    body, regions, rng = _setup(params)
    lean = _leaning_key(body, regions, params.table_height)
    # The hands rise close to the body, reach out above the top, come down onto it, and leave it the same way:
    # a hand swung straight from hanging onto a counter would sweep through its edge from below.
    hover = _leaning_key(body, regions, params.table_height + REACH_HOVER)
    raised = _hands_raised_key()
    keys = [standing(), standing(), raised, hover, lean, lean, hover, raised, standing(), standing()]
    durations = jittered([0.4, 0.5, 0.5, 0.3, 0.8, 0.3, 0.5, 0.5, 0.3], params, rng)
    track = key_track(keys, durations, params.fps)
    poses, trans = solve_root(body, regions, track, {"feet": 0.0}, params)
    hands = np.flatnonzero(np.isin(regions.parts, [PART_INDEX["hand_l"], PART_INDEX["hand_r"]]))
    resting = _touching(body, hands, poses, trans, params.table_height, tolerance=0.015)
    return _motion(poses, trans, params, _contact_postures(track.posture, resting, "reaching", "standing"))


def _hands_raised_key() -> Key:
    """Standing with the hands raised in front of the chest, elbows bent: on the way to and from a reach."""
    body = np.zeros((21, 3))
    set_legs_flat(body, hip=1.5, knee=3.0, pitch=0.0)
    for side in "lr":
        set_arm_forward(body, side, down=40.0, lean=0.0, elbow=90.0)
    return Key(body)


def palm_height(body: MannequinBody, regions: Regions, key: Key) -> float:
    """Height of the lowest hand vertex when the key pose stands on z = 0."""
    track = Track(key.body[None], np.array([key.pitch]), np.array([key.yaw]), [("feet", "feet", 0.0)])
    poses, trans = solve_root(body, regions, track, {"feet": 0.0}, MotionParams())
    hands = np.flatnonzero(np.isin(regions.parts, [PART_INDEX["hand_l"], PART_INDEX["hand_r"]]))
    return float(body.vertices(body.transforms(poses, trans), hands)[0, :, 2].min())


def _leaning_key(body: MannequinBody, regions: Regions, table_height: float) -> Key:
    """Torso leaning forward from the hips with both arms reaching down so the palms meet the table."""
    pitch, flex = 25.0, 15.0

    def key(down: float) -> Key:
        pose = np.zeros((21, 3))
        set_legs_flat(pose, hip=pitch + 4, knee=8, pitch=pitch)
        set_spine(pose, flex=flex, head=-20.0)
        for side in "lr":
            set_arm_forward(pose, side, down=down, lean=pitch + flex)
        return Key(pose, pitch=pitch, posture="reaching")

    low, high = -30.0, 50.0
    for _ in range(16):
        middle = 0.5 * (low + high)
        if palm_height(body, regions, key(middle)) > table_height:
            low = middle
        else:
            high = middle
    return key(0.5 * (low + high))


# Sagittal gait curves (degrees) over one cycle starting at the left heel strike.
_GAIT_PHASE = np.array([0.0, 0.12, 0.3, 0.5, 0.62, 0.75, 0.88, 1.0])
_GAIT_HIP = np.array([24.0, 20.0, 6.0, -10.0, -4.0, 18.0, 27.0, 24.0])
_GAIT_KNEE = np.array([4.0, 16.0, 6.0, 8.0, 42.0, 64.0, 24.0, 4.0])
_GAIT_ANKLE = np.array([0.0, -6.0, 6.0, 8.0, -12.0, 8.0, 6.0, 0.0])


def _gait_curve(values: np.ndarray) -> CubicSpline:
    return CubicSpline(_GAIT_PHASE, values, bc_type="periodic")


def walk(params: MotionParams = MotionParams(), steps: float = 4.0, turn: float = 20.0) -> Motion:
    """A few steps from standing to standing with arm swing and a gentle ``turn`` (degrees) of heading."""
    body, regions, rng = _setup(params)
    period = 1.05 * params.duration_scale * (1.0 + params.jitter * rng.uniform(-1.0, 1.0))
    frames = int(round((steps / 2 + 0.6) * period * params.fps))
    times = np.arange(frames) / params.fps
    ramp_time = 0.35 * period
    amplitude = minimum_jerk(times / ramp_time) * minimum_jerk((times[-1] - times) / ramp_time)
    phase = np.mod(times / period, 1.0)
    hip, knee, ankle = (_gait_curve(values) for values in (_GAIT_HIP, _GAIT_KNEE, _GAIT_ANKLE))
    stand = standing().body
    track_body = np.broadcast_to(stand, (frames, 21, 3)).copy()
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
        track_body[t, SPINE2] = rotvec(x=2.0, y=-twist)
    pitch = 3.0 * amplitude
    yaw = turn * minimum_jerk(times / times[-1])
    postures = np.where(amplitude > 0.5, "walking", "standing").tolist()
    track = Track(track_body, pitch, yaw, [("feet", "feet", 0.0)] * frames, postures)
    return _motion(*solve_root(body, regions, track, {"feet": 0.0}, params), params, track.posture)


def stand_up(params: MotionParams = MotionParams()) -> Motion:
    """Sit still on a seat of ``seat_height``, lean forward over the planted feet and rise to standing."""
    body, regions, rng = _setup(params)
    seat = seated_for_height(body, regions, params.seat_height)
    keys = [seat, seat, replace(seat, support="feet"), _lowering_key(seat), standing(), standing()]
    durations = jittered([0.6, 0.25, 0.6, 0.7, 0.5], params, rng)
    track = key_track(keys, durations, params.fps)
    heights = {"feet": 0.0, "seat": params.seat_height}
    poses, trans = solve_root(body, regions, track, heights, params)
    seated = _touching(body, regions.seat, poses, trans, params.seat_height)
    return _motion(poses, trans, params, _contact_postures(track.posture, seated, "sitting", "crouching"))


def get_up(params: MotionParams = MotionParams()) -> Motion:
    """Lie supine on a bed of ``bed_height``, swing the legs down to sit on its edge, then stand up."""
    body, regions, rng = _setup(params)
    seat = seated_for_height(body, regions, params.bed_height)
    keys = [_supine_key(), _supine_key(), _legs_up_key(), _reclining_key(), seat, seat,
            replace(seat, support="feet"), _lowering_key(seat), standing(), standing()]
    durations = jittered([0.5, 0.6, 0.7, 0.9, 0.4, 0.25, 0.6, 0.7, 0.4], params, rng)
    track = key_track(keys, durations, params.fps)
    heights = {"feet": 0.0, "seat": params.bed_height, "lying": params.bed_height}
    # The reverse of lie_back's scoot: from the middle of the bed forward to its edge while sitting up.
    on_bed = sum(max(int(round(d * params.fps)), 1) for d in durations[:5])
    progress = np.ones(len(track.body))
    progress[:on_bed] = minimum_jerk(np.linspace(-0.3, 1.5, on_bed))
    forward = np.array([np.cos(params.heading), np.sin(params.heading)])
    drift = 0.35 * progress[:, None] * forward[None]
    return _motion(*solve_root(body, regions, track, heights, params, drift), params, track.posture)


def _squat_key(pitch: float, hip: float, knee: float, arms: float = 20.0) -> Key:
    """Knees bent with the feet flat, the torso pitched forward by ``pitch`` and the arms swung by ``arms``."""
    body = np.zeros((21, 3))
    set_legs_flat(body, hip=hip, knee=knee, pitch=pitch)
    set_spine(body, flex=8.0, head=-8.0)
    set_arms_rest(body, swing_l=arms, swing_r=arms, elbow=25)
    return Key(body, pitch=pitch, posture="crouching")


def crouch(params: MotionParams = MotionParams()) -> Motion:
    """Squat down deep as if to pick something off the floor, stay low, rise again."""
    body, regions, rng = _setup(params)
    low = _squat_key(pitch=40.0, hip=115.0, knee=125.0, arms=45.0)
    keys = [standing(), standing(), _squat_key(25.0, 70.0, 70.0), low, low, standing(), standing()]
    durations = jittered([0.4, 0.5, 0.5, 0.8, 0.8, 0.4], params, rng)
    track = key_track(keys, durations, params.fps)
    return _motion(*solve_root(body, regions, track, {"feet": 0.0}, params), params, track.posture)


def jump(params: MotionParams = MotionParams(), height: float = 0.22) -> Motion:
    """Counter-movement vertical jump: dip, extend with the arms thrown up, fly ``height`` metres, land."""
    body, regions, rng = _setup(params)
    dip = _squat_key(pitch=30.0, hip=75.0, knee=85.0, arms=-30.0)
    extended = standing()
    set_arms_rest(extended.body, swing_l=150, swing_r=150, elbow=10)
    for side in "lr":
        set_leg(extended.body, side, hip=2.0, knee=2.0, ankle=-30.0, abduct=3.0)
    landing = _squat_key(pitch=20.0, hip=50.0, knee=60.0, arms=40.0)
    keys = [standing(), standing(), dip, extended, extended, landing, standing(), standing()]
    flight = float(np.sqrt(8.0 * height / 9.81))
    durations = jittered([0.4, 0.5, 0.25, 0.0, 0.3, 0.5, 0.4], params, rng)
    durations[3] = flight  # ballistic: the flight time follows from the height, not from the timing jitter
    track = key_track(keys, durations, params.fps)
    poses, trans = solve_root(body, regions, track, {"feet": 0.0}, params)
    counts = [max(int(round(d * params.fps)), 1) for d in durations]
    takeoff = sum(counts[:3])
    s = np.arange(counts[3]) / counts[3]
    trans[takeoff : takeoff + counts[3], 2] += (4.0 * height * s * (1.0 - s)).astype(np.float32)
    postures = list(track.posture)
    postures[takeoff : takeoff + counts[3]] = ["airborne"] * counts[3]
    return _motion(poses, trans, params, postures)


def idle(params: MotionParams = MotionParams()) -> Motion:
    """Stand in place shifting the weight, looking around and moving the arms a little."""
    body, regions, rng = _setup(params)
    keys = []
    for _ in range(5):
        key = standing(pitch=rng.uniform(-2.0, 4.0), knee=rng.uniform(2.0, 10.0))
        set_arms_rest(key.body, swing_l=rng.uniform(-10, 30), swing_r=rng.uniform(-10, 30), elbow=rng.uniform(10, 50))
        key.body[HEAD] = rotvec(x=rng.uniform(-10, 15), y=rng.uniform(-35, 35))
        keys.append(replace(key, yaw=rng.uniform(-10.0, 10.0)))
    durations = jittered([0.8, 0.7, 0.9, 0.6], params, rng)
    track = key_track(keys, durations, params.fps)
    return _motion(*solve_root(body, regions, track, {"feet": 0.0}, params), params, track.posture)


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


def sit_high(params: MotionParams = MotionParams(), tuck: float = 20.0) -> Motion:
    """Perch on a high seat of ``seat_height`` (a bar stool) from standing: thighs level on the seat, shins
    hanging, then the feet drawn back by ``tuck`` degrees onto a footrest, and stay seated."""
    body, regions, rng = _setup(params)
    dangling = replace(seated(shin_tilt=0.0), support="seat")
    on_footrest = replace(seated(shin_tilt=-tuck), support="seat")
    keys = [standing(), standing(), dangling, on_footrest, on_footrest]
    durations = jittered([0.4, 0.8, 0.6, 1.2], params, rng)
    track = key_track(keys, durations, params.fps)
    heights = {"feet": 0.0, "seat": params.seat_height}
    # Perched, the body shifts back onto the seat, so that it stood clear of the seat's edge before.
    counts = [max(int(round(d * params.fps)), 1) for d in durations]
    progress = np.zeros(len(track.body))
    progress[sum(counts[:2]):] = minimum_jerk(np.linspace(0.0, 1.0, len(track.body) - sum(counts[:2])) * 2.0)
    backward = -np.array([np.cos(params.heading), np.sin(params.heading)])
    poses, trans = solve_root(body, regions, track, heights, params, PERCH_SHIFT * progress[:, None] * backward)
    # A small hop up onto the seat: the thighs pass over its front edge instead of through it.
    perch = np.arange(counts[0], counts[0] + counts[1])
    trans[perch, 2] += (PERCH_HOP * np.sin(np.pi * (perch - counts[0]) / counts[1])).astype(np.float32)
    perched = _touching(body, regions.seat, poses, trans, params.seat_height)
    soles = np.concatenate((regions.soles["l"], regions.soles["r"]))
    grounded = _touching(body, soles, poses, trans, 0.0)
    postures = _contact_postures(track.posture, perched, "sitting", "standing")
    return _motion(poses, trans, params, _contact_postures(postures, grounded, "standing", "airborne"))


def sit_still(params: MotionParams = MotionParams(), seconds: float = 5.0) -> Motion:
    """Seated from the first frame to the last with the feet on the floor, shifting a little: looking around,
    moving the arms, leaning (as a seated mocap take)."""
    body, regions, rng = _setup(params)
    base = seated_for_height(body, regions, params.seat_height)
    keys = []
    for _ in range(6):
        key = base.body.copy()
        set_arms_rest(key, swing_l=rng.uniform(10, 45), swing_r=rng.uniform(10, 45), elbow=rng.uniform(30, 70))
        set_spine(key, flex=rng.uniform(0.0, 12.0))
        key[HEAD] = rotvec(x=rng.uniform(-10, 15), y=rng.uniform(-35, 35))
        keys.append(replace(base, body=key))
    durations = jittered([seconds / 5] * 5, params, rng)
    track = key_track(keys, durations, params.fps)
    return _motion(*solve_root(body, regions, track, {"seat": params.seat_height}, params), params, track.posture)


def lie_still(params: MotionParams = MotionParams(), seconds: float = 4.0) -> Motion:
    """Lying on the back on a bed of ``bed_height`` from the first frame to the last, moving a little."""
    body, regions, rng = _setup(params)
    keys = []
    for _ in range(5):
        key = _supine_key()
        set_arms_rest(key.body, swing_l=rng.uniform(-5, 30), swing_r=rng.uniform(-5, 30), elbow=rng.uniform(5, 40))
        key.body[HEAD] = rotvec(x=rng.uniform(0, 20), y=rng.uniform(-30, 30))
        keys.append(key)
    durations = jittered([seconds / 4] * 4, params, rng)
    track = key_track(keys, durations, params.fps)
    return _motion(*solve_root(body, regions, track, {"lying": params.bed_height}, params), params, track.posture)


def sit_stand_walk(params: MotionParams = MotionParams(), steps: float = 4.0) -> Motion:
    """Sit down on a seat, stand up again and walk away from it, straight ahead."""
    return sequence(sit_then_stand(params), walk(params, steps=steps, turn=0.0))


MOTIONS: dict[str, Callable[[MotionParams], Motion]] = {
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
