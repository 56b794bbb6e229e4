"""Per-frame interaction estimate, the POSA substitute of design 4.1.

POSA's weights cannot ship, so contact and class come from the body's own geometry: a posture per
frame from the skeleton, then, for that posture, the body parts that carry the weight (soles, buttocks
and backs of thighs, back and legs, palms) and, among them, the vertices that lie on the support
surface (the lowest few centimetres of that part group). Body-centric and scene-agnostic, as POSA is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.body import BodySequence
from paak.body.parts import PART_NAMES
from paak.classes import CLASS_INDEX, NUM_CLASSES, VOID

POSTURES: tuple[str, ...] = ("standing", "walking", "sitting", "lying", "crouching", "reaching", "airborne")
POSTURE_INDEX = {name: index for index, name in enumerate(POSTURES)}

# Class distributions of a contact, by what touches (a seat may be a chair, a sofa, a stool, a bed...).
FLOOR_DISTRIBUTION = {"floor": 0.95, "stairs": 0.05}
SEAT_DISTRIBUTION = {"chair": 0.32, "sofa": 0.28, "seating": 0.14, "stool": 0.1, "bed": 0.1, "cushion": 0.06}
LIE_DISTRIBUTION = {"bed": 0.6, "sofa": 0.25, "seating": 0.1, "cushion": 0.05}
HAND_DISTRIBUTION = {"table": 0.6, "counter": 0.15, "cabinet": 0.1, "chest_of_drawers": 0.05, "furniture": 0.1}

# Skeleton joints (SMPL-X body order).
PELVIS, L_HIP, R_HIP, L_KNEE, R_KNEE, L_ANKLE, R_ANKLE = 0, 1, 2, 4, 5, 7, 8
L_FOOT, R_FOOT, NECK, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = 10, 11, 12, 16, 17, 18, 19, 20, 21

# Thresholds in metres, metres per second and degrees; chosen on the demo and corpus clips.
SOLE_BAND = 0.025  # a sole vertex this close to the clip's floor is on it
SUPPORT_BAND = 0.04  # a seated or lying vertex this close to its part group's lowest point bears weight
PALM_BAND = 0.02
AIRBORNE_GAP = 0.05
WALK_SPEED = 0.35
VERTICAL_SPEED = 0.3
HAND_REST_SPEED = 0.35
HAND_TABLE_HEIGHT = (0.55, 1.15)  # above the clip floor
HAND_REACH = 0.3  # wrist ahead of the pelvis along the heading
CROUCH_BALANCE = 0.22  # pelvis within this of the feet, horizontally: balanced over them
TABLE_CLEARANCE = 0.15
ARM_EXTENSION = 0.7  # shoulder-to-wrist over arm length: a hand on a table ahead has the arm nearly straight
HAND_HOLD_S = 0.3


@dataclass(frozen=True)
class Interactions:
    """Per frame and per downsampled vertex: contact probability and class distribution."""

    posture: np.ndarray  # [T] int, index into POSTURES
    contact: np.ndarray  # [T, M] float32 in [0, 1]
    class_probs: np.ndarray  # [T, M, NUM_CLASSES] float32; zero rows where there is no contact
    floor_height: float  # the clip's own floor level (z of the soles when standing)

    @property
    def class_labels(self) -> np.ndarray:
        """[T, M] class index where contact > 0.5, else void."""
        labels = self.class_probs.argmax(axis=-1)
        return np.where(self.contact > 0.5, labels, VOID)

    @property
    def posture_names(self) -> list[str]:
        return [POSTURES[index] for index in self.posture]


def _distribution(weights: dict[str, float]) -> np.ndarray:
    vector = np.zeros(NUM_CLASSES, np.float32)
    for name, weight in weights.items():
        vector[CLASS_INDEX[name]] = weight
    return vector / vector.sum()


def _part_mask(parts: np.ndarray, *prefixes: str) -> np.ndarray:
    wanted = [index for index, name in enumerate(PART_NAMES) if name.startswith(prefixes)]
    return np.isin(parts, wanted)


def _angle_from_vertical(vectors: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1).clip(1e-9)
    return np.degrees(np.arccos(np.clip(vectors[..., 2] / norms, -1.0, 1.0)))


def _speed(points: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed [T] of a point trajectory [T, 3] by central differences."""
    if len(points) < 2:
        return np.zeros(len(points))
    return np.linalg.norm(np.gradient(points[:, :2], axis=0), axis=-1) * fps


