"""Posture per frame: what bears the body's weight, read from the skeleton and the mesh, at any furniture height.

Physical features of each frame (scale-free where a body size matters, metres where furniture heights do:
pelvis and feet above the floor, the centre of mass over the soles or behind them, the thighs' and torso's
tilt, speeds, where the hands are and whether they are still) go through a small random forest trained on
generated clips whose posture is authored per frame (``paak.posture_training``, ``paak/resources/postures/``),
then a short temporal smoothing. A seat carries a body whose centre of mass is behind its feet, or whose
feet do not reach the floor while it stays still; the feet carry a crouch; nothing carries a jump.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from paak.body.parts import PART_INDEX
from paak.joints import JOINT
from paak.resources import resource

POSTURES: tuple[str, ...] = ("standing", "walking", "sitting", "lying", "crouching", "reaching", "airborne")
POSTURE_INDEX = {name: index for index, name in enumerate(POSTURES)}

MODEL_PATH = resource("postures", "posture_forest.npz")
SOLE_BAND = 0.03  # metres above a frame's lowest foot vertex that still touch what the foot stands on
FOOT_STILL_SPEED = 0.15  # metres per second: a planted foot
PLANTED_NEAR_ZERO = 0.1  # metres: planted feet this close to the clip's z = 0 rest on its floor
ZERO_FLOOR_SLACK = 0.03  # the clip's z = 0 is its floor if no vertex goes further below it
BALANCED_MARGIN = 0.05  # metres the centre of mass may lie outside the soles' box and still be carried by them
MIN_BALANCED_FRAMES = 5
LEVEL_BAND = 0.02  # metres: sole heights this close are one level (mocap noise, a rolling foot)
LEVEL_SHARE = 0.1  # of the balanced frames a level needs to be the floor
SMOOTHING_S = 0.2  # window of the moving average of the forest's class probabilities
AIRBORNE_GAP = 0.05  # metres: a posture carried by the feet needs a foot this close to the floor
FEET_BORNE = ("standing", "walking", "crouching", "reaching")

FEATURE_NAMES: tuple[str, ...] = (
    "pelvis_height", "pelvis_over_ankles", "head_height", "lowest_vertex", "feet_low", "feet_high",
    "torso_tilt", "thigh_tilt", "shin_tilt", "knee_angle", "com_ahead_of_soles", "com_outside_soles",
    "pelvis_speed", "pelvis_vertical_speed", "pelvis_vertical_acceleration", "feet_speed",
    "hand_ahead", "hand_height_m", "hand_speed", "arm_extension", "hands_level",
)


@dataclass(frozen=True)
class PostureEstimate:
    """Posture per frame and the clip floor it was read against."""

    posture: np.ndarray  # [T] int, index into POSTURES
    probabilities: np.ndarray  # [T, len(POSTURES)] smoothed class probabilities
    floor: float  # z of the clip's floor (clip coordinates)


def _angle_from_vertical(vectors: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1).clip(1e-9)
    return np.degrees(np.arccos(np.clip(vectors[..., 2] / norms, -1.0, 1.0)))


def _derivative(values: np.ndarray, fps: float) -> np.ndarray:
    """Central differences along the first axis (zeros for a single frame)."""
    if len(values) < 2:
        return np.zeros_like(values)
    return np.gradient(values, axis=0) * fps


def heading(joints: np.ndarray) -> np.ndarray:
    """Unit forward direction [T, 2] of the body: right-to-left hips crossed with up."""
    across = joints[:, JOINT["left_hip"]] - joints[:, JOINT["right_hip"]]
    forward = np.stack([across[:, 1], -across[:, 0]], axis=-1)
    return forward / np.linalg.norm(forward, axis=-1, keepdims=True).clip(1e-9)


def leg_length(joints: np.ndarray) -> float:
    """Median hip-knee-ankle length of the left leg over the clip (metres)."""
    hip, knee, ankle = (joints[:, JOINT[name]] for name in ("left_hip", "left_knee", "left_ankle"))
    return float(np.median(np.linalg.norm(hip - knee, axis=-1) + np.linalg.norm(knee - ankle, axis=-1)))


def _feet(vertices: np.ndarray, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the lowest vertex height [T, 2] of each foot, and the foot vertex mask [N]."""
    masks = [parts == PART_INDEX["foot_l"], parts == PART_INDEX["foot_r"]]
    lowest = np.stack([vertices[:, mask, 2].min(axis=1) for mask in masks], axis=1)
    return lowest, masks[0] | masks[1]


