"""Per-frame interaction estimate, the POSA substitute of design 4.1.

POSA's weights cannot ship, so contact and class come from the body's own geometry: a posture per
frame (``paak.posture``: what bears the weight), then, for that posture, the body parts that carry the
weight (soles, buttocks and backs of thighs, back and legs, palms) and, among them, the vertices that lie
on the support surface (the lowest few centimetres of that part group), each with the gap it keeps to
that surface. Body-centric and scene-agnostic, as POSA is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.body import BodySequence
from paak.body.parts import PART_NAMES
from paak.classes import CLASS_INDEX, NUM_CLASSES, VOID
from paak.joints import JOINT
from paak.posture import POSTURE_INDEX, POSTURES, estimate_postures, heading

# Class distributions of a contact, by what touches (a seat may be a chair, a sofa, a stool, a bed...). Seats
# and hand supports depend on the height the clip puts them at: a 0.75 m seat is a bar stool's, hands at
# 0.95 m rest on a counter rather than a dining table.
FLOOR_DISTRIBUTION = {"floor": 0.95, "stairs": 0.05}
SEAT_DISTRIBUTION = {"chair": 0.32, "sofa": 0.28, "seating": 0.14, "stool": 0.1, "bed": 0.1, "cushion": 0.06}
HIGH_SEAT_DISTRIBUTION = {"stool": 0.5, "chair": 0.25, "seating": 0.15, "sofa": 0.05, "bed": 0.05}
LIE_DISTRIBUTION = {"bed": 0.6, "sofa": 0.25, "seating": 0.1, "cushion": 0.05}
HAND_DISTRIBUTION = {"table": 0.6, "counter": 0.15, "cabinet": 0.1, "chest_of_drawers": 0.05, "furniture": 0.1}
HIGH_HAND_DISTRIBUTION = {"counter": 0.45, "table": 0.25, "cabinet": 0.15, "chest_of_drawers": 0.05,
                          "furniture": 0.1}
HIGH_SEAT = 0.62  # metres above the floor: a bar stool's or counter chair's seat from here up
HIGH_HAND = 0.85  # metres above the floor: a counter or a high table rather than a dining table

# Thresholds in metres and metres per second.
SOLE_BAND = 0.025  # a sole vertex this close to the clip's floor is on it
SUPPORT_BAND = 0.04  # a seated or lying vertex this close to its part group's lowest point bears weight
PALM_BAND = 0.02
HAND_REST_SPEED = 0.35  # a resting hand is nearly still
HAND_SUPPORT_HEIGHT = (0.5, 1.2)  # metres above the floor a supporting hand may be at
HAND_AHEAD = 0.1  # metres ahead of the pelvis a supporting hand is


@dataclass(frozen=True)
class Interactions:
    """Per frame and per downsampled vertex: contact probability, expected gap and class distribution."""

    posture: np.ndarray  # [T] int, index into POSTURES
    contact: np.ndarray  # [T, M] float32 in [0, 1]
    class_probs: np.ndarray  # [T, M, NUM_CLASSES] float32; zero rows where there is no contact
    floor_height: float  # the clip's own floor level (z of the soles when standing)
    contact_gap: np.ndarray  # [T, M] float32 metres each contact vertex lies above its support surface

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


def _band(height_above: np.ndarray, band: float) -> np.ndarray:
    """Soft membership of a support band: 1 up to half a band above the surface, 0 from 1.5 bands."""
    return np.clip(1.5 - height_above / band, 0.0, 1.0)


def _hands_supported(joints: np.ndarray, floor: float, fps: float) -> np.ndarray:
    """[T, 2] whether each hand could be resting on something: ahead of the body at support height, still."""
    pelvis = joints[:, JOINT["pelvis"]]
    forward = heading(joints)
    resting = []
    for which in ("left", "right"):
        wrist = joints[:, JOINT[f"{which}_wrist"]]
        height = wrist[:, 2] - floor
        ahead = np.sum((wrist[:, :2] - pelvis[:, :2]) * forward, axis=-1)
        speed = np.linalg.norm(np.gradient(wrist, axis=0) * fps, axis=-1) if len(wrist) > 1 else np.zeros(len(wrist))
        resting.append((height > HAND_SUPPORT_HEIGHT[0]) & (height < HAND_SUPPORT_HEIGHT[1]) & (ahead > HAND_AHEAD)
                       & (speed < HAND_REST_SPEED))
    return np.stack(resting, axis=1)


def estimate_interactions(body: BodySequence) -> Interactions:
    """Posture, contact probability, expected gap and class distribution per frame and downsampled vertex."""
    vertices = body.sampled_vertices  # [T, M, 3]
    parts = body.parts[body.sample]
    postures = estimate_postures(vertices, body.joints, parts, body.fps)
    posture, floor = postures.posture, postures.floor
    heights = vertices[..., 2]

    contact = np.zeros(heights.shape, np.float32)
    gap = np.zeros(heights.shape, np.float32)
    class_probs = np.zeros((*heights.shape, NUM_CLASSES), np.float32)

    def assign(frames: np.ndarray, mask: np.ndarray, above: np.ndarray, band: float, distribution: dict) -> None:
        probability = np.where(mask, _band(above, band), 0.0) * frames[:, None]
        stronger = probability > contact
        contact[stronger] = probability[stronger]
        gap[stronger] = np.maximum(above[stronger], 0.0)
        class_probs[stronger] = _distribution(distribution)

    is_posture = {name: posture == POSTURE_INDEX[name] for name in POSTURES}
    on_feet = ~(is_posture["airborne"] | is_posture["lying"])
    assign(on_feet, _part_mask(parts, "foot"), heights - floor, SOLE_BAND, FLOOR_DISTRIBUTION)

    seat_parts = _part_mask(parts, "pelvis", "thigh")
    seat_above = _above_lowest(heights, seat_parts)
    sitting = is_posture["sitting"]
    seat_height = float(np.median(heights[sitting][:, seat_parts].min(axis=1))) - floor if sitting.any() else 0.0
    seat = HIGH_SEAT_DISTRIBUTION if seat_height >= HIGH_SEAT else SEAT_DISTRIBUTION
    assign(sitting, seat_parts, seat_above, SUPPORT_BAND, seat)

    lying_parts = _part_mask(parts, "pelvis", "thigh", "shin", "torso", "head")
    assign(is_posture["lying"], lying_parts, _above_lowest(heights, lying_parts), SUPPORT_BAND, LIE_DISTRIBUTION)

    supported = _hands_supported(body.joints, floor, body.fps)
    reaching = is_posture["reaching"]
    # A reach rests the hands that are ahead, at support height and still; both if neither looks so.
    supported[reaching & ~supported.any(axis=1)] = True
    for side, suffix in enumerate(("_l", "_r")):
        hand = _part_mask(parts, "hand" + suffix)
        frames = reaching & supported[:, side]
        if not frames.any():
            continue
        hand_height = float(np.median(heights[frames][:, hand].min(axis=1))) - floor
        distribution = HIGH_HAND_DISTRIBUTION if hand_height >= HIGH_HAND else HAND_DISTRIBUTION
        assign(frames, hand, _above_lowest(heights, hand), PALM_BAND, distribution)

    return Interactions(posture=posture, contact=contact, class_probs=class_probs, floor_height=floor,
                        contact_gap=gap)


def _above_lowest(heights: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Height [T, M] of every vertex above the lowest masked vertex of its frame."""
    return heights - np.where(mask, heights, np.inf).min(axis=1, keepdims=True)
