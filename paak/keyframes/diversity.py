"""BADGE diversity W_d (design 4.3): gradient embeddings of the frames and k-means++ seeding over them."""

from __future__ import annotations

import numpy as np

from paak.keyframes.network import ClipFeatures, KeyframeNet


def gradient_embeddings(net: KeyframeNet, features: ClipFeatures, K_g: np.ndarray) -> np.ndarray:
    """d l_t / d e[t] [T, embedding] with l_t = (g(x)_t - K_g[t])^2 and g averaged over the windows, in closed
    form (``KeyframeNet.diagonal_slopes``)."""
    embeddings = net.clip_embeddings(features)
    frames = len(embeddings)
    output = np.zeros(frames, np.float32)
    slope = np.zeros_like(embeddings)  # sum over windows of d out_w[t] / d e[t]
    counts = np.zeros(frames, np.float32)
    for start, count, padded, mask in net.windows(embeddings):
        output[start : start + count] += net.head(padded[None], mask[None])[0, :count]
        slope[start : start + count] += net.diagonal_slopes(padded, mask)[:count]
        counts[start : start + count] += 1.0
    # g(x)_t is the mean of the windows' outputs, so its derivative is the mean of their derivatives.
    residual = output / counts - np.asarray(K_g, np.float32)
    return (2.0 * residual[:, None] * slope / counts[:, None]).astype(np.float64)


def badge_scores(embeddings: np.ndarray) -> np.ndarray:
    """W_d [T] in [0, 1]: k-means++ seeding with as many centres as frames, greedy and deterministic.

    The first pick is the largest embedding and scores its squared norm (its distance to a zero
    gradient); every later pick scores its squared distance to the nearest centre picked before it.
    """
    frames = len(embeddings)
    scores = np.zeros(frames)
    if frames == 0:
        return scores
    distance = np.einsum("td,td->t", embeddings, embeddings)  # before any centre: the squared norm
    picked = np.zeros(frames, bool)
    for index in range(frames):
        pick = int(np.argmax(np.where(picked, -1.0, distance)))
        scores[pick] = distance[pick]
        picked[pick] = True
        step = embeddings - embeddings[pick]
        to_pick = np.einsum("td,td->t", step, step)
        distance = to_pick if index == 0 else np.minimum(distance, to_pick)
    peak = scores.max()
    return scores / peak if peak > 0 else scores
