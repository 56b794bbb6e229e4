"""Geometric keyframe weights K_g (paper eq. 2-4, design 4.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.classes import FLOOR, NUM_CLASSES, VOID

LAMBDA_S = 1.0
LAMBDA_M = 0.2


@dataclass(frozen=True)
class GeometricWeights:
    """Per-frame semantic and motion terms and their combination K_g."""

    dominant_class: int  # Mo(F_s); void when no frame has a non-floor contact
    W_s: np.ndarray  # [T] vertices of each frame labelled with the dominant class
    W_m: np.ndarray  # [T] pelvis displacement to the next frame (metres)
    K_g: np.ndarray  # [T]


def dominant_class(class_labels: np.ndarray) -> int:
    """Mo(F_s): the most frequent label over all frames and vertices, void and floor excluded."""
    counts = np.bincount(class_labels.ravel(), minlength=NUM_CLASSES)
    counts[[VOID, FLOOR]] = 0
    return int(counts.argmax()) if counts.any() else VOID


def _normalised(term: np.ndarray) -> np.ndarray:
    peak = term.max(initial=0.0)
    return term / peak if peak > 0 else np.zeros_like(term)


def geometric_weights(
    class_labels: np.ndarray, pelvis: np.ndarray, lambda_s: float = LAMBDA_S, lambda_m: float = LAMBDA_M
) -> GeometricWeights:
    """K_g from per-frame vertex labels [T, M] and the pelvis trajectory [T, 3]."""
    mode = dominant_class(class_labels)
    W_s = (class_labels == mode).sum(axis=1).astype(np.float64) if mode != VOID else np.zeros(len(pelvis))
    steps = np.linalg.norm(np.diff(pelvis, axis=0), axis=-1)
    W_m = np.append(steps, steps[-1]) if len(steps) else np.zeros(len(pelvis))
    K_g = lambda_s * _normalised(W_s) + lambda_m * _normalised(W_m)
    return GeometricWeights(dominant_class=mode, W_s=W_s, W_m=W_m, K_g=K_g)
