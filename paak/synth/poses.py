"""The key-pose library: body poses [21, 3] (axis-angle) with pelvis pitch, heading offset, support and posture.

Angles in degrees, in SMPL-X's rest frame: x is the body's left, y up, z forward. Joints are indexed by name
through ``paak.joints``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from paak.joints import BODY_POSE_JOINTS, JOINT


@dataclass(frozen=True)
class Key:
    """A key pose: body joint rotations [21, 3] (axis-angle), pelvis pitch and heading offset in degrees."""

    body: np.ndarray
    pitch: float = 0.0
    yaw: float = 0.0
    support: str = "feet"
    posture: str = "standing"  # what the pose is, for the authored truth: a key's frames take the nearer key's


def pose_index(name: str) -> int:
    """Index of a joint in the body pose [21, 3] (``poses[:, 3:66]`` of SMPL-X, the pelvis left out)."""
    return JOINT[name] - 1


def _limb(side: str, *joints: str) -> list[int]:
    """Body-pose indices of the ``joints`` ("hip", "knee", ...) on ``side`` ("l" or "r")."""
    return [pose_index(f"{'left' if side == 'l' else 'right'}_{joint}") for joint in joints]


def rest_body() -> np.ndarray:
    """All body joints at rest: the pose [21, 3] the keys start from."""
    return np.zeros((len(BODY_POSE_JOINTS), 3))


def rotvec(x: float = 0.0, y: float = 0.0, z: float = 0.0, order: str = "xyz") -> np.ndarray:
    """Axis-angle of extrinsic Euler angles in degrees about x, y and z, applied in ``order``."""
    angles = {"x": x, "y": y, "z": z}
    return Rotation.from_euler(order, [angles[axis] for axis in order], degrees=True).as_rotvec()


def set_leg(body: np.ndarray, side: str, hip: float, knee: float, ankle: float, abduct: float = 0.0) -> None:
    """Hip flexion (thigh forward), knee flexion and ankle dorsiflexion (toes up), degrees."""
    hip_index, knee_index, ankle_index = _limb(side, "hip", "knee", "ankle")
    sign = 1.0 if side == "l" else -1.0
    body[hip_index] = rotvec(x=-hip, z=sign * abduct, order="zyx")
    body[knee_index] = rotvec(x=knee)
    body[ankle_index] = rotvec(x=-ankle)


def set_legs_flat(body: np.ndarray, hip: float, knee: float, pitch: float, abduct: float = 4.0) -> None:
    """Both legs with each foot in its rest orientation (flat, forward) for a pelvis pitched by ``pitch``."""
    for side in "lr":
        set_leg(body, side, hip, knee, ankle=0.0, abduct=abduct)
        hip_index, knee_index, ankle_index = _limb(side, "hip", "knee", "ankle")
        chain = (
            Rotation.from_euler("x", pitch, degrees=True)
            * Rotation.from_rotvec(body[hip_index])
            * Rotation.from_rotvec(body[knee_index])
        )
        body[ankle_index] = chain.inv().as_rotvec()


def set_spine(body: np.ndarray, flex: float, head: float = 0.0) -> None:
    """Forward flexion spread over the three spine joints; ``head`` nods the head on the neck."""
    for joint in ("spine1", "spine2", "spine3"):
        body[pose_index(joint)] = rotvec(x=flex / 3)
    body[pose_index("neck")] = rotvec(x=head * 0.5)
    body[pose_index("head")] = rotvec(x=head * 0.5)


def set_arm_forward(body: np.ndarray, side: str, down: float, lean: float, elbow: float = 6.0) -> None:
    """Arm raised forward and tilted ``down``; the wrist turns the hand level, palm down, under ``lean``."""
    sign = 1.0 if side == "l" else -1.0
    shoulder, elbow_index, wrist = _limb(side, "shoulder", "elbow", "wrist")
    forward = Rotation.from_euler("y", -sign * 82, degrees=True)
    upper = Rotation.from_euler("x", down, degrees=True) * forward
    bend = Rotation.from_euler("y", -sign * elbow, degrees=True)
    level = Rotation.from_euler("x", -lean, degrees=True) * forward
    body[shoulder] = upper.as_rotvec()
    body[elbow_index] = bend.as_rotvec()
    body[wrist] = ((upper * bend).inv() * level).as_rotvec()


def set_arms_rest(body: np.ndarray, swing_l: float = 0.0, swing_r: float = 0.0, elbow: float = 12.0) -> None:
    """Arms hanging at the sides, swung forward by the given degrees, elbows slightly bent."""
    for side, swing in (("l", swing_l), ("r", swing_r)):
        sign = 1.0 if side == "l" else -1.0
        shoulder, elbow_index = _limb(side, "shoulder", "elbow")
        hang = Rotation.from_euler("z", -sign * 72, degrees=True)
        body[shoulder] = (Rotation.from_euler("x", -swing, degrees=True) * hang).as_rotvec()
        body[elbow_index] = rotvec(y=-sign * elbow)


def set_head(body: np.ndarray, nod: float, turn: float) -> None:
    """The head nodded forward by ``nod`` and turned to the left by ``turn`` degrees."""
    body[pose_index("head")] = rotvec(x=nod, y=turn)


def standing(pitch: float = 0.0, knee: float = 3.0) -> Key:
    """Upright stance, feet flat, arms relaxed."""
    body = rest_body()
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
    body = rest_body()
    set_arms_rest(body, swing_l=25, swing_r=25, elbow=45)
    right = body.copy()
    for pose, drop in ((body, thigh_drop + left_drop), (right, thigh_drop)):
        set_legs_flat(pose, hip=90 - drop + lean, knee=90 - drop - shin_tilt, pitch=lean, abduct=knee_spread)
    right_leg = _limb("r", "hip", "knee", "ankle")
    body[right_leg] = right[right_leg]
    set_spine(body, flex=4.0)
    return Key(body, pitch=lean, support="feet", posture="sitting")


def lowering(seat: Key) -> Key:
    """Half-way down onto ``seat``: hips back and the torso leaning forward over the feet for balance."""
    body = seat.body.copy()
    lean = 28.0
    set_legs_flat(body, hip=60 + lean, knee=70, pitch=lean)
    set_spine(body, flex=10.0, head=-10.0)
    set_arms_rest(body, swing_l=35, swing_r=35, elbow=30)
    return Key(body, pitch=lean, posture="crouching")


def reclining() -> Key:
    """Torso half-way back, thighs still on the bed, shins hanging, beginning to turn."""
    body = rest_body()
    set_arms_rest(body, swing_l=10, swing_r=10, elbow=25)
    for side in "lr":
        set_leg(body, side, hip=50, knee=80, ankle=-10, abduct=6)
    set_spine(body, flex=8.0, head=15.0)
    return Key(body, pitch=-45, yaw=20, support="seat", posture="sitting")


def legs_up() -> Key:
    """Nearly lying, knees drawn up so the feet clear the bed's edge as the legs swing round onto it."""
    body = rest_body()
    set_arms_rest(body, swing_l=5, swing_r=5, elbow=20)
    for side in "lr":
        set_leg(body, side, hip=80, knee=100, ankle=-15, abduct=4)
    set_spine(body, flex=4.0, head=15.0)
    return Key(body, pitch=-80, yaw=65, support="lying", posture="lying")


