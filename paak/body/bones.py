"""The body's bones: joint-to-joint segments of the posed skeleton, points along them and their flesh radius.

A vertex test misses thin scene parts (a chair's backrest, an armrest, a bed frame) that pass between the
body's vertices; a bone does not: a board through a shin crosses the shin's bone. The placement objective
keeps scene surfaces out of a capsule around each bone, the metrics count bones that cross a surface.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from paak.joints import JOINT, NUM_BODY_JOINTS

if TYPE_CHECKING:
    from paak.body.model import BodySequence

# Legs, spine, neck and arms (design 4.5). Feet and hands are left out: their joints sit a few centimetres
# above the floor or a table top they rest on, so a crossing there is a contact, not a pass-through.
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "left_hip"),
    ("pelvis", "right_hip"),
    ("left_hip", "left_knee"),
    ("right_hip", "right_knee"),
    ("left_knee", "left_ankle"),
    ("right_knee", "right_ankle"),
    ("pelvis", "spine1"),
    ("spine1", "spine2"),
    ("spine2", "spine3"),
    ("spine3", "neck"),
    ("neck", "head"),
    ("left_shoulder", "left_elbow"),
    ("right_shoulder", "right_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_elbow", "right_wrist"),
)
BONE_JOINTS = np.array([[JOINT[a], JOINT[b]] for a, b in BONES])  # [B, 2]
POINT_SPACING = 0.025  # metres between points along a bone in the objective
RADIUS_PERCENTILE = 25  # of the distances from a bone to the vertices nearest it (mannequins have inner parts)
RADIUS_SCALE = 0.8  # kept inside the flesh: a seat under the thighs or a table under the wrists is no hit
RADIUS_RANGE = (0.015, 0.08)


def bone_segments(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points [..., B, 3] of every bone for joints [..., 22, 3]."""
    return joints[..., BONE_JOINTS[:, 0], :], joints[..., BONE_JOINTS[:, 1], :]


def bone_fractions(rest_joints: np.ndarray, spacing: float = POINT_SPACING) -> tuple[np.ndarray, np.ndarray]:
    """Where to put points along the bones: bone index [P] and fraction along it [P], ``spacing`` apart
    on the rest skeleton [22, 3] (both ends included)."""
    start, end = bone_segments(rest_joints)
    lengths = np.linalg.norm(end - start, axis=-1)
    counts = np.maximum(np.ceil(lengths / spacing).astype(int), 1) + 1
    bone = np.repeat(np.arange(len(BONES)), counts)
    fraction = np.concatenate([np.linspace(0.0, 1.0, n) for n in counts])
    return bone, fraction


def bone_points(joints: np.ndarray, bone: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Points [..., P, 3] along the posed bones for joints [..., 22, 3] (see ``bone_fractions``)."""
    start, end = bone_segments(joints)
    return start[..., bone, :] + fraction[:, None] * (end[..., bone, :] - start[..., bone, :])


def segment_distances(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance [N, S] from each point [N, 3] to each segment (start, end [S, 3])."""
    axis = end - start
    length2 = np.maximum(np.sum(axis**2, axis=1), 1e-12)
    relative = points[:, None, :] - start[None]
    along = np.clip(np.einsum("nsk,sk->ns", relative, axis) / length2, 0.0, 1.0)
    return np.linalg.norm(relative - along[..., None] * axis[None], axis=2)


def bone_radii(vertices: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Flesh radius [B] of each bone: most of a low percentile of the distances to the vertices nearest it.

    Measured on one pose (vertices [N, 3], joints [22, 3]), best one without self-contact (the rest pose).
    A scene surface closer to the bone than this is inside the body."""
    start, end = bone_segments(joints)
    distance = segment_distances(np.asarray(vertices, np.float64), start.astype(np.float64), end.astype(np.float64))
    nearest = distance.argmin(axis=1)
    radii = np.full(len(BONES), RADIUS_RANGE[0])
    for index in range(len(BONES)):
        own = distance[nearest == index, index]
        if len(own):
            radii[index] = RADIUS_SCALE * np.percentile(own, RADIUS_PERCENTILE)
    return np.clip(radii, *RADIUS_RANGE)


def rest_pose(body: BodySequence) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [N, 3] and joints [22, 3] of a pose without self-contact: the bind pose of a skinned body
    (its inverse binds hold the negated joint positions), else the first frame."""
    if body.skeleton is not None:
        return body.skeleton.bind_vertices, -body.skeleton.inverse_bind[:NUM_BODY_JOINTS, :3, 3]
    return body.vertices[0], body.joints[0]


def rest_joints(body: BodySequence) -> np.ndarray:
    """Joints [22, 3] of ``rest_pose``."""
    return rest_pose(body)[1]


def body_bone_radii(body: BodySequence) -> np.ndarray:
    """``bone_radii`` of a body, measured on its rest pose."""
    return bone_radii(*rest_pose(body))