def _soles(vertices: np.ndarray, feet: np.ndarray, forward: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame the soles' box in the heading frame: low [T, 2], high [T, 2] (along, across), and the
    soles' mask [T, F] over the foot vertices (those within SOLE_BAND of the frame's lowest foot vertex)."""
    foot = vertices[:, feet]
    sole = foot[..., 2] <= foot[..., 2].min(axis=1, keepdims=True) + SOLE_BAND
    side = np.stack([-forward[:, 1], forward[:, 0]], axis=-1)
    along = np.einsum("tfk,tk->tf", foot[..., :2], forward)
    across = np.einsum("tfk,tk->tf", foot[..., :2], side)
    low = np.stack([np.where(sole, along, np.inf).min(axis=1), np.where(sole, across, np.inf).min(axis=1)], axis=1)
    high = np.stack([np.where(sole, along, -np.inf).max(axis=1), np.where(sole, across, -np.inf).max(axis=1)], axis=1)
    return low, high, sole


def _centre_of_mass(vertices: np.ndarray) -> np.ndarray:
    """[T, 3] mean of the vertices: the centre of mass of a body of even density and surface sampling."""
    return vertices.mean(axis=1)


def _com_to_soles(com: np.ndarray, low: np.ndarray, high: np.ndarray,
                  forward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offset of the centre of mass ahead of the soles' centre along the heading [T] and its distance
    outside the soles' box [T] (0 inside), metres."""
    side = np.stack([-forward[:, 1], forward[:, 0]], axis=-1)
    point = np.stack([np.sum(com[:, :2] * forward, axis=1), np.sum(com[:, :2] * side, axis=1)], axis=1)
    ahead = point[:, 0] - 0.5 * (low[:, 0] + high[:, 0])
    outside = np.linalg.norm(np.maximum(np.maximum(low - point, point - high), 0.0), axis=1)
    return ahead, outside


def clip_floor(vertices: np.ndarray, joints: np.ndarray, parts: np.ndarray, fps: float) -> float:
    """The clip's floor height (clip z), from what the feet do.

    Frames where the soles carry the centre of mass give it (the lowest level their lowest soles rest at). A clip
    that never stands on its feet (seated or lying from the first frame) has its floor where still feet
    rest near z = 0, else at z = 0 when nothing goes below it (AMASS and mocap takes are recorded on a
    z = 0 floor), else where still feet rest, else under the lowest vertex."""
    lowest_feet, feet = _feet(vertices, parts)
    forward = heading(joints)
    low, high, _ = _soles(vertices, feet, forward)
    _, outside = _com_to_soles(_centre_of_mass(vertices), low, high, forward)
    lowest_foot = lowest_feet.min(axis=1)
    balanced = outside <= BALANCED_MARGIN
    if balanced.sum() >= min(MIN_BALANCED_FRAMES, len(balanced)):
        return _lowest_level(lowest_foot[balanced])
    speed = np.linalg.norm(_derivative(joints[:, [JOINT["left_ankle"], JOINT["right_ankle"]]], fps), axis=-1)
    planted = (speed < FOOT_STILL_SPEED).all(axis=1)
    resting = float(np.median(lowest_foot[planted])) if planted.any() else None
    if resting is not None and abs(resting) <= PLANTED_NEAR_ZERO:
        return resting
    if vertices[..., 2].min() >= -ZERO_FLOOR_SLACK:
        return 0.0
    return resting if resting is not None else float(vertices[..., 2].min())


