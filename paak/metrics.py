"""Placement quality metrics of design 4.5 on the full-resolution placed body."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from paak.body import BodySequence
from paak.body.parts import PART_NAMES
from paak.interaction import Interactions
from paak.scene import Scene
from paak.transforms import transform_points

CONTACT_DISTANCE = 0.02
SEMANTIC_DISTANCE = 0.05
FOOT_FLOOR_DISTANCE = 0.03
SDF_POINTS = 262_144  # points placed and looked up at a time: bounded temporaries (8 corner indices each)
# A vertex deeper than this inside the scene is in it, not on it: the validation judge's collision rule, as a cushion
# gives (the clips themselves, recorded on their own seat, sink the thighs' undersides up to 3 cm into it).
DEEP = 0.015


@dataclass(frozen=True)
class Penetration:
    """How far the body is in the scene, per frame: what the touch-up's depth test compares its fit with."""

    deep_share: np.ndarray  # [T] the share of the frame's vertices deeper than DEEP
    depth: np.ndarray  # [T] the frame's deepest vertex's depth, metres (0 when none is inside)


def penetration(sdf: np.ndarray) -> Penetration:
    """The ``Penetration`` of a body whose vertices have the sdf [T, N]."""
    return Penetration((sdf < -DEEP).mean(axis=1), np.maximum(-sdf.min(axis=1), 0.0))


@dataclass(frozen=True)
class Metrics:
    """How good a placement is (design 4.5), each a share in [0, 1] over the clip's frames or contacts."""

    non_collision: float  # mean over frames of the fraction of vertices with sdf >= 0
    contact: float  # fraction of frames with some vertex within 2 cm of a surface
    semantic_match: float  # fraction of contact vertices near a surface of a compatible class
    foot_floor: float  # fraction of floor-contact frames with the lowest sole within 3 cm of the floor
    pass_through: float  # fraction of frames with a bone through a scene surface (2.5 cm past it on both sides)
    # Measured with the figures, so that a touch-up does not read the sdf of every vertex again; not one of design
    # 4.5's figures (``as_dict`` leaves it out), None when the metrics were read from a file.
    penetration: Penetration | None = field(default=None, compare=False, repr=False)

    def as_dict(self) -> dict[str, float]:
        """The metrics by name (the ``metrics`` of ``place --json``)."""
        return {name: getattr(self, name) for name in FIGURES}

    @classmethod
    def from_dict(cls, figures: Mapping[str, float]) -> Metrics:
        """The metrics of ``as_dict``'s figures (a record, a project file), without their penetration."""
        return cls(float(figures["non_collision"]), float(figures["contact"]), float(figures["semantic_match"]),
                   float(figures["foot_floor"]), float(figures["pass_through"]))


FIGURES = tuple(item.name for item in fields(Metrics) if item.name != "penetration")  # design 4.5's, in order


# Below these a placement is doubtful enough to say so: the demo clips' placements, the CMU walk's and the
# non-collision of every case the validation set accepts (0.987 and up, docs/placement.md) read above them.
DOUBTFUL_NON_COLLISION = 0.98
DOUBTFUL_FOOT_FLOOR = 0.8
DOUBTFUL_SEMANTIC = 0.6
DOUBTFUL_CONTACT = 0.5


def doubts(metrics: Metrics) -> list[str]:
    """What a designer should look at in a placement, in plain words (empty when nothing is doubtful)."""
    found = []
    if metrics.pass_through > 0:
        found.append(f"a limb passes through furniture in {metrics.pass_through:.0%} of the frames")
    if metrics.non_collision < DOUBTFUL_NON_COLLISION:
        found.append(f"{1 - metrics.non_collision:.1%} of the body is inside furniture or walls on average")
    if metrics.foot_floor < DOUBTFUL_FOOT_FLOOR:
        found.append(f"the feet are off the floor (or in it) in {1 - metrics.foot_floor:.0%} of the standing frames")
    if metrics.semantic_match < DOUBTFUL_SEMANTIC:
        found.append(f"only {metrics.semantic_match:.0%} of the contacts are on the right kind of furniture")
    if metrics.contact < DOUBTFUL_CONTACT:
        found.append(f"the body touches nothing in {1 - metrics.contact:.0%} of the frames it should")
    return found


