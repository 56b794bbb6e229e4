"""Deterministic farthest-point downsampling of a body's vertices."""

from __future__ import annotations

import numpy as np

DEFAULT_SAMPLES = 1000


def farthest_point_sample(points: np.ndarray, count: int = DEFAULT_SAMPLES, start: int = 0) -> np.ndarray:
    """Indices [min(count, N)] of a farthest-point sampling of ``points`` [N, 3] starting at ``start``."""
    points = np.asarray(points, np.float64)
    count = min(count, len(points))
    chosen = np.empty(count, np.int64)
    distance = np.full(len(points), np.inf)
    current = start
    for index in range(count):
        chosen[index] = current
        distance = np.minimum(distance, np.sum((points - points[current]) ** 2, axis=1))
        current = int(np.argmax(distance))
    return chosen
