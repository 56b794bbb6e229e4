"""Ablation of the keyframe weights: uniform (POSA-T), geometric K_g and active K_a in the demo scene.

Run: .venv/bin/python benchmarks/bench_ablation.py [--generated 8]   (the tables end up in docs/active_keyframes.md)
Places every demo clip and a few held-out corpus clips (regenerated from paak/resources/keyframes/split.json).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from paak.classes import CLASS_INDEX, CLASS_NAMES, FLOOR_CLASSES, HAND_SUPPORT_CLASSES, LIE_CLASSES, SEAT_CLASSES, VOID
from paak.corpus import recipe_named
from paak.interaction import Interactions
from paak.keyframes import geometric_weights
from paak.keyframes.active import active_weights
from paak.metrics import evaluate
from paak.pipeline import DEMO_SCENE, RESOURCES, PreparedClip, prepare_clip
from paak.placement import place
from paak.scene import Scene, load_scene
from paak.transforms import transform_points

METHODS = ("uniform", "geometric", "active")
SPLIT = RESOURCES / "keyframes" / "split.json"
NEAR = 0.05  # metres: a contact vertex this close to a surface touches it


def target_classes(interactions: Interactions) -> tuple[str, tuple[str, ...], np.ndarray]:
    """The clip's interaction (its dominant contact class, floor if none), the scene classes that afford it,
    and the contact mask [T, M] of that interaction."""
    labels = interactions.class_labels
    mode = geometric_weights(labels, np.zeros((len(labels), 3))).dominant_class
    if mode == VOID:
        return "floor", FLOOR_CLASSES, labels == CLASS_INDEX["floor"]
    name = CLASS_NAMES[mode]
    for group in (LIE_CLASSES if name == "bed" else SEAT_CLASSES, HAND_SUPPORT_CLASSES):
        if name in group:
            return name, group, labels == mode
    return name, (name,), labels == mode


def interaction_success(scene: Scene, prepared: PreparedClip, transform: np.ndarray) -> float:
    """Fraction of the interaction's contact vertices that touch a scene surface of an affording class."""
    _, classes, mask = target_classes(prepared.interactions)
    if not mask.any():
        return float("nan")
    points = transform_points(prepared.body.sampled_vertices[mask], transform)
    near = np.abs(scene.sdf_at(points)) <= NEAR
    affords = np.isin(scene.class_at(points), [CLASS_INDEX[name] for name in classes])
    return float((near & affords).mean())


def method_weights(method: str, prepared: PreparedClip) -> np.ndarray:
    """The weights a method hands the placement (uniform if a method has nothing to prefer)."""
    geometric = geometric_weights(prepared.interactions.class_labels, prepared.body.joints[:, 0])
    if method == "geometric":
        weights = geometric.K_g
    elif method == "active":
        weights = active_weights(prepared.body, prepared.interactions, geometric).K_a
    else:
        weights = np.ones(len(geometric.K_g))
    return weights if weights.sum() > 0 else np.ones(len(weights))


def clips(generated: int, folder: Path) -> list[Path]:
    """The demo clips and the first held-out corpus clips of distinct motions, written to ``folder``."""
    paths = sorted((RESOURCES / "clips").glob("*.npz"))
    seen: set[str] = set()
    for name in json.loads(SPLIT.read_text())["held_out"]:
        recipe = recipe_named(name)
        if recipe.motion in seen or len(seen) >= generated:
            continue
        seen.add(recipe.motion)
        recipe.generate().save(folder / f"{name}.npz")
        paths.append(folder / f"{name}.npz")
    return paths


def main() -> None:
    """Print per clip and per method metrics, then markdown tables of them and of the means per method."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--generated", type=int, default=8, help="held-out corpus clips (one per motion)")
    args = parser.parse_args()
    scene = load_scene(DEMO_SCENE)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for path in clips(args.generated, Path(folder)):
            prepared = prepare_clip(path)
            interaction = target_classes(prepared.interactions)[0]
            for method in METHODS:
                started = time.perf_counter()
                weights = method_weights(method, prepared)
                result = place(scene, prepared.body, prepared.interactions, weights)
                seconds = time.perf_counter() - started
                metrics = evaluate(scene, prepared.body, prepared.interactions, result.best.transform)
                success = interaction_success(scene, prepared, result.best.transform)
                row = (path.stem, interaction, method, success, metrics.non_collision, metrics.contact,
                       metrics.semantic_match, seconds)
                rows.append(row)
                print("{:<22} {:<6} {:<9} success {:.3f} non-coll {:.3f} contact {:.3f} semantic {:.3f} "
                      "{:.1f} s".format(*row), flush=True)
    lines = ["| clip | interaction | method | success | non-collision | contact | semantic | time (s) |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    lines += ["| {} | {} | {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.1f} |".format(*row) for row in rows]
    summary = ["| method | success (mean) | success >= 0.5 | non-collision | contact | semantic | time (s) |",
               "|---|---:|---:|---:|---:|---:|---:|"]
    for method in METHODS:
        own = np.array([row[3:] for row in rows if row[2] == method], float)
        success = own[:, 0]
        summary.append(f"| {method} | {np.nanmean(success):.3f} | {int(np.nansum(success >= 0.5))}/{len(success)} | "
                       + " | ".join(f"{value:.3f}" for value in own[:, 1:4].mean(axis=0))
                       + f" | {own[:, 4].mean():.1f} |")
    print("\n".join(summary) + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
