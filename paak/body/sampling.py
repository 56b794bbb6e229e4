"""Deterministic farthest-point downsampling of a body's vertices."""

from __future__ import annotations

import numpy as np

DEFAULT_SAMPLES = 1000


def farthest_point_sample(points: np.ndarray, count: int = DEFAULT_SAMPLES, start: int = 0) -> np.ndarray:
    """Indices [min(count, N)] of a farthest-point sampling of ``points`` [N, 3] starting at ``start``."""
    x, y, z = np.array(points, np.float64).T.copy()  # one contiguous array per axis: numpy sums 3 values slowly
    count = min(count, len(x))
    chosen = np.empty(count, np.int64)
    distance = np.full(len(x), np.inf)
    current = start
    for index in range(count):
        chosen[index] = current
        dx, dy, dz = x - x[current], y - y[current], z - z[current]
        np.minimum(distance, dx * dx + dy * dy + dz * dz, out=distance)  # the same sum, in the same order
        current = int(np.argmax(distance))
    return chosen