def _band(height_above: np.ndarray, band: float) -> np.ndarray:
    """Soft membership of a support band: 1 up to half a band above the surface, 0 from 1.5 bands."""
    return np.clip(1.5 - height_above / band, 0.0, 1.0)


def classify_postures(joints: np.ndarray, lowest: np.ndarray, floor: float, fps: float) -> np.ndarray:
    """Posture index per frame from the skeleton [T, 22, 3] and the lowest body point per frame."""
    pelvis = joints[:, PELVIS]
    leg_length = np.median(
        np.linalg.norm(joints[:, L_HIP] - joints[:, L_KNEE], axis=-1)
        + np.linalg.norm(joints[:, L_KNEE] - joints[:, L_ANKLE], axis=-1)
    )
    pelvis_height = (pelvis[:, 2] - floor) / leg_length
    torso_tilt = _angle_from_vertical(joints[:, NECK] - pelvis)
    thighs = np.stack([joints[:, L_KNEE] - joints[:, L_HIP], joints[:, R_KNEE] - joints[:, R_HIP]], axis=1)
    thigh_tilt = _angle_from_vertical(-thighs).mean(axis=1)  # 0 hanging straight down, 90 horizontal
    shins = np.stack([joints[:, L_ANKLE] - joints[:, L_KNEE], joints[:, R_ANKLE] - joints[:, R_KNEE]], axis=1)
    knee_angle = np.degrees(
        np.arccos(
            np.clip(
                np.sum(-thighs * shins, axis=-1)
                / (np.linalg.norm(thighs, axis=-1) * np.linalg.norm(shins, axis=-1)).clip(1e-9),
                -1.0,
                1.0,
            )
        )
    ).mean(axis=1)  # interior angle: 180 straight, small when deeply bent

    posture = np.full(len(joints), POSTURE_INDEX["standing"])
    # Moving sideways while sitting down or getting up is not walking, nor is a hand held still then.
    level = np.abs(np.gradient(pelvis[:, 2]) * fps) < VERTICAL_SPEED if len(pelvis) > 1 else np.ones(1, bool)
    walking = (_speed(pelvis, fps) > WALK_SPEED) & level
    posture[walking] = POSTURE_INDEX["walking"]
    reaching = _hands_resting(joints, floor, fps).any(axis=1) & ~walking & level
    posture[reaching] = POSTURE_INDEX["reaching"]
    # Thighs forward and knees bent, up to a bar stool. A crouch keeps the pelvis over the feet; a seat
    # carries a pelvis that is well behind them.
    bent = (thigh_tilt > 40.0) & (pelvis_height < 1.1) & (knee_angle < 150.0)
    feet = joints[:, [L_ANKLE, R_ANKLE, L_FOOT, R_FOOT], :2].mean(axis=1)
    over_feet = np.linalg.norm(pelvis[:, :2] - feet, axis=-1) < CROUCH_BALANCE
    crouching = bent & over_feet & (pelvis_height < 0.9)
    posture[bent & ~crouching] = POSTURE_INDEX["sitting"]
    posture[crouching] = POSTURE_INDEX["crouching"]
    lying = (torso_tilt > 55.0) & (pelvis_height < 0.8)
    posture[lying] = POSTURE_INDEX["lying"]
    supported = np.isin(posture, [POSTURE_INDEX["sitting"], POSTURE_INDEX["lying"]])
    # Feet off the floor with the pelvis low is a transition onto a support (legs swinging up onto a bed).
    extended = pelvis_height > 0.75
    posture[(lowest - floor > AIRBORNE_GAP) & ~supported & extended] = POSTURE_INDEX["airborne"]
    return posture


