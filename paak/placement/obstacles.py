"""Other actors as moving obstacles: each body as spheres along its bones, at the frames the scene plays it.

A placed actor is a body in the world frame from its start frame in the scene's timeline on; before it starts
and after it ends it holds its first and last pose (as a glTF player clamps its animation). The body-to-body
term of the objective keeps a new actor's spheres out of theirs, frame by frame on the scene's timeline, so
no two bodies intersect and two sitters never share a seat.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.body import BodySequence
from paak.body.bones import BONES, bone_fractions, bone_points, bone_segments, rest_pose, segment_distances
from paak.transforms import transform_points

SPHERE_SPACING = 0.05  # metres between sphere centres along a bone
FLESH_PERCENTILE = 50  # of the distances from a bone to the vertices nearest it: a sphere's radius
TOUCH_GAP = 0.01  # metres: spheres closer than this touch
FIELD_CELL = 0.1  # metres between obstacle-field points (trilinear in the refinement: a few millimetres off)
FIELD_PADDING = 0.3  # metres of field around the obstacles' spheres (farther, nothing can overlap them)
FIELD_NEIGHBOURS = 4  # nearest sphere centres a field point compares: enough for radii of a few centimetres


@dataclass(frozen=True)
class BodySpheres:
    """Spheres covering a body: per frame their centres along the bones, and one radius each."""

    centres: np.ndarray  # [T, S, 3] clip coordinates (or world, for an obstacle)
    radii: np.ndarray  # [S] metres
    pelvis: np.ndarray  # [T, 3] same frame as the centres


@dataclass(frozen=True)
class Obstacle:
    """A placed actor: its spheres in the world frame and the scene frame its clip starts at."""

    spheres: BodySpheres
    start_frame: int

    def at(self, scene_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sphere centres [F, S, 3] and pelvis [F, 3] at scene frames [F] (clamped to the clip)."""
        local = np.clip(np.asarray(scene_frames) - self.start_frame, 0, len(self.spheres.centres) - 1)
        return self.spheres.centres[local], self.spheres.pelvis[local]


def body_spheres(body: BodySequence) -> BodySpheres:
    """Spheres along the body's bones, SPHERE_SPACING apart, with the flesh radius of their bone."""
    vertices, joints = rest_pose(body)
    bone, fraction = bone_fractions(joints, SPHERE_SPACING)
    start, end = bone_segments(joints)
    distance = segment_distances(np.asarray(vertices, np.float64), start.astype(np.float64), end.astype(np.float64))
    nearest = distance.argmin(axis=1)
    flesh = np.array([np.percentile(distance[nearest == b, b], FLESH_PERCENTILE) if (nearest == b).any() else 0.03
                      for b in range(len(BONES))])
    return BodySpheres(bone_points(body.joints, bone, fraction).astype(np.float32), flesh[bone].astype(np.float32),
                       body.joints[:, 0].astype(np.float32))


def obstacle(body: BodySequence, transform: np.ndarray, start_frame: int) -> Obstacle:
    """A placed actor (clip -> world ``transform``) as an obstacle for the ones placed after it."""
    spheres = body_spheres(body)
    return Obstacle(BodySpheres(transform_points(spheres.centres, transform).astype(np.float32), spheres.radii,
                                transform_points(spheres.pelvis, transform).astype(np.float32)), start_frame)


