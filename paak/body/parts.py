"""Body-part labels: each vertex takes the part of its nearest bone segment (same rule for every body)."""

from __future__ import annotations

import numpy as np

from paak.joints import JOINT

PART_NAMES: tuple[str, ...] = (
    "pelvis",
    "thigh_l",
    "thigh_r",
    "shin_l",
    "shin_r",
    "foot_l",
    "foot_r",
    "torso",
    "head",
    "upper_arm_l",
    "upper_arm_r",
    "forearm_l",
    "forearm_r",
    "hand_l",
    "hand_r",
)
PART_INDEX: dict[str, int] = {name: index for index, name in enumerate(PART_NAMES)}

# The bone segment of each part, between SMPL-X body joints; a hand runs on from its wrist along the forearm.
_SEGMENTS: tuple[tuple[str, str, str], ...] = (
    ("pelvis", "left_hip", "pelvis"),
    ("pelvis", "right_hip", "pelvis"),
    ("pelvis", "spine1", "pelvis"),
    ("left_hip", "left_knee", "thigh_l"),
    ("right_hip", "right_knee", "thigh_r"),
    ("left_knee", "left_ankle", "shin_l"),
    ("right_knee", "right_ankle", "shin_r"),
    ("left_ankle", "left_foot", "foot_l"),
    ("right_ankle", "right_foot", "foot_r"),
    ("spine1", "spine2", "torso"),
    ("spine2", "spine3", "torso"),
    ("spine3", "neck", "torso"),
    ("spine3", "left_collar", "torso"),
    ("spine3", "right_collar", "torso"),
    ("left_collar", "left_shoulder", "torso"),
    ("right_collar", "right_shoulder", "torso"),
    ("neck", "head", "head"),
    ("left_shoulder", "left_elbow", "upper_arm_l"),
    ("right_shoulder", "right_elbow", "upper_arm_r"),
    ("left_elbow", "left_wrist", "forearm_l"),
    ("right_elbow", "right_wrist", "forearm_r"),
    ("left_wrist", "left_wrist", "hand_l"),
    ("right_wrist", "right_wrist", "hand_r"),
)
# Shins stop short of the ankle so heel and ankle-bone vertices go to the foot; feet, hands and the
# head are extended past their last joint (toes, fingers, skull) since only 22 joints are known.
_SHORTEN_END = {"shin_l": 0.15, "shin_r": 0.15, "forearm_l": 0.03, "forearm_r": 0.03}
_EXTEND = {"foot_l": 0.6, "foot_r": 0.6, "head": 1.2}
_HAND_LENGTH = 0.7  # hand segment length as a fraction of the forearm


def segment_endpoints(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start points, end points [S, 3] and part index [S] of every bone segment for 22 joints [22, 3]."""
    starts, ends, labels = [], [], []
    for first, second, name in _SEGMENTS:
        start, end = joints[JOINT[first]].astype(np.float64), joints[JOINT[second]].astype(np.float64)
        if first == second:  # a hand: on from the wrist, in the forearm's direction
            elbow = joints[JOINT[first.replace("wrist", "elbow")]]
            end = start + _HAND_LENGTH * (start - elbow)
        end = end + _EXTEND.get(name, 0.0) * (end - start)
        end = end - _SHORTEN_END.get(name, 0.0) * (end - start)
        starts.append(start)
        ends.append(end)
        labels.append(PART_INDEX[name])
    return np.array(starts), np.array(ends), np.array(labels)


def label_parts(vertices: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Part index [N] int8 of each vertex [N, 3], by nearest bone segment of the joints [22, 3]."""
    starts, ends, labels = segment_endpoints(joints)
    axis = ends - starts
    length2 = np.maximum(np.sum(axis**2, axis=1), 1e-12)
    relative = vertices[:, None, :].astype(np.float64) - starts[None]
    along = np.clip(np.einsum("nsk,sk->ns", relative, axis) / length2, 0.0, 1.0)
    distance2 = np.sum((relative - along[..., None] * axis[None]) ** 2, axis=2)
    return labels[np.argmin(distance2, axis=1)].astype(np.int8)
