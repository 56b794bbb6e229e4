"""The one table of SMPL-X body joints: names, indices and parents; everything indexes joints by name.

The 22 body joints in SMPL-X order (0 = pelvis), as ``BodySequence.joints`` [T, 22, 3] holds them for
every body (mannequin, SMPL-X, mesh sequences). ``JOINT["left_knee"]`` is the index of a joint.
"""

from __future__ import annotations

BODY_JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
NUM_BODY_JOINTS = len(BODY_JOINT_NAMES)
JOINT: dict[str, int] = {name: index for index, name in enumerate(BODY_JOINT_NAMES)}
# The parent of each body joint (-1 for the pelvis); a parent always comes before its children.
BODY_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)

# The SMPL-X pose vector's body part (``poses[:, 3:66]``) holds joints 1..21 in this order.
BODY_POSE_JOINTS: tuple[str, ...] = BODY_JOINT_NAMES[1:]