def supine() -> Key:
    """Lying on the back, legs straight along the bed, arms at the sides."""
    body = rest_body()
    set_arms_rest(body, elbow=10)
    for side in "lr":
        set_leg(body, side, hip=2, knee=4, ankle=-20, abduct=3)
    set_spine(body, flex=0.0, head=8.0)
    return Key(body, pitch=-90, yaw=90, support="lying", posture="lying")


def squat(pitch: float, hip: float, knee: float, arms: float = 20.0) -> Key:
    """Knees bent with the feet flat, the torso pitched forward by ``pitch`` and the arms swung by ``arms``."""
    body = rest_body()
    set_legs_flat(body, hip=hip, knee=knee, pitch=pitch)
    set_spine(body, flex=8.0, head=-8.0)
    set_arms_rest(body, swing_l=arms, swing_r=arms, elbow=25)
    return Key(body, pitch=pitch, posture="crouching")


def hands_raised() -> Key:
    """Standing with the hands raised in front of the chest, elbows bent: on the way to and from a reach."""
    body = rest_body()
    set_legs_flat(body, hip=1.5, knee=3.0, pitch=0.0)
    for side in "lr":
        set_arm_forward(body, side, down=40.0, lean=0.0, elbow=90.0)
    return Key(body)


def leaning(down: float) -> Key:
    """Torso leaning forward from the hips with both arms reaching forward and ``down``, palms level."""
    pitch, flex = 25.0, 15.0
    body = rest_body()
    set_legs_flat(body, hip=pitch + 4, knee=8, pitch=pitch)
    set_spine(body, flex=flex, head=-20.0)
    for side in "lr":
        set_arm_forward(body, side, down=down, lean=pitch + flex)
    return Key(body, pitch=pitch, posture="reaching")
