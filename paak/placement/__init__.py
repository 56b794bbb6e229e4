"""Placement of a clip in a scene: objective, candidate search, refinement, progress, cancellation.

Importing the package brings its plain data (``paak.placement.records``) and the obstacles, not the search: its
modules are imported by ``place``. Nothing here imports torch (``tests/test_placement.py`` checks it)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from paak.body import BodySequence
from paak.body.bones import body_bone_radii, bone_fractions, bone_points, rest_joints
from paak.errors import InputError
from paak.interaction import Interactions
from paak.placement.anchors import contact_targets
from paak.placement.obstacles import Obstacle, body_spheres, held_poses, obstacle, obstacle_spheres
from paak.placement.records import (
    Cancelled,
    Candidate,
    Progress,
    SearchResult,
    SearchSettings,
    placement_matrix,
)
from paak.scene import Scene

DEFAULT_SETTINGS = SearchSettings()

__all__ = [
    "DEFAULT_SETTINGS", "Cancelled", "Candidate", "Obstacle", "Progress", "SearchResult", "SearchSettings",
    "obstacle", "place", "placement_matrix",
]


def place(
    scene: Scene,
    body: BodySequence,
    interactions: Interactions,
    weights: np.ndarray,
    settings: SearchSettings = DEFAULT_SETTINGS,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    obstacles: Sequence[Obstacle] = (),
    start_frame: int = 0,
) -> SearchResult:
    """Find the yaw and translation that best match the clip's weighted interactions to the scene.

    ``weights`` [T]: one finite, non-negative keyframe weight per frame, not all zero (else ``InputError``).
    ``obstacles``: other actors already placed, which the body must not touch at any frame; the clip's frame t
    plays at scene frame ``start_frame + t``."""
    # Imported here: the package's data and obstacles come without the search, for the application's window.
    from paak.placement.objective import make_terms
    from paak.placement.search import search

    weights = check_weights(weights, body.num_frames)
    bone, fraction = bone_fractions(rest_joints(body))
    placed = list(obstacles)
    held_scene, held_clip = held_poses(body.num_frames, start_frame, placed)
    clip_frames = np.concatenate([np.arange(body.num_frames), held_clip])
    others = obstacle_spheres(placed, np.concatenate([start_frame + np.arange(body.num_frames), held_scene]))
    spheres = body_spheres(body)
    terms = make_terms(body.sampled_vertices[clip_frames], interactions.contact[clip_frames],
                       interactions.contact_gap[clip_frames], interactions.class_probs[clip_frames], weights,
                       bone_points(body.joints, bone, fraction)[clip_frames], body_bone_radii(body)[bone],
                       replace(spheres, centres=spheres.centres[clip_frames], pelvis=spheres.pelvis[clip_frames]),
                       others[:2], held_frames=len(held_clip))
    pelvis = body.joints[:, 0]
    anchor = (pelvis * (weights / weights.sum())[:, None]).sum(axis=0)
    targets = contact_targets(body.sampled_vertices, interactions.contact, interactions.class_probs, weights,
                              interactions.floor_height)
    return search(scene, terms, anchor, interactions.floor_height, targets, settings, progress, cancel)


def check_weights(weights: np.ndarray, frames: int) -> np.ndarray:
    """``weights`` as a float array if they are one finite, non-negative number per frame, not all zero."""
    values = np.asarray(weights, np.float64)
    if values.shape != (frames,):
        raise InputError(None, f"keyframe weights: expected one per frame ({frames}), got shape {values.shape}")
    if not np.isfinite(values).all() or (values < 0).any():
        raise InputError(None, "keyframe weights must be finite and non-negative")
    if values.sum() <= 0:
        raise InputError(None, "keyframe weights are all zero: at least one frame must count")
    return values
