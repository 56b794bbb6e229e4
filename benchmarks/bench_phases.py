"""Where the rigid ``paak place`` spends its time beyond the search: each phase's wall seconds in fresh processes.

Run: .venv/bin/python benchmarks/bench_phases.py [--repeats 3]

The demo sit-down in the demo room with the grids cached, as ``paak place --no-touch-up`` runs it (``paak.jobs``),
each phase timed in the placing process: the imports, the scene (libigl and scipy.sparse imported by the grids'
self-check, the cache read, the check), posing the clip with its interactions, the keyframe weights, the search's
setup, the search and refinement (the ratio's floor, issue 27), the metrics. Prints the median of each phase over
``--repeats`` fresh processes, the interpreter's start and exit included in the process's own wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

PHASES = r"""
import json, sys, time
started = time.perf_counter()
stamps = {}
import numpy
from paak.jobs import open_scene
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, prepare_clip, weigh
from paak.placement import DEFAULT_SETTINGS, place
from paak.metrics import evaluate
stamps["imports"] = time.perf_counter()
scene = open_scene(str(DEMO_SCENE), None, None, None)
stamps["scene"] = time.perf_counter()
prepared = prepare_clip(DEMO_CLIP)
stamps["pose and interactions"] = time.perf_counter()
weights = weigh(prepared, "active")
stamps["keyframe weights"] = time.perf_counter()
result = place(scene, prepared.body, prepared.interactions, weights.used, DEFAULT_SETTINGS)
stamps["search setup, search, refine"] = time.perf_counter()
evaluate(scene, prepared.body, prepared.interactions, result.best.transform)
stamps["metrics"] = time.perf_counter()
seconds, previous = {}, started
for name, stamp in stamps.items():
    seconds[name], previous = stamp - previous, stamp
seconds["of which search and refine"] = result.timings_s["search"] + result.timings_s["refine"]
print(json.dumps(seconds))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    subprocess.run([sys.executable, "-c", PHASES], check=True, capture_output=True)  # the grids cached, untimed
    runs, walls = [], []
    for _ in range(args.repeats):
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", PHASES], check=True, capture_output=True, text=True)
        walls.append(time.perf_counter() - started)
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    for name in runs[0]:
        print(f"{name:<30} {statistics.median(run[name] for run in runs):6.3f} s")
    inside = [sum(value for key, value in run.items() if not key.startswith("of which")) for run in runs]
    rest = statistics.median(wall - phases for wall, phases in zip(walls, inside, strict=True))
    print(f"{'start, exit (the rest)':<30} {rest:6.3f} s")
    print(f"{'the process':<30} {statistics.median(walls):6.3f} s  (median of {args.repeats})")


if __name__ == "__main__":
    main()
