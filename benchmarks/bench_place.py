"""Time and measure the placement of every demo clip in the demo scene, per method.

Run: .venv/bin/python benchmarks/bench_place.py [--methods uniform geometric active]

Columns in seconds: prepare (load, pose, interactions), weights, first (Run to the first candidate a
progress callback receives), search (grid and local scoring), refine, metrics, total (all of them).
The scene grids are built (or read from the cache) once before timing, as the targets assume.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.scene import load_scene

CLIPS = ("sit_down", "lie_back", "walk", "reach_table")


def machine() -> str:
    model = "unknown cpu"
    try:
        with open("/proc/cpuinfo") as info:
            model = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{platform.node()}: {os.cpu_count()} cores, {model}, Python {platform.python_version()}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--methods", nargs="+", default=["uniform", "geometric", "active"])
    args = parser.parse_args()
    print(machine())
    started = time.perf_counter()
    scene = load_scene(DEMO_SCENE)
    print(f"scene grids {scene.sdf.shape} ready in {time.perf_counter() - started:.2f} s")
    header = (f"{'clip':<12} {'method':<10} {'frames':>6} {'prepare':>8} {'weights':>7} {'first':>6} {'search':>7} "
              f"{'refine':>7} {'metrics':>7} {'total':>6} {'non-coll':>8} {'contact':>7} {'semantic':>8} {'foot':>5} "
              f"{'pass':>5}  "
              f"where")
    print(header)
    for name in CLIPS:
        for method in args.methods:
            begin = time.perf_counter()
            prepared = prepare_clip(RESOURCES / "clips" / f"{name}.npz")
            weighed = time.perf_counter()
            weights = weigh(prepared, method)
            placing, first = time.perf_counter(), []

            def note_first(_, placing=placing, first=first) -> None:
                first or first.append(time.perf_counter() - placing)

            outcome = run_placement(scene, prepared, weights, progress=note_first)
            done = time.perf_counter()
            total = done - begin
            metrics = done - placing - outcome.timings_s["search"] - outcome.timings_s["refine"]
            m = outcome.metrics
            prepare = sum(prepared.timings_s.values())
            best = outcome.result.best
            pelvis = (best.transform[:3, :3] @ prepared.body.joints[:, 0].T).T + best.transform[:3, 3]
            where = scene.mesh.object_names[_nearest_object(scene, pelvis[weights.used.argmax()])]
            print(f"{name:<12} {method:<10} {prepared.clip.num_frames:>6} {prepare:>8.2f} {placing - weighed:>7.2f} "
                  f"{first[0]:>6.2f} {outcome.timings_s['search']:>7.2f} {outcome.timings_s['refine']:>7.2f} "
                  f"{metrics:>7.2f} {total:>6.2f} "
                  f"{m.non_collision:>8.3f} {m.contact:>7.3f} {m.semantic_match:>8.3f} {m.foot_floor:>5.2f} "
                  f"{m.pass_through:>5.2f}  "
                  f"{where}")


def _nearest_object(scene, point) -> int:
    """The object whose surface is nearest the point (to name where the keyframe pelvis landed)."""
    import numpy as np

    mesh = scene.mesh
    centres = mesh.vertices[mesh.faces].mean(axis=1)
    below = centres[:, 2] <= point[2] + 0.05
    distance = np.linalg.norm(centres - point, axis=1) + np.where(below, 0.0, 10.0)
    return int(mesh.face_object[distance.argmin()])


if __name__ == "__main__":
    main()
