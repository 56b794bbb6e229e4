"""Speed on an idle and on a busy machine, in one run: grids cold and cached, each demo clip's placement, the app.

Run: .venv/bin/python benchmarks/bench_speed.py [--repeats 2] [--no-app]

"Busy" is a helper process this script starts and stops itself, spinning on one core, as another program
beside PAAK Studio would. Each placement is timed with the thread count ``paak.threads`` chooses (the cores
free when the search starts) and, for comparison, with torch on every core whatever the load (the rule before
``paak.threads``). Prints seconds per clip (median of the repeats) and the busy / idle ratios, then the app's
figures from ``benchmarks/bench_app.py`` (run offscreen in its own process, idle and busy): the room drawn after
the process started, Run to result against the command line's placement of the same clip, orbit and playback
frame rates.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path

import torch

from paak import threads
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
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


def app_figures() -> dict[str, float]:
    """The main figures of ``bench_app.py``, run in a process of its own."""
    script = Path(__file__).with_name("bench_app.py")
    out = subprocess.run([sys.executable, str(script), "--seconds", "4"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-app", action="store_true", help="skip the application's figures")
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
    if args.no_app:
        return
    demo = prepare_clip(DEMO_CLIP)
    demo_weights = weigh(demo, "active")
    print(f"\n{'app (bench_app.py)':<34} {'idle':>8} {'busy':>8}")
    figures, command_line = [], []
    for busy in (False, True):
        with Busy() if busy else nullcontext():
            command_line.append(median_seconds(lambda: run_placement(scene, demo, demo_weights), args.repeats))
            figures.append(app_figures())
    rows_app = (("room_drawn_after_start_s", "room drawn after start, s"), ("run_to_result_s", "Run to result, s"),
                ("orbit_fps", "orbit, frames/s"), ("playback_fps", "playback, frames/s"))
    for key, label in rows_app:
        print(f"{label:<34} {figures[0][key]:>8.2f} {figures[1][key]:>8.2f}")
    print(f"{'command line placement, s':<34} {command_line[0]:>8.2f} {command_line[1]:>8.2f}")
    print(f"{'Run to result / command line':<34} {figures[0]['run_to_result_s'] / command_line[0]:>8.2f} "
          f"{figures[1]['run_to_result_s'] / command_line[1]:>8.2f}")


if __name__ == "__main__":
    main()
