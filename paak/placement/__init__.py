"""Placement of a clip in a scene: objective, candidate search, refinement, progress, cancellation."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paak.body import BodySequence
from paak.interaction import Interactions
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
    terms = make_terms(body.sampled_vertices, interactions.contact, interactions.class_probs, weights)
    pelvis = body.joints[:, 0]
    anchor = (pelvis * (weights / weights.sum())[:, None]).sum(axis=0)
    return search(scene, terms, anchor, interactions.floor_height, settings, progress, cancel)