def obstacle_spheres(obstacles: list[Obstacle], scene_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All obstacles' sphere centres [F, Q, 3], radii [Q] and pelvises [F, O, 3] at scene frames [F]."""
    if not obstacles:
        frames = len(scene_frames)
        return np.zeros((frames, 0, 3), np.float32), np.zeros(0, np.float32), np.zeros((frames, 0, 3), np.float32)
    placed = [o.at(scene_frames) for o in obstacles]
    return (np.concatenate([centres for centres, _ in placed], axis=1),
            np.concatenate([o.spheres.radii for o in obstacles]),
            np.stack([pelvis for _, pelvis in placed], axis=1))


def held_poses(frames: int, start_frame: int, obstacles: list[Obstacle]) -> tuple[np.ndarray, np.ndarray]:
    """The scene frames [H] at which a new actor of ``frames`` frames starting at ``start_frame`` holds its first
    or last pose while some obstacle is in the scene (from frame 0 to the last frame any of them plays), and the
    clip frame it holds at each [H]: a player shows those poses too, so they must keep clear of the others."""
    if not obstacles:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    end = max(start_frame + frames, max(o.start_frame + len(o.spheres.centres) for o in obstacles))
    scene_frames = np.arange(end)
    held = (scene_frames < start_frame) | (scene_frames >= start_frame + frames)
    return scene_frames[held], np.clip(scene_frames[held] - start_frame, 0, frames - 1)


@dataclass(frozen=True)
class ObstacleField:
    """Per frame, the distance from a grid of points to the surface of the union of other actors' spheres
    (negative inside): a lookup per sphere of the new actor instead of a distance per pair of spheres."""

    distance: np.ndarray  # [F, X, Y, Z] float32 metres
    origin: np.ndarray  # [3] world position of cell (0, 0, 0)
    cell: float


def obstacle_field(centres: np.ndarray, radii: np.ndarray, cell: float = FIELD_CELL) -> ObstacleField:
    """The field of spheres (centres [F, Q, 3] world, radii [Q]) over their bounds padded by FIELD_PADDING."""
    from scipy.spatial import cKDTree  # here: 0.2 s to import, and only placements beside other actors use it

    low = centres.reshape(-1, 3).min(axis=0) - radii.max() - FIELD_PADDING
    high = centres.reshape(-1, 3).max(axis=0) + radii.max() + FIELD_PADDING
    shape = np.ceil((high - low) / cell).astype(int) + 1
    cells = low + cell * np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1).reshape(-1, 3)
    nearest = min(FIELD_NEIGHBOURS, len(radii))
    reach = float(radii.max()) + FIELD_PADDING
    padded = np.append(radii, 0.0)  # a neighbour beyond ``reach`` comes back as index len(radii), at infinity
    distance = np.empty((len(centres), len(cells)), np.float32)
    for frame, points in enumerate(centres):
        gaps, index = cKDTree(points).query(cells, k=nearest, distance_upper_bound=reach)
        gaps, index = gaps.reshape(len(cells), -1), index.reshape(len(cells), -1)
        distance[frame] = np.minimum((gaps - padded[index]).min(axis=1), FIELD_PADDING)
    return ObstacleField(distance.reshape(len(centres), *shape), low, cell)


def inter_actor_metrics(spheres: list[BodySpheres], start_frames: list[int]) -> dict[str, float]:
    """Closest approach between any two bodies over the scene's timeline (metres; negative: the depth by which
    their spheres overlap), that depth (``penetration_m``, 0 when clear) and the share of frames in which some
    pair touches (closer than TOUCH_GAP).

    ``spheres`` are the actors' spheres in the world frame, each starting at its scene frame; the timeline runs
    from frame 0 to the end of the last clip, each actor holding its first and last pose outside its own
    frames, as the application and a glTF player show them."""
    if len(spheres) < 2:
        return {"closest_m": float("nan"), "penetration_m": 0.0, "touching_frames": 0.0}
    end = max(start + len(s.centres) for s, start in zip(spheres, start_frames, strict=True))
    scene_frames = np.arange(end)
    placed = [Obstacle(s, start) for s, start in zip(spheres, start_frames, strict=True)]
    gaps = np.full(end, np.inf)
    for a in range(len(placed)):
        centres_a = placed[a].at(scene_frames)[0]
        for b in range(a + 1, len(placed)):
            centres_b = placed[b].at(scene_frames)[0]
            gap = (np.linalg.norm(centres_a[:, :, None] - centres_b[:, None], axis=-1)
                   - spheres[a].radii[:, None] - spheres[b].radii[None]).min(axis=(1, 2))
            gaps = np.minimum(gaps, gap)
    closest = float(gaps.min())
    return {"closest_m": closest, "penetration_m": max(0.0, -closest),
            "touching_frames": float((gaps < TOUCH_GAP).mean())}