def _lowest_level(heights: np.ndarray) -> float:
    """The lowest height many values rest at: the median of the lowest LEVEL_BAND-wide window holding at least
    LEVEL_SHARE of them (feet tucked on a footrest over the soles are a level too, but a higher one)."""
    values = np.sort(heights)
    count = max(int(np.ceil(LEVEL_SHARE * len(values))), min(MIN_BALANCED_FRAMES, len(values)))
    ends = np.searchsorted(values, values + LEVEL_BAND, side="right")
    first = int(np.argmax(ends - np.arange(len(values)) >= count))
    return float(np.median(values[first:ends[first]]))


def posture_features(vertices: np.ndarray, joints: np.ndarray, parts: np.ndarray, fps: float,
                     floor: float) -> np.ndarray:
    """Features [T, len(FEATURE_NAMES)] of each frame (vertices [T, N, 3], joints [T, 22, 3], parts [N])."""
    legs = leg_length(joints)
    j = {name: joints[:, JOINT[name]] for name in JOINT}
    pelvis = j["pelvis"]
    forward = heading(joints)
    lowest_feet, feet = _feet(vertices, parts)
    low, high, _ = _soles(vertices, feet, forward)
    ahead, outside = _com_to_soles(_centre_of_mass(vertices), low, high, forward)
    thighs = np.stack([j["left_knee"] - j["left_hip"], j["right_knee"] - j["right_hip"]], axis=1)
    shins = np.stack([j["left_ankle"] - j["left_knee"], j["right_ankle"] - j["right_knee"]], axis=1)
    knee = np.degrees(np.arccos(np.clip(
        np.sum(-thighs * shins, axis=-1)
        / (np.linalg.norm(thighs, axis=-1) * np.linalg.norm(shins, axis=-1)).clip(1e-9), -1.0, 1.0)))
    velocity = _derivative(pelvis, fps)
    ankles = np.stack([j["left_ankle"], j["right_ankle"]], axis=1)
    feet_speed = np.linalg.norm(_derivative(ankles, fps), axis=-1).min(axis=1)

    per_hand: dict[str, list[np.ndarray]] = {"height": [], "reach": [], "speed": [], "extension": []}
    for which in ("left", "right"):
        wrist, elbow, shoulder = j[f"{which}_wrist"], j[f"{which}_elbow"], j[f"{which}_shoulder"]
        arm = np.median(np.linalg.norm(elbow - shoulder, axis=-1) + np.linalg.norm(wrist - elbow, axis=-1))
        per_hand["height"].append(wrist[:, 2] - floor)
        per_hand["reach"].append(np.sum((wrist[:, :2] - pelvis[:, :2]) * forward, axis=-1))
        per_hand["speed"].append(np.linalg.norm(_derivative(wrist, fps), axis=-1))
        per_hand["extension"].append(np.linalg.norm(wrist - shoulder, axis=-1) / max(arm, 1e-9))
    hands, reach, hand_speed, extension = (np.stack(per_hand[key], axis=1)
                                           for key in ("height", "reach", "speed", "extension"))
    front = reach.argmax(axis=1)
    rows = np.arange(len(joints))
    columns = [
        (pelvis[:, 2] - floor) / legs,
        (pelvis[:, 2] - ankles[..., 2].mean(axis=1)) / legs,
        (j["head"][:, 2] - floor) / legs,
        (vertices[..., 2].min(axis=1) - floor) / legs,
        (lowest_feet.min(axis=1) - floor) / legs,
        (lowest_feet.max(axis=1) - floor) / legs,
        _angle_from_vertical(j["neck"] - pelvis),
        _angle_from_vertical(-thighs).mean(axis=1),
        _angle_from_vertical(-shins).mean(axis=1),
        knee.mean(axis=1),
        ahead / legs,
        outside / legs,
        np.linalg.norm(velocity[:, :2], axis=1) / legs,
        velocity[:, 2] / legs,
        _derivative(velocity[:, 2], fps) / 9.81,
        feet_speed / legs,
        reach[rows, front] / legs,
        hands[rows, front],
        hand_speed[rows, front],
        extension[rows, front],
        np.abs(hands[:, 0] - hands[:, 1]),
    ]
    return np.stack(columns, axis=1).astype(np.float32)


