"""The end-to-end steps the command line and the application share: prepare, weigh, place, report."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paak import __version__
from paak.body import BodySequence, pose_clip
from paak.interaction import Interactions, estimate_interactions
from paak.io.clips import Clip
from paak.keyframes.geometric import LAMBDA_M, LAMBDA_S
from paak.keyframes.weights import KeyframeWeights, method_weights, read_keyframes, with_overrides
from paak.readers import read_clip
from paak.resources import resource
from paak.transforms import transform_points

# ``run_placement`` imports the search (paak.placement's objective and search modules), the metrics and
# the touch-up where they are used, so that preparing and weighing a clip (``paak info``, ``paak weights``) and the
# application's first frame do without them.
if TYPE_CHECKING:
    from paak.metrics import Metrics
    from paak.placement import Obstacle, Progress, SearchResult, SearchSettings
    from paak.scene import Scene
    from paak.touchup import TouchUpReport

RESOURCES = resource()
DEMO_SCENE = RESOURCES / "demo" / "living_room.glb"
DEMO_CLIP = RESOURCES / "clips" / "sit_down.npz"


@dataclass(frozen=True)
class PreparedClip:
    """A clip posed on its body with its interaction estimate."""

    clip: Clip
    body: BodySequence
    interactions: Interactions
    timings_s: dict[str, float]


@dataclass(frozen=True)
class PlacementOutcome:
    """A placement run: the weights it used, the search result, the best candidate's metrics, seconds spent."""

    weights: KeyframeWeights
    result: SearchResult
    metrics: Metrics
    timings_s: dict[str, float]  # "search", "refine"

    @property
    def transform(self) -> np.ndarray:
        """[4, 4] the best candidate's clip -> world matrix."""
        return self.result.best.transform


def prepare_clip(path: str | Path, body_model: str | Path | None = None) -> PreparedClip:
    """Load, pose and estimate interactions for a clip file."""
    started = time.perf_counter()
    clip = read_clip(path)
    body = pose_clip(clip, body_model)
    loaded = time.perf_counter()
    interactions = estimate_interactions(body)
    done = time.perf_counter()
    return PreparedClip(clip, body, interactions, {"load": loaded - started, "interactions": done - loaded})


def weigh(
    prepared: PreparedClip,
    method: str,
    keyframes: str | Path | None = None,
    lambda_s: float = LAMBDA_S,
    lambda_m: float = LAMBDA_M,
) -> KeyframeWeights:
    """The method's weights (K_g with the given lambdas), overridden by a keyframes file when one is given."""
    weights = method_weights(method, prepared.body, prepared.interactions, lambda_s=lambda_s, lambda_m=lambda_m)
    if keyframes is not None:
        weights = with_overrides(weights, read_keyframes(keyframes, weights.used))
    return weights


def run_placement(
    scene: Scene,
    prepared: PreparedClip,
    weights: KeyframeWeights,
    settings: SearchSettings | None = None,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    obstacles: Sequence[Obstacle] = (),
    start_frame: int = 0,
) -> PlacementOutcome:
    """Search the placement (``settings`` default: ``paak.placement.DEFAULT_SETTINGS``; clear of ``obstacles``,
    the actors placed before, with the clip starting at scene frame ``start_frame``) and measure it."""
    from paak.metrics import evaluate
    from paak.placement import DEFAULT_SETTINGS, place

    result = place(scene, prepared.body, prepared.interactions, weights.used,
                   DEFAULT_SETTINGS if settings is None else settings, progress, cancel, obstacles, start_frame)
    metrics = evaluate(scene, prepared.body, prepared.interactions, result.best.transform)
    return PlacementOutcome(weights, result, metrics, dict(result.timings_s))


def touch_up_placement(scene: Scene, prepared: PreparedClip, transform: np.ndarray, metrics: Metrics | None = None,
                       body_model: str | Path | None = None) -> tuple[PreparedClip, TouchUpReport]:
    """The placed clip touched up (``paak.touchup``): the fitted clip and body with the clip's interaction
    estimate (what the clip expects does not change), and what changed (``metrics``: the placement's, measured
    again when None)."""
    from paak.touchup import touch_up

    started = time.perf_counter()
    fitted = touch_up(scene, prepared.clip, prepared.body, prepared.interactions, transform, metrics, body_model)
    timings = {**prepared.timings_s, "touch_up": time.perf_counter() - started}
    return PreparedClip(fitted.clip, fitted.body, prepared.interactions, timings), fitted.report


def touch_up_record(prepared: PreparedClip, report: TouchUpReport) -> dict:
    """The ``touch_up`` of ``place --json``: the report and, when applied, the fitted motion (body pose [T, 66]
    and root translation [T, 3] in the clip's frame) that ``export-bvh`` writes."""
    record = report.as_dict()
    if report.applied:
        poses, trans, _ = prepared.clip.parameters()
        record["motion"] = {"body_pose": np.round(poses[:, :66], 6).tolist(), "trans": np.round(trans, 6).tolist()}
    return record


def touched_up_clip(placement_path: str | Path, clip: Clip) -> Clip:
    """The clip with a placement record's touched-up motion when it has one (``place --touch-up``), else as is."""
    from paak.errors import InputError
    from paak.io.json_file import read_json

    motion = read_json(placement_path).get("touch_up", {}).get("motion")
    if motion is None:
        return clip
    poses, trans, _ = clip.parameters()
    try:
        body_pose, root = np.asarray(motion["body_pose"], np.float32), np.asarray(motion["trans"], np.float32)
    except (KeyError, TypeError, ValueError):
        raise InputError(placement_path, '"touch_up" "motion" needs "body_pose" and "trans" arrays') from None
    if body_pose.shape != (len(poses), 66) or root.shape != (len(poses), 3):
        raise InputError(placement_path, f'"touch_up" motion has shapes {body_pose.shape} and {root.shape}, '
                                         f"expected ({len(poses)}, 66) and ({len(poses)}, 3) for the clip")
    poses = poses.copy()
    poses[:, :66] = body_pose
    return replace(clip, poses=poses, trans=root)


def placed_vertices(body: BodySequence, transform: np.ndarray) -> np.ndarray:
    """The full-resolution body [T, N, 3] in the world frame."""
    return transform_points(body.vertices, transform).astype(np.float32)


def placement_record(scene_path: str | Path, prepared: PreparedClip, outcome: PlacementOutcome,
                     timings_s: dict[str, float]) -> dict:
    """The ``place --json`` document of design 5."""
    best = outcome.result.best
    return {
        "version": __version__,
        "scene": str(scene_path),
        "clip": prepared.clip.path,
        "method": outcome.weights.method,
        "frames": prepared.clip.source_frames.tolist(),
        "fps": prepared.clip.fps,
        "transform": best.transform.tolist(),
        "translation": best.translation.tolist(),
        "yaw_deg": best.yaw_deg,
        "energy": best.energy,
        "candidates": [
            {"translation": c.translation.tolist(), "yaw_deg": c.yaw_deg, "energy": c.energy}
            for c in outcome.result.candidates
        ],
        "weights": {
            "K_g": outcome.weights.K_g.tolist(),
            "K_a": None if outcome.weights.K_a is None else outcome.weights.K_a.tolist(),
            "used": outcome.weights.used.tolist(),
        },
        "metrics": outcome.metrics.as_dict(),
        "timings_s": timings_s,
    }
