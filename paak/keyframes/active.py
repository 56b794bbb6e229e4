"""Active keyframe weights K_a (paper eq. 5): the network's K_g_hat plus the BADGE diversity W_d."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paak.body import BodySequence
from paak.interaction import Interactions
from paak.keyframes.diversity import badge_scores, gradient_embeddings
from paak.keyframes.geometric import GeometricWeights
from paak.keyframes.network import KeyframeNet, clip_features, load_network

LAMBDA_G = 1.0
LAMBDA_B = 1.0


@dataclass(frozen=True)
class ActiveWeights:
    """The network's estimate of K_g, the diversity term and their combination K_a (max 1)."""

    K_g_hat: np.ndarray  # [T]
    W_d: np.ndarray  # [T] in [0, 1]
    K_a: np.ndarray  # [T] in [0, 1]


def combine(K_g_hat: np.ndarray, W_d: np.ndarray, lambda_g: float = LAMBDA_G, lambda_b: float = LAMBDA_B) -> np.ndarray:
    """K_a = lambda_g * K_g_hat + lambda_b * W_d, scaled to max 1 (the regression may dip below 0: clipped)."""
    K_a = lambda_g * np.clip(K_g_hat, 0.0, None) + lambda_b * W_d
    peak = K_a.max(initial=0.0)
    return K_a / peak if peak > 0 else np.zeros_like(K_a)


def active_weights(
    body: BodySequence, interactions: Interactions, geometric: GeometricWeights, model: KeyframeNet | None = None
) -> ActiveWeights:
    """K_g_hat, W_d and K_a of a clip; ``model`` defaults to the shipped network (numpy, no torch)."""
    net = model if model is not None else load_network()
    features = clip_features(body, interactions)
    K_g_hat = net(features).astype(np.float64)
    W_d = badge_scores(gradient_embeddings(net, features, geometric.K_g))
    return ActiveWeights(K_g_hat=K_g_hat, W_d=W_d, K_a=combine(K_g_hat, W_d))