def _hands_resting(joints: np.ndarray, floor: float, fps: float) -> np.ndarray:
    """[T, 2] whether each hand rests ahead of the body at table height and nearly still."""
    pelvis = joints[:, PELVIS]
    across = joints[:, L_HIP] - joints[:, R_HIP]
    heading = np.stack([across[:, 1], -across[:, 0]], axis=-1)  # (right-to-left hips) x up = forward
    heading /= np.linalg.norm(heading, axis=-1, keepdims=True).clip(1e-9)
    resting = []
    for shoulder, elbow, wrist in ((L_SHOULDER, L_ELBOW, L_WRIST), (R_SHOULDER, R_ELBOW, R_WRIST)):
        hand = joints[:, wrist]
        arm_length = np.median(np.linalg.norm(joints[:, elbow] - joints[:, shoulder], axis=-1)
                               + np.linalg.norm(hand - joints[:, elbow], axis=-1))
        extended = np.linalg.norm(hand - joints[:, shoulder], axis=-1) > ARM_EXTENSION * arm_length
        height = hand[:, 2] - floor
        ahead = np.sum((hand[:, :2] - pelvis[:, :2]) * heading, axis=-1)
        still = _speed(hand, fps) < HAND_REST_SPEED
        # Above the knees by a table's clearance, so hands resting in the lap do not count.
        over_knees = hand[:, 2] > joints[:, [L_KNEE, R_KNEE], 2].max(axis=1) + TABLE_CLEARANCE
        candidate = (
            (height > HAND_TABLE_HEIGHT[0]) & (height < HAND_TABLE_HEIGHT[1]) & (ahead > HAND_REACH)
            & still & over_knees & extended
        )
        resting.append(_held(candidate, round(HAND_HOLD_S * fps)))
    return np.stack(resting, axis=1)


def _held(flags: np.ndarray, frames: int) -> np.ndarray:
    """Keep only runs of True at least ``frames`` long (a hand passing through a pose is not resting)."""
    padded = np.concatenate([[False], flags, [False]])
    changes = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, ends = changes[::2], changes[1::2]
    held = np.zeros_like(flags)
    for start, end in zip(starts, ends, strict=True):
        if end - start >= frames:
            held[start:end] = True
    return held


def estimate_interactions(body: BodySequence) -> Interactions:
    """Contact probability and class distribution per frame and downsampled vertex."""
    vertices = body.sampled_vertices  # [T, M, 3]
    parts = body.parts[body.sample]
    heights = vertices[..., 2]
    feet = _part_mask(parts, "foot")
    floor = float(np.percentile(heights[:, feet].min(axis=1), 5))
    posture = classify_postures(body.joints, heights.min(axis=1), floor, body.fps)

    contact = np.zeros(heights.shape, np.float32)
    class_probs = np.zeros((*heights.shape, NUM_CLASSES), np.float32)

    def assign(frames: np.ndarray, mask: np.ndarray, probability: np.ndarray, distribution: dict) -> None:
        probability = np.where(mask, probability, 0.0) * frames[:, None]
        stronger = probability > contact
        contact[stronger] = probability[stronger]
        class_probs[stronger] = _distribution(distribution)

    on_feet = ~np.isin(posture, [POSTURE_INDEX["airborne"], POSTURE_INDEX["lying"]])
    assign(on_feet, feet, _band(heights - floor, SOLE_BAND), FLOOR_DISTRIBUTION)

    seat_parts = _part_mask(parts, "pelvis", "thigh")
    sitting = posture == POSTURE_INDEX["sitting"]
    assign(sitting, seat_parts, _support_band(heights, seat_parts, SUPPORT_BAND), SEAT_DISTRIBUTION)

    lying_parts = _part_mask(parts, "pelvis", "thigh", "shin", "torso", "head")
    lying = posture == POSTURE_INDEX["lying"]
    assign(lying, lying_parts, _support_band(heights, lying_parts, SUPPORT_BAND), LIE_DISTRIBUTION)

    resting = _hands_resting(body.joints, floor, body.fps)
    for side, suffix in enumerate(("_l", "_r")):
        hand = _part_mask(parts, "hand" + suffix)
        assign(resting[:, side], hand, _support_band(heights, hand, PALM_BAND), HAND_DISTRIBUTION)

    return Interactions(posture=posture, contact=contact, class_probs=class_probs, floor_height=floor)


def _support_band(heights: np.ndarray, mask: np.ndarray, band: float) -> np.ndarray:
    """Membership of the lowest ``band`` metres of the masked vertices, per frame."""
    lowest = np.where(mask, heights, np.inf).min(axis=1, keepdims=True)
    return _band(heights - lowest, band)
