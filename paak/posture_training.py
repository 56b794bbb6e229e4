"""Training the posture forest of ``paak.posture`` on generated clips with authored per-frame postures.

Needs scikit-learn (a training-time dependency; the shipped forest is plain arrays). The corpus is drawn
from one seed over every motion of ``paak.synth`` with furniture heights from low sofas to bar stools, bed
heights, table and counter heights, body shapes and timings; a seeded fifth of it is held out.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak import synth
from paak.body import pose_clip
from paak.io.clips import load_clip
from paak.posture import FEATURE_NAMES, POSTURE_INDEX, POSTURES, Forest, clip_floor, posture_features

DEFAULT_SEED = 20261214
HELD_OUT_FRACTION = 0.2
MOTION_COUNTS: dict[str, int] = {
    "sit_down": 24, "stand_up": 18, "lie_back": 18, "get_up": 12, "walk": 24, "reach": 30, "jump": 20,
    "idle": 12, "crouch": 20, "walk_then_sit": 12, "sit_then_stand": 12, "walk_then_reach": 12,
    "sit_high": 24, "sit_still": 16, "lie_still": 12, "sit_stand_walk": 12,
}
TREES, MAX_DEPTH, MIN_LEAF = 40, 12, 4


@dataclass(frozen=True)
class LabelledClip:
    """One generated clip's features [T, F] and authored postures [T] (indices into POSTURES)."""

    name: str
    features: np.ndarray
    labels: np.ndarray


def _options(motion: str, rng: np.random.Generator) -> dict[str, float]:
    if motion in ("walk", "walk_then_sit", "walk_then_reach"):
        return {"turn": round(float(rng.uniform(-90.0, 90.0)), 1)}
    if motion == "jump":
        return {"height": round(float(rng.uniform(0.1, 0.35)), 3)}
    if motion == "sit_high":
        return {"tuck": round(float(rng.uniform(0.0, 35.0)), 1)}
    return {}


def recipes(seed: int = DEFAULT_SEED) -> list[tuple[str, str, synth.MotionParams, dict[str, float]]]:
    """(name, motion, params, options) of every corpus clip, drawn from one seeded generator."""
    rng = np.random.default_rng(seed)
    out = []
    for motion, count in MOTION_COUNTS.items():
        for index in range(count):
            high = motion == "sit_high"
            params = synth.MotionParams(
                seat_height=round(float(rng.uniform(0.62, 0.85) if high else rng.uniform(0.35, 0.62)), 3),
                bed_height=round(float(rng.uniform(0.3, 0.75)), 3),
                table_height=round(float(rng.uniform(0.6, 1.1)), 3),
                duration_scale=round(float(rng.uniform(0.75, 1.3)), 3),
                heading=round(float(rng.uniform(-np.pi, np.pi)), 4),
                betas=tuple(round(float(b), 3) for b in np.clip(rng.normal(0.0, 0.8, 10), -2.0, 2.0)),
                jitter=0.15,
                seed=int(rng.integers(2**31)),
            )
            out.append((f"{motion}_{index:02d}", motion, params, _options(motion, rng)))
    return out


def labelled_clip(path: str | Path, name: str | None = None) -> LabelledClip:
    """Features and authored postures of a clip file that carries a ``postures`` array (as ``synth`` writes)."""
    clip = load_clip(path)
    with np.load(path) as data:
        authored = data["postures"]
    body = pose_clip(clip)
    vertices, parts = body.sampled_vertices, body.parts[body.sample]
    floor = clip_floor(vertices, body.joints, parts, body.fps)
    features = posture_features(vertices, body.joints, parts, body.fps, floor)
    labels = np.array([POSTURE_INDEX[str(p)] for p in authored[clip.source_frames]])
    return LabelledClip(name or Path(path).stem, features, labels)


