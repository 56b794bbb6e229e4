"""Body-part labels: each vertex takes the part of its nearest bone segment (same rule for every body)."""

from __future__ import annotations

import numpy as np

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

# Bone segments between SMPL-X body joints (0 pelvis, 1/2 hips, 3/6/9 spine, 4/5 knees, 7/8 ankles,
# 10/11 feet, 12 neck, 13/14 collars, 15 head, 16/17 shoulders, 18/19 elbows, 20/21 wrists).
_SEGMENTS: tuple[tuple[int, int, str], ...] = (
    (0, 1, "pelvis"),
    (0, 2, "pelvis"),
    (0, 3, "pelvis"),
    (1, 4, "thigh_l"),
    (2, 5, "thigh_r"),
    (4, 7, "shin_l"),
    (5, 8, "shin_r"),
    (7, 10, "foot_l"),
    (8, 11, "foot_r"),
    (3, 6, "torso"),
    (6, 9, "torso"),
    (9, 12, "torso"),
    (9, 13, "torso"),
    (9, 14, "torso"),
    (13, 16, "torso"),
    (14, 17, "torso"),
    (12, 15, "head"),
    (16, 18, "upper_arm_l"),
    (17, 19, "upper_arm_r"),
    (18, 20, "forearm_l"),
    (19, 21, "forearm_r"),
    (20, 20, "hand_l"),
    (21, 21, "hand_r"),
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
        start, end = joints[first].astype(np.float64), joints[second].astype(np.float64)
        if first == second:
            elbow = joints[first - 2]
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
