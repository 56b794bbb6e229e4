"""The per-frame weights a placement uses: a method's weights, then the user's overrides."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak.body import BodySequence
from paak.errors import InputError
from paak.interaction import Interactions
from paak.io.json_file import read_json
from paak.keyframes.geometric import LAMBDA_M, LAMBDA_S, GeometricWeights, geometric_weights

METHODS = ("active", "geometric", "uniform")
DEFAULT_METHOD = "active"


@dataclass(frozen=True)
class KeyframeWeights:
    """Per-frame weights of a clip (each [T], T frames at the clip's rate): the method's and those in use."""

    method: str  # "active", "geometric" or "uniform"
    geometric: GeometricWeights
    used: np.ndarray  # [T] the weights the objective uses (before its normalisation to mean 1)
    K_g_hat: np.ndarray | None = None  # [T] the keyframe network's output (active method)
    W_d: np.ndarray | None = None  # [T] BADGE diversity (active method)
    K_a: np.ndarray | None = None  # [T] active keyframe weights (active method)

    @property
    def K_g(self) -> np.ndarray:
        """[T] the geometric keyframe weights."""
        return self.geometric.K_g


def method_weights(
    method: str, body: BodySequence, interactions: Interactions, lambda_s: float = LAMBDA_S, lambda_m: float = LAMBDA_M
) -> KeyframeWeights:
    """The weights of a method: ``uniform`` (POSA-T), ``geometric`` (K_g) or ``active`` (K_a, the default).

    The lambdas shape K_g, and through it the active method's W_d (K_g is its gradient target)."""
    if method not in METHODS:
        raise InputError(None, f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    geometric = geometric_weights(interactions.class_labels, body.joints[:, 0], lambda_s=lambda_s, lambda_m=lambda_m)
    active = None
    if method == "uniform":
        used = np.ones(len(geometric.K_g))
    elif method == "geometric":
        used = geometric.K_g.copy()
    else:
        from paak.keyframes.active import active_weights  # the network is loaded only when it is needed

        active = active_weights(body, interactions, geometric)
        used = active.K_a.copy()
    if used.sum() <= 0:
        used = np.ones(len(used))  # a clip without interactions or motion: nothing to prefer
    return KeyframeWeights(
        method=method, geometric=geometric, used=used,
        K_g_hat=None if active is None else active.K_g_hat,
        W_d=None if active is None else active.W_d,
        K_a=None if active is None else active.K_a,
    )


def with_overrides(weights: KeyframeWeights, used: np.ndarray) -> KeyframeWeights:
    """The same weights with the frames in use replaced (edited by hand or read from a file)."""
    return dataclasses.replace(weights, used=np.asarray(used, float))


def read_keyframes(path: str | Path, base: np.ndarray) -> np.ndarray:
    """Weights from ``{"weights": [...]}`` (one per frame) or ``{"pins": {"frame": w}}`` over ``base``."""
    data = read_json(path)
    frames = len(base)
    if not isinstance(data, dict) or not ({"weights", "pins"} & set(data)):
        raise InputError(path, 'expected an object with "weights" (a list) or "pins" (frame -> weight)')
    if "weights" in data:
        values = data["weights"]
        if not isinstance(values, list) or len(values) != frames:
            got = len(values) if isinstance(values, list) else type(values).__name__
            raise InputError(path, f'"weights" must be a list of {frames} numbers (one per frame), got {got}')
        used = _numbers(path, values)
    else:
        used = np.array(base, float)
        pins = data["pins"]
        if not isinstance(pins, dict):
            raise InputError(path, '"pins" must map frame numbers to weights')
        for key, value in pins.items():
            try:
                frame = int(key)
            except ValueError:
                raise InputError(path, f'pin {key!r} is not a frame number') from None
            if not 0 <= frame < frames:
                raise InputError(path, f"pin frame {frame} is outside the clip's {frames} frames")
            used[frame] = _numbers(path, [value])[0]
    if used.sum() <= 0:
        raise InputError(path, "the weights sum to zero: at least one frame must count")
    return used


def _numbers(path: str | Path, values: list) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, "weights must be numbers") from None
    if not np.isfinite(array).all() or (array < 0).any():
        raise InputError(path, "weights must be finite and not negative")
    return array
