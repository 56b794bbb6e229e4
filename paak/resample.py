"""Resampling a clip's per-frame tracks to another frame rate: the output times, linear and spherical steps."""

from __future__ import annotations

import numpy as np

from paak.rotations import slerp


def resample_times(frames: int, source_fps: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Output times in source-frame units and the nearest source frame of each."""
    count = int(np.floor((frames - 1) * fps / source_fps + 1e-9)) + 1
    times = np.minimum(np.arange(count) * (source_fps / fps), frames - 1)
    return times, np.rint(times).astype(np.int64)


def lerp_frames(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Values [T, ...] linearly interpolated at fractional frame ``times`` [N]."""
    if np.all(times == np.round(times)):
        return values[times.astype(np.int64)]
    lower = np.floor(times).astype(np.int64)
    upper = np.minimum(lower + 1, len(values) - 1)
    alpha = (times - lower).reshape(-1, *([1] * (values.ndim - 1)))
    return values[lower] * (1 - alpha) + values[upper] * alpha


def slerp_frames(rotvecs: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Slerp every joint's axis-angle track [T, J, 3] to fractional frame ``times``."""
    if np.all(times == np.round(times)):
        return rotvecs[times.astype(np.int64)]
    lower = np.floor(times).astype(np.int64)
    upper = np.minimum(lower + 1, len(rotvecs) - 1)
    return slerp(rotvecs[lower], rotvecs[upper], (times - lower)[:, None])
