"""Time profiles for changes to a motion: minimum-jerk ramps in and out of stretches of frames, and the blends of a
root's and a held end's offsets over them (``paak.touchup``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def ramp_weights(mask: np.ndarray, ramp_frames: int) -> np.ndarray:
    """[T] 1 on the frames of ``mask``, rising and falling over ``ramp_frames`` frames before and after each
    stretch by the minimum-jerk profile 10s^3 - 15s^4 + 6s^5 (zero velocity and acceleration at both ends)."""
    frames = len(mask)
    inside = np.flatnonzero(mask)
    if not len(inside):
        return np.zeros(frames)
    # Frames from the nearest masked frame: 0 inside, growing outside.
    index = np.arange(frames)
    away = np.abs(index[:, None] - inside[None, :]).min(axis=1).astype(float)
    return minimum_jerk(np.clip(1.0 - away / max(ramp_frames, 1), 0.0, 1.0))


def runs_of(mask: np.ndarray) -> list[slice]:
    """The runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return [slice(int(start), int(stop)) for start, stop in zip(np.flatnonzero(edges == 1),
                                                                np.flatnonzero(edges == -1), strict=True)]


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10s^3 - 15s^4 + 6s^5 over s in [0, 1] (zero velocity and acceleration at both ends)."""
    return s**3 * (10 - 15 * s + 6 * s**2)


def blend(offsets: Sequence[tuple[slice, float | np.ndarray]], frames: int, ramp: int) -> np.ndarray:
    """[T] (or [T, 3] for vector offsets) the root's offsets: each stretch's ramped in and out over ``ramp``
    frames, where ramps overlap their weighted mean (a seat's offset eases in over the last standing frames: the
    root is not planted, and a step between adjacent stretches would be a pop)."""
    shape = np.shape(offsets[0][1]) if offsets else ()
    total, weights = np.zeros((frames, *shape)), np.zeros(frames)
    for stretch, offset in offsets:
        mask = np.zeros(frames, bool)
        mask[stretch] = True
        weight = ramp_weights(mask, ramp)
        total += np.multiply.outer(weight, offset)
        weights += weight
    return total / np.maximum(weights, 1.0).reshape(-1, *[1] * len(shape))


def held_blend(offsets: Sequence[tuple[slice, float]], frames: int, ramp: int) -> np.ndarray:
    """[T] a held end's offsets (a planted foot's, a resting hand's): each stretch's held exactly over its stretch
    (a planted foot's floor does not change height under it: ``blend`` leaking into a stretch from its neighbours
    made the foot rise and sink while planted, the CMU walk's skating 1.3 -> 2.1 cm). Between two stretches less
    than two ramps apart the offset goes from one to the next over the gap (an end's stretches are never adjacent);
    otherwise each ramps out and in over ``ramp`` frames, zero between, by the minimum-jerk profile (as
    ``ramp_weights``)."""
    out = np.zeros(frames)
    pieces = sorted(offsets, key=lambda piece: piece[0].start)
    for stretch, offset in pieces:
        out[stretch] = offset
    for (before, low), (after, high) in zip(pieces, pieces[1:], strict=False):
        if after.start - before.stop < 2 * ramp:
            between = np.arange(before.stop, after.start)
            share = minimum_jerk((between - before.stop + 1) / (after.start - before.stop + 1))
            out[between] = low + share * (high - low)
    for index, (stretch, offset) in enumerate(pieces):
        apart = (index == 0 or stretch.start - pieces[index - 1][0].stop >= 2 * ramp,
                 index == len(pieces) - 1 or pieces[index + 1][0].start - stretch.stop >= 2 * ramp)
        for side, free in zip((-1, 1), apart, strict=True):
            if not free:
                continue
            away = np.arange(1, ramp)
            where = stretch.start - away if side < 0 else stretch.stop - 1 + away
            inside = (where >= 0) & (where < frames)
            out[where[inside]] = minimum_jerk(1 - away[inside] / ramp) * offset
    return out
