"""Placement of a clip in a scene: objective, candidate search, refinement, progress, cancellation."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paak.body import BodySequence
from paak.body.bones import body_bone_radii, bone_fractions, bone_points, rest_joints
from paak.interaction import Interactions
from paak.placement.anchors import contact_targets
from paak.placement.objective import ObjectiveTerms, make_terms
from paak.placement.search import (
    Cancelled,
    Candidate,
    Progress,
    SearchResult,
    SearchSettings,
    placement_matrix,
    search,
)
from paak.scene import Scene

DEFAULT_SETTINGS = SearchSettings()

__all__ = [
    "DEFAULT_SETTINGS", "Cancelled", "Candidate", "ObjectiveTerms", "Progress", "SearchResult", "SearchSettings",
    "place", "placement_matrix",
]


def place(
    scene: Scene,
    body: BodySequence,
    interactions: Interactions,
    weights: np.ndarray,
    settings: SearchSettings = DEFAULT_SETTINGS,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> SearchResult:
    """Find the yaw and translation that best match the clip's weighted interactions to the scene."""
    bone, fraction = bone_fractions(rest_joints(body))
    terms = make_terms(body.sampled_vertices, interactions.contact, interactions.contact_gap, interactions.class_probs,
                       weights, bone_points(body.joints, bone, fraction), body_bone_radii(body)[bone])
    pelvis = body.joints[:, 0]
    anchor = (pelvis * (weights / weights.sum())[:, None]).sum(axis=0)
    targets = contact_targets(body.sampled_vertices, interactions.contact, interactions.class_probs, weights,
                              interactions.floor_height)
    return search(scene, terms, anchor, interactions.floor_height, targets, settings, progress, cancel)