def generate(seed: int = DEFAULT_SEED, progress: Callable[[int, int, str], None] | None = None) -> list[LabelledClip]:
    """Every corpus clip generated, posed and measured (about a minute on two cores)."""
    clips = []
    todo = recipes(seed)
    with tempfile.TemporaryDirectory() as folder:
        for index, (name, motion, params, options) in enumerate(todo):
            path = Path(folder) / f"{name}.npz"
            synth.MOTIONS[motion](params, **options).save(path)
            clips.append(labelled_clip(path, name))
            if progress is not None:
                progress(index + 1, len(todo), name)
    return clips


def split(clips: list[LabelledClip], seed: int = DEFAULT_SEED) -> tuple[list[LabelledClip], list[LabelledClip]]:
    """Training and held-out clips: a seeded fifth of every motion held out."""
    rng = np.random.default_rng(seed + 1)
    held = np.zeros(len(clips), bool)
    motions = np.array([clip.name.rsplit("_", 1)[0] for clip in clips])
    for motion in np.unique(motions):
        members = np.flatnonzero(motions == motion)
        held[rng.choice(members, size=max(1, round(HELD_OUT_FRACTION * len(members))), replace=False)] = True
    return [c for c, h in zip(clips, held, strict=True) if not h], [c for c, h in zip(clips, held, strict=True) if h]


def fit(clips: list[LabelledClip], seed: int = DEFAULT_SEED) -> Forest:
    """A random forest on the clips' frames, exported as plain arrays."""
    from sklearn.ensemble import RandomForestClassifier

    features = np.concatenate([clip.features for clip in clips])
    labels = np.concatenate([clip.labels for clip in clips])
    model = RandomForestClassifier(n_estimators=TREES, max_depth=MAX_DEPTH, min_samples_leaf=MIN_LEAF,
                                   class_weight="balanced", random_state=seed, n_jobs=1)
    model.fit(features, labels)
    trees = [estimator.tree_ for estimator in model.estimators_]
    nodes = max(tree.node_count for tree in trees)

    def padded(values: list[np.ndarray], fill: float, dtype: type) -> np.ndarray:
        out = np.full((len(values), nodes, *values[0].shape[1:]), fill, dtype)
        for k, array in enumerate(values):
            out[k, : len(array)] = array
        return out

    value = np.zeros((len(trees), nodes, len(POSTURES)), np.float32)
    for k, tree in enumerate(trees):
        counts = tree.value[:, 0, :]
        value[k, : tree.node_count][:, model.classes_] = counts / counts.sum(axis=1, keepdims=True)
    return Forest(
        feature=padded([np.where(t.children_left < 0, -1, t.feature) for t in trees], -1, np.int16),
        threshold=padded([t.threshold for t in trees], 0.0, np.float32),
        left=padded([np.maximum(t.children_left, 0) for t in trees], 0, np.int32),
        right=padded([np.maximum(t.children_right, 0) for t in trees], 0, np.int32),
        value=value,
        depth=max(tree.max_depth for tree in trees),
        feature_names=FEATURE_NAMES,
    )


def confusion(forest: Forest, clips: list[LabelledClip], fps: float = 30.0) -> np.ndarray:
    """Confusion counts [truth, estimate] over the clips' frames, with the runtime's smoothing."""
    from paak.posture import smooth

    table = np.zeros((len(POSTURES), len(POSTURES)), np.int64)
    for clip in clips:
        estimate = smooth(forest.probabilities(clip.features), fps).argmax(axis=1)
        np.add.at(table, (clip.labels, estimate), 1)
    return table


def confusion_markdown(table: np.ndarray) -> str:
    """A Markdown table: rows the authored posture, per-posture frame accuracy, then the total."""
    lines = ["| authored \\ estimated | " + " | ".join(POSTURES) + " | frames | accuracy |",
             "|---|" + "---:|" * (len(POSTURES) + 2)]
    for index, name in enumerate(POSTURES):
        row = table[index]
        if row.sum() == 0:
            continue
        lines.append(f"| {name} | " + " | ".join(str(v) for v in row)
                     + f" | {row.sum()} | {row[index] / row.sum():.1%} |")
    lines.append(f"| all | | | | | | | | {table.sum()} | {np.trace(table) / max(table.sum(), 1):.1%} |")
    return "\n".join(lines)
