"""Speed on an idle and on a busy machine, in one run: grids cold and cached, each demo clip's placement.

Run: .venv/bin/python benchmarks/bench_speed.py [--repeats 2]

"Busy" is a helper process this script starts and stops itself, spinning on one core, as another program
beside PAAK Studio would. Each placement is timed with the thread count ``paak.threads`` chooses (the cores
free when the search starts) and, for comparison, with torch on every core whatever the load (the rule before
``paak.threads``). Prints seconds per clip (median of the repeats) and the busy / idle ratios.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import tempfile
import time
from collections.abc import Callable
from contextlib import nullcontext

import torch

from paak import threads
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.scene import load_scene

CLIPS = ("sit_down", "walk", "reach_table", "lie_back")


def spin(stop: multiprocessing.synchronize.Event) -> None:
    """Keep one core busy until ``stop`` is set."""
    count = 0
    while not stop.is_set():
        count += 1


class Busy:
    """A spinning helper process while the block runs."""

    def __enter__(self) -> Busy:
        self.stop = multiprocessing.Event()
        self.process = multiprocessing.Process(target=spin, args=(self.stop,), daemon=True)
        self.process.start()
        time.sleep(0.5)  # let it take its core
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.process.join()


def median_seconds(run: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``run()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cores = torch.get_num_threads()
    print(f"{multiprocessing.cpu_count()} cores, torch {torch.__version__} with {cores} threads at most")

    rows = []
    for busy in (False, True):
        with Busy() if busy else nullcontext():
            with tempfile.TemporaryDirectory() as cache:
                cold = median_seconds(lambda cache=cache: load_scene(DEMO_SCENE, cache_dir=cache), 1)
                cached = median_seconds(lambda cache=cache: load_scene(DEMO_SCENE, cache_dir=cache), args.repeats)
            rows.append((busy, "grids, cold", cold, cold))
            rows.append((busy, "grids, cached", cached, cached))
    scene = load_scene(DEMO_SCENE)
    prepared = {name: prepare_clip(RESOURCES / "clips" / f"{name}.npz") for name in CLIPS}
    weights = {name: weigh(clip, "active") for name, clip in prepared.items()}
    run_placement(scene, prepared["walk"], weights["walk"])  # one-time loading, untimed
    every_core = threads.free_cores
    for busy in (False, True):
        with Busy() if busy else nullcontext():
            for name in CLIPS:
                def place(name: str = name) -> object:
                    return run_placement(scene, prepared[name], weights[name])

                threads.free_cores = lambda sample_s=threads.SAMPLE_S: cores
                before = median_seconds(place, args.repeats)
                threads.free_cores = every_core
                after = median_seconds(place, args.repeats)
                rows.append((busy, f"place {name}", before, after))
    threads.free_cores = every_core

    print(f"{'':<22} {'idle: all cores':>15} {'free cores':>10}   {'busy: all cores':>15} {'free cores':>10}"
          f"   {'busy/idle before':>16} {'after':>6}")
    for label in dict.fromkeys(row[1] for row in rows):
        idle = next(r for r in rows if r[1] == label and not r[0])
        loaded = next(r for r in rows if r[1] == label and r[0])
        print(f"{label:<22} {idle[2]:>14.2f}s {idle[3]:>9.2f}s   {loaded[2]:>14.2f}s {loaded[3]:>9.2f}s"
              f"   {loaded[2] / idle[2]:>16.2f} {loaded[3] / idle[3]:>6.2f}")


if __name__ == "__main__":
    main()
