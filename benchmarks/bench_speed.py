"""Speed on an idle and on a busy machine, in one run: grids cold and cached, each demo clip's placement, the app.

Run: .venv/bin/python benchmarks/bench_speed.py [--repeats 2] [--before REV] [--no-app]

Cold grids are timed until they are ready and again until their cache file is on disk (it is written behind).
"Busy" is a helper process this script starts and stops itself, spinning on one core, as another program
beside PAAK Studio would. Each placement is timed in a process of its own (grids cached, one untimed placement
first) with the thread count ``paak.threads`` chooses, with this tree's ``paak`` and, given ``--before``, with
that revision's (checked out in a temporary git worktree). Prints seconds per clip (median of the repeats) and
the busy / idle ratios, then the app's figures from ``benchmarks/bench_app.py`` (run offscreen in its own
process, idle and busy): the room drawn after the process started, Run to result against the command line's
placement of the same clip, orbit and playback frame rates.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import ExitStack, nullcontext
from pathlib import Path

import torch

from paak.pipeline import DEMO_CLIP, DEMO_SCENE, prepare_clip, run_placement, weigh
from paak.scene import load_scene, wait_for_cache_writes

CLIPS = ("sit_down", "walk", "reach_table", "lie_back")
ROOT = Path(__file__).resolve().parents[1]
# Run with PYTHONPATH at a paak tree: each clip's median placement seconds as JSON.
PLACEMENTS = """
import json, statistics, sys, time
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.scene import load_scene
clips, repeats = sys.argv[1].split(","), int(sys.argv[2])
scene = load_scene(DEMO_SCENE)
prepared = {name: prepare_clip(RESOURCES / "clips" / f"{name}.npz") for name in clips}
weights = {name: weigh(clip, "active") for name, clip in prepared.items()}
run_placement(scene, prepared[clips[0]], weights[clips[0]])  # one-time loading, untimed
seconds = {}
for name in clips:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run_placement(scene, prepared[name], weights[name])
        times.append(time.perf_counter() - started)
    seconds[name] = statistics.median(times)
print(json.dumps(seconds))
"""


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


def placement_seconds(tree: Path, repeats: int) -> dict[str, float]:
    """Median seconds of each demo clip's placement with the ``paak`` of ``tree``, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    # in the tree: ``python -c`` puts the working folder first on sys.path, before PYTHONPATH
    out = subprocess.run([sys.executable, "-c", PLACEMENTS, ",".join(CLIPS), str(repeats)], env=env, cwd=tree,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


class Worktree:
    """A temporary git worktree of ``revision`` while the block runs."""

    def __init__(self, revision: str) -> None:
        self.revision = revision

    def __enter__(self) -> Path:
        self.path = Path(tempfile.mkdtemp()) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(self.path), self.revision],
                       check=True)
        return self.path

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(self.path)], check=True)


def app_figures() -> dict[str, float]:
    """The main figures of ``bench_app.py``, run in a process of its own."""
    script = Path(__file__).with_name("bench_app.py")
    out = subprocess.run([sys.executable, str(script), "--seconds", "4"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--before", help="also time the placements with this git revision's paak")
    parser.add_argument("--no-app", action="store_true", help="skip the application's figures")
    args = parser.parse_args()
    print(f"{multiprocessing.cpu_count()} cores, torch {torch.__version__} with {torch.get_num_threads()} threads")

    grids = []
    for busy in (False, True):
        with Busy() if busy else nullcontext():
            with tempfile.TemporaryDirectory() as cache:
                started = time.perf_counter()
                load_scene(DEMO_SCENE, cache_dir=cache)
                cold = time.perf_counter() - started
                wait_for_cache_writes()
                on_disk = time.perf_counter() - started
                cached = median_seconds(lambda cache=cache: load_scene(DEMO_SCENE, cache_dir=cache), args.repeats)
            grids.append((cold, on_disk, cached))
    print(f"{'':<22} {'idle':>8} {'busy':>8} {'busy/idle':>10}")
    labels = ("grids, cold", "  cache file on disk", "grids, cached")
    for label, (idle, loaded) in zip(labels, zip(*grids, strict=True), strict=True):
        print(f"{label:<22} {idle:>7.2f}s {loaded:>7.2f}s {loaded / idle:>10.2f}")

    with ExitStack() as stack:
        trees = {"now": ROOT}
        if args.before:
            trees["before"] = stack.enter_context(Worktree(args.before))
        seconds = {}
        for busy in (False, True):
            with Busy() if busy else nullcontext():
                for name, tree in reversed(trees.items()):
                    seconds[name, busy] = placement_seconds(tree, args.repeats)
    print(f"\n{'placement':<22} " + " ".join(f"{'idle ' + name:>11} {'busy ' + name:>11} {'busy/idle':>9}"
                                            for name in reversed(trees)))
    for clip in CLIPS:
        print(f"{clip:<22} " + " ".join(
            f"{seconds[name, False][clip]:>10.2f}s {seconds[name, True][clip]:>10.2f}s "
            f"{seconds[name, True][clip] / seconds[name, False][clip]:>9.2f}" for name in reversed(trees)))
    if args.no_app:
        return
    scene = load_scene(DEMO_SCENE)
    demo = prepare_clip(DEMO_CLIP)
    demo_weights = weigh(demo, "active")
    run_placement(scene, demo, demo_weights)  # one-time loading, untimed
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
