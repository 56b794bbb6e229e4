"""From key poses to AMASS frames: minimum-jerk tracks, the root solve onto support surfaces and the key fits.

The root solve puts the supporting body region on its surface (soles on the floor, buttocks on a seat,
the back on a bed) and keeps a planted foot from sliding (the lowest sole vertex of the stance foot is held
in place). The fits bisect one parameter of a key until a body region meets a height.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from paak.body.model import MannequinBody
from paak.body.parts import PART_INDEX, label_parts
from paak.rotations import slerp
from paak.synth.poses import Key, leaning, seated

# SMPL-X's rest frame is y up facing +z; AMASS data is z up: a +90 degree turn about x gets there.
Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True)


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


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk easing of a phase in [0, 1] (zero velocity and acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def phase_frames(duration: float, fps: float) -> int:
    """Frames of a phase of ``duration`` seconds (at least one)."""
    return max(int(round(duration * fps)), 1)


def key_track(keys: list[Key], durations: list[float], fps: float) -> Track:
    """Frames from key poses joined by minimum-jerk phases of the given durations (seconds)."""
    bodies, pitches, yaws, supports, postures = [], [], [], [], []
    for first, second, duration in zip(keys[:-1], keys[1:], durations, strict=True):
        count = phase_frames(duration, fps)
        weight = minimum_jerk(np.arange(count) / count)
        bodies.append(slerp(first.body, second.body, weight[:, None]))
        pitches.append(first.pitch + (second.pitch - first.pitch) * weight)
        yaws.append(first.yaw + (second.yaw - first.yaw) * weight)
        supports += [(first.support, second.support, float(w)) for w in weight]
        postures += [first.posture if w < 0.5 else second.posture for w in weight]
    bodies.append(keys[-1].body[None])
    pitches.append(np.array([keys[-1].pitch]))
    yaws.append(np.array([keys[-1].yaw]))
    supports.append((keys[-1].support, keys[-1].support, 0.0))
    postures.append(keys[-1].posture)
    return Track(np.concatenate(bodies), np.concatenate(pitches), np.concatenate(yaws), supports, postures)


def jittered(
    durations: list[float], scale: float, jitter: float, rng: np.random.Generator, fixed: tuple[int, ...] = ()
) -> list[float]:
    """Phase durations scaled by ``scale`` and a random timing ``jitter``, except the ``fixed`` phases (physical
    times such as a flight) which keep their duration but still draw their jitter (so the others do not change)."""
    factors = 1.0 + jitter * rng.uniform(-1.0, 1.0, len(durations))
    return [
        duration if phase in fixed else duration * scale * factor
        for phase, (duration, factor) in enumerate(zip(durations, factors, strict=True))
    ]


def root_orientation(pitch: np.ndarray, yaw: np.ndarray, heading: float) -> np.ndarray:
    """AMASS root_orient [T, 3]: heading yaw about world z, z-up turn, then the pelvis pitch."""
    # Heading 0 faces +x: the body faces -y after the z-up turn, so a quarter turn is added.
    turn = Rotation.from_euler("z", (np.degrees(heading) + 90 + np.asarray(yaw))[:, None], degrees=True)
    tilt = Rotation.from_euler("x", np.asarray(pitch)[:, None], degrees=True)
    return (turn * Y_UP_TO_Z_UP * tilt).as_rotvec()


class Regions:
    """Vertex subsets the root solve, the fits and tests use: soles, buttocks, seat, lying back, hands."""

    def __init__(self, body: MannequinBody) -> None:
        rest = body.bind_vertices
        joints = body.rest_joints()
        parts = label_parts(rest, joints)
        self.parts = parts
        up = rest[:, 1]
        feet = {side: np.flatnonzero(parts == PART_INDEX[f"foot_{side}"]) for side in "lr"}
        self.soles = {side: index[up[index] < up[index].min() + 0.012] for side, index in feet.items()}
        self.feet = np.concatenate((self.soles["l"], self.soles["r"]))
        pelvis = joints[0]
        behind = (parts == PART_INDEX["pelvis"]) & (rest[:, 2] < pelvis[2]) & (up < pelvis[1])
        self.buttocks = np.flatnonzero(behind)
        # The buttocks rest on the seat; the wooden thighs' undersides sink up to ~3 cm, as into a cushion.
        self.seat = self.buttocks
        lying_parts = [PART_INDEX[name] for name in ("pelvis", "thigh_l", "thigh_r", "torso", "head")]
        self.lying = np.flatnonzero(np.isin(parts, lying_parts))
        self.hands = np.flatnonzero(np.isin(parts, [PART_INDEX["hand_l"], PART_INDEX["hand_r"]]))


def solve_root(
    body: MannequinBody,
    regions: Regions,
    track: Track,
    heights: dict[str, float],
    heading: float = 0.0,
    start: tuple[float, float] = (0.0, 0.0),
    drift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """AMASS poses [T, 165] and trans [T, 3] with the support region on its surface and no foot slip; the
    pelvis starts at ``start`` and ``drift`` [T, 2] slides the root on top of the solve."""
    frames = len(track.body)
    poses = np.zeros((frames, 165))
    poses[:, :3] = root_orientation(track.pitch, track.yaw, heading)
    poses[:, 3:66] = track.body.reshape(frames, 63)
    poses[:, 75:] = body.hand_mean.reshape(1, 90)
    transforms = body.transforms(poses, np.zeros((frames, 3)))
    sole_points = body.vertices(transforms, regions.feet)
    support_sets = {"feet": regions.feet, "seat": regions.seat, "lying": regions.lying}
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
    trans[:, :2] += np.asarray(start) - trans[0, :2] - pelvis[0, :2]
    return poses.astype(np.float32), trans.astype(np.float32)


def lowest_when_standing(body: MannequinBody, regions: Regions, key: Key, *vertex_sets: np.ndarray) -> list[float]:
    """Height of the lowest vertex of each vertex set when the key pose stands with its soles on z = 0."""
    track = Track(key.body[None], np.array([key.pitch]), np.array([key.yaw]), [("feet", "feet", 0.0)])
    poses, trans = solve_root(body, regions, track, {"feet": 0.0})
    transforms = body.transforms(poses, trans)
    return [float(body.vertices(transforms, vertices)[0, :, 2].min()) for vertices in vertex_sets]


def bisect(above: Callable[[float], bool], low: float, high: float, steps: int) -> float:
    """The middle of [low, high] after ``steps`` halvings, keeping the upper half wherever ``above`` holds."""
    for _ in range(steps):
        middle = 0.5 * (low + high)
        if above(middle):
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def seated_for_height(body: MannequinBody, regions: Regions, height: float) -> Key:
    """The seated key whose buttocks rest at ``height`` with both feet flat on the floor (bisection)."""

    def key(u: float, left_drop: float = 0.0) -> Key:
        # u < 0 drops the thighs (higher seats), u > 0 tilts the shins forward (lower seats).
        return seated(shin_tilt=max(u, 0.0) * 50.0, thigh_drop=max(-u, 0.0) * 35.0, left_drop=left_drop)

    def seat_above(u: float) -> bool:
        return lowest_when_standing(body, regions, key(u), regions.seat)[0] > height

    u = bisect(seat_above, -1.0, 1.0, 18)

    def left_foot_above(left_drop: float) -> bool:
        left, right = lowest_when_standing(body, regions, key(u, left_drop), regions.soles["l"], regions.soles["r"])
        return left > right

    return replace(key(u, bisect(left_foot_above, -8.0, 8.0, 12)), support="seat")


def leaning_for_height(body: MannequinBody, regions: Regions, table_height: float) -> Key:
    """The leaning key whose palms meet a table top at ``table_height`` (bisection of the arms' tilt)."""

    def palms_above(down: float) -> bool:
        return lowest_when_standing(body, regions, leaning(down), regions.hands)[0] > table_height

    return leaning(bisect(palms_above, -30.0, 50.0, 16))