@dataclass(frozen=True)
class Forest:
    """A trained random forest as flat arrays (nodes of all trees padded to one length)."""

    feature: np.ndarray  # [K, N] int, -1 at leaves
    threshold: np.ndarray  # [K, N] float
    left: np.ndarray  # [K, N] int child index
    right: np.ndarray  # [K, N] int
    value: np.ndarray  # [K, N, C] class probabilities at each node
    depth: int
    feature_names: tuple[str, ...]

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """Mean class probabilities [T, C] of the trees for features [T, F]."""
        trees = np.arange(len(self.feature))[:, None]
        node = np.zeros((len(self.feature), len(features)), np.int64)
        rows = np.arange(len(features))[None, :]
        for _ in range(self.depth):
            index = self.feature[trees, node]
            leaf = index < 0
            goes_left = features[rows, np.maximum(index, 0)] <= self.threshold[trees, node]
            node = np.where(leaf, node, np.where(goes_left, self.left[trees, node], self.right[trees, node]))
        return self.value[trees, node].mean(axis=0)

    def save(self, path: str | Path) -> None:
        """Write the forest as an .npz."""
        np.savez_compressed(path, feature=self.feature, threshold=self.threshold, left=self.left, right=self.right,
                            value=self.value, depth=self.depth, feature_names=np.asarray(self.feature_names))


@cache
def load_forest(path: str | Path = MODEL_PATH) -> Forest:
    """The shipped posture forest (read once per process)."""
    with np.load(path) as data:
        forest = Forest(data["feature"], data["threshold"], data["left"], data["right"], data["value"],
                        int(data["depth"]), tuple(str(name) for name in data["feature_names"]))
    if forest.feature_names != FEATURE_NAMES:
        raise RuntimeError(f"{path}: trained on other features; retrain it (scripts/train_postures.py)")
    return forest


def smooth(probabilities: np.ndarray, fps: float) -> np.ndarray:
    """Moving average [T, C] over SMOOTHING_S, shrinking at the clip's ends."""
    half = max(int(round(SMOOTHING_S * fps / 2)), 0)
    if half == 0 or len(probabilities) < 2:
        return probabilities
    cumulative = np.concatenate([np.zeros((1, probabilities.shape[1])), np.cumsum(probabilities, axis=0)])
    index = np.arange(len(probabilities))
    start, stop = np.maximum(index - half, 0), np.minimum(index + half + 1, len(probabilities))
    return (cumulative[stop] - cumulative[start]) / (stop - start)[:, None]


def estimate_postures(vertices: np.ndarray, joints: np.ndarray, parts: np.ndarray, fps: float,
                      forest: Forest | None = None) -> PostureEstimate:
    """Posture of every frame (vertices [T, N, 3] clip coordinates z up, joints [T, 22, 3], parts [N])."""
    floor = clip_floor(vertices, joints, parts, fps)
    features = posture_features(vertices, joints, parts, fps, floor)
    probabilities = smooth((forest or load_forest()).probabilities(features), fps)
    posture = probabilities.argmax(axis=1)
    # The feet cannot carry a body whose feet are off the floor: what the forest reads as standing there is a
    # body in the air (a jump's apex, a clip lifted off its floor).
    lifted = features[:, FEATURE_NAMES.index("feet_low")] * leg_length(joints) > AIRBORNE_GAP
    posture[lifted & np.isin(posture, [POSTURE_INDEX[name] for name in FEET_BORNE])] = POSTURE_INDEX["airborne"]
    return PostureEstimate(posture, probabilities, floor)