def placed_sdf(scene: Scene, vertices: np.ndarray, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points [T, N, 3] placed by ``transform`` (clip -> world) as float32 and their sdf [T, N] (as
    ``Scene.sdf_at``: trilinear, growing outside the grid), in float32 and in pieces of frames (cache-sized
    temporaries)."""
    from paak.trilinear import interpolate_growing

    rotation = np.asarray(transform[:3, :3].T, np.float32)
    shift = np.asarray(transform[:3, 3], np.float32)
    low, high = (np.asarray(bound, np.float32) for bound in scene.bounds)
    origin = np.asarray(scene.origin, np.float32)
    grid = np.asarray(scene.sdf, np.float32).reshape(-1)
    placed = np.empty(vertices.shape, np.float32)
    sdf = np.empty(vertices.shape[:2], np.float32)
    per_piece = max(1, SDF_POINTS // max(vertices.shape[1], 1))
    for start in range(0, len(vertices), per_piece):
        piece = slice(start, start + per_piece)
        clip = np.asarray(vertices[piece], np.float32)
        points = placed[piece]
        # v @ R + t coordinate by coordinate, each added in one order (einsum does not vectorise a 3x3 product; BLAS
        # would add in an order that depends on its thread count; [..., 1] by [3] products are three times slower)
        for axis in range(3):
            coordinate = points[..., axis]
            np.multiply(clip[..., 0], rotation[0, axis], out=coordinate)
            coordinate += clip[..., 1] * rotation[1, axis]
            coordinate += clip[..., 2] * rotation[2, axis]
            coordinate += shift[axis]
        sdf[piece] = interpolate_growing(grid, points, origin, scene.cell, (low, high), scene.shape)
    return placed, sdf


def evaluate(scene: Scene, body: BodySequence, interactions: Interactions, transform: np.ndarray,
             placed: tuple[np.ndarray, np.ndarray] | None = None) -> Metrics:
    """All metrics for the body placed by ``transform`` (clip -> world); ``placed`` is the body's ``placed_sdf``
    when the caller has it already."""
    # Here, not at the top: the bone test brings libigl and scipy.sparse (1.2 s), which commands that only read
    # Metrics or prepare a clip (``paak info``, ``paak weights``) do without.
    from paak.passthrough import pass_through_frames

    world, sdf = placed if placed is not None else placed_sdf(scene, body.vertices, transform)  # [T, N, 3], [T, N]
    non_collision = float((sdf >= 0).mean(axis=1).mean())
    contact = float((sdf <= CONTACT_DISTANCE).any(axis=1).mean())

    sampled = world[:, body.sample]
    in_contact = interactions.contact > 0.5
    if in_contact.any():
        points = sampled[in_contact]
        near = np.abs(scene.sdf_at(points)) <= SEMANTIC_DISTANCE
        scene_class = scene.class_at(points)
        compatible = interactions.class_probs[in_contact, scene_class] > 0
        semantic_match = float((near & compatible).mean())
    else:
        semantic_match = 0.0

    feet = np.isin(body.parts, [i for i, name in enumerate(PART_NAMES) if name.startswith("foot")])
    floor_frames = in_contact[:, feet[body.sample]].any(axis=1)
    if floor_frames.any():
        soles = world[floor_frames][:, feet]  # [F, S, 3]
        lowest = soles[..., 2].argmin(axis=1)
        lowest_points = soles[np.arange(len(soles)), lowest]
        floor_z = scene.floor_height_at(lowest_points[:, :2])
        gap = np.abs(lowest_points[:, 2] - floor_z)
        foot_floor = float((gap <= FOOT_FLOOR_DISTANCE).mean())  # no floor below counts as a miss
    else:
        foot_floor = 1.0
    pass_through = float(pass_through_frames(scene.mesh, transform_points(body.joints, transform)).mean())
    return Metrics(non_collision, contact, semantic_match, foot_floor, pass_through, penetration(sdf))
