"""Speed on an idle and on a busy machine, in one run: the whole commands against their floors, grids cold and
cached, each demo clip's placement, the app.

Run: .venv/bin/python benchmarks/bench_speed.py [--repeats 2] [--before REV] [--no-app] [--commands-only]

The commands (issue 27): ``paak place`` (the demo sit-down in the demo room, grids cached), ``paak weights`` and
``paak info`` on the same clip, each timed from start to exit in a fresh process, with its floor measured in the
same run: for ``place`` its own search + refine (``timings_s`` of its ``--json``), for ``weights`` and ``info`` a
fresh interpreter importing numpy and scipy.spatial. Prints the medians of the repeats (the trees alternating,
so a change in the machine's load reaches both alike), the ratios and the placing process's peak memory, with
this tree's ``paak`` and, given ``--before``, with that revision's (checked out in a temporary git worktree), each
tree's modules compiled first (as ``make setup`` and pip leave them: this machine sets PYTHONDONTWRITEBYTECODE).

Cold grids are timed until they are ready and again until their cache file is on disk (it is written behind).
"Busy" is a helper process this script starts and stops itself, spinning on one core, as another program
beside PAAK Studio would. Each placement is timed in a process of its own (grids cached, one untimed placement
first). Prints seconds per clip (median of the repeats) and the busy / idle ratios, then the app's figures from
``benchmarks/bench_app.py`` (run offscreen in its own process, idle and busy): the room drawn after the process
started, Run to result against the command line's placement of the same clip, orbit and playback frame rates.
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

from paak.grid_cache import wait_for_cache_writes
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, prepare_clip, run_placement, weigh
from paak.scene import load_scene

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


# Run with PYTHONPATH and the working folder at a paak tree: the command line with the given arguments.
PAAK = "import sys; from paak.cli import main; sys.exit(main(sys.argv[1:]))"
FLOOR = "import numpy, scipy.spatial"
COMMAND_CLIP = DEMO_CLIP
# issue 27: at most this many times the floor; "place rigid" is ``paak place --no-touch-up`` (the touch-up, on by
# default since issue 26, came after the issue: a tree without it places rigidly by default)
TARGETS = {"place": 1.6, "place rigid": 1.6, "weights": 2.0, "info": 2.0}
MEMORY_TARGET_GB = 0.5


def run_timed(arguments: list[str], tree: Path) -> tuple[float, float]:
    """Wall seconds from start to exit of ``python arguments`` in ``tree``, and the process's peak memory (GB)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, *arguments], env=env, cwd=tree, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    error = process.stderr.read().decode() if process.stderr else ""
    if process.returncode:
        raise RuntimeError(f"{arguments} in {tree} failed: {error.strip().splitlines()[-1:]}")
    return seconds, usage.ru_maxrss / 1e6  # kilobytes on Linux


def command_figures(tree: Path, out: Path) -> dict[str, float]:
    """One round of the three commands and their floors with the ``paak`` of ``tree``."""
    json_out = out / "placement.json"
    figures = {}
    rigid = ["--no-touch-up"] if "touch-up" in (tree / "paak" / "cli.py").read_text() else []
    for name, flags in (("place", []), ("place rigid", rigid)):
        figures[name], figures[f"{name}_memory_gb"] = run_timed(
            ["-c", PAAK, "place", str(DEMO_SCENE), str(COMMAND_CLIP), "--json", str(json_out), *flags], tree)
        timings = json.loads(json_out.read_text())["timings_s"]
        figures[f"{name}_floor"] = timings["search"] + timings["refine"]
        figures[f"{name}_touch_up"] = timings.get("touch_up", 0.0)
    figures["weights"] = run_timed(["-c", PAAK, "weights", str(COMMAND_CLIP)], tree)[0]
    figures["info"] = run_timed(["-c", PAAK, "info", str(COMMAND_CLIP)], tree)[0]
    figures["weights_floor"] = figures["info_floor"] = run_timed(["-c", FLOOR], tree)[0]
    return figures


def print_commands(trees: dict[str, Path], repeats: int) -> None:
    """The commands' seconds, floors and ratios (medians of ``repeats`` alternating rounds), per tree."""
    rounds: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as out:
        for tree in trees.values():  # compiled as an install is, grids cached and files read once before timing
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "paak")], check=True)
            run_timed(["-c", PAAK, "place", str(DEMO_SCENE), str(COMMAND_CLIP), "--json", str(Path(out) / "x.json")],
                      tree)
        for _ in range(repeats):
            for name, tree in trees.items():
                rounds[name].append(command_figures(tree, Path(out)))
    load = os.getloadavg()
    print(f"whole commands, start to exit (median of {repeats}; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} after):")
    print(f"{'command':<12} " + " ".join(f"{name + ' s':>9} {'floor s':>8} {'ratio':>6}" for name in trees)
          + f" {'target':>7}")
    for command, target in TARGETS.items():
        cells = []
        for name in trees:
            wall = statistics.median(r[command] for r in rounds[name])
            floor = statistics.median(r[f"{command}_floor"] for r in rounds[name])
            ratio = statistics.median(r[command] / r[f"{command}_floor"] for r in rounds[name])
            cells.append(f"{wall:>9.2f} {floor:>8.2f} {ratio:>6.2f}")
        print(f"{command:<12} " + " ".join(cells) + f" {'<= ' + format(target, 'g'):>7}")
    print(f"{'touch-up s':<12} " + " ".join(
        f"{statistics.median(r['place_touch_up'] for r in rounds[name]):>9.2f} {'':>8} {'':>6}" for name in trees))
    print(f"{'memory GB':<12} " + " ".join(f"{max(r['place_memory_gb'] for r in rounds[name]):>9.2f} {'':>8} {'':>6}"
                                          for name in trees) + f" {'< ' + format(MEMORY_TARGET_GB, 'g'):>7}")
    print("(place's floor: its own search + refine, with the touch-up on by default and without it (rigid); "
          "touch-up s: its own time in the default place; weights' and info's floor: a fresh interpreter importing "
          "numpy and scipy.spatial; memory: the default place's peak)\n")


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
    parser.add_argument("--commands-only", action="store_true", help="only the whole commands against their floors")
    args = parser.parse_args()
    print(f"{multiprocessing.cpu_count()} cores, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with ExitStack() as stack:
        trees = {"now": ROOT}
        if args.before:
            trees["before"] = stack.enter_context(Worktree(args.before))
        print_commands(trees, args.repeats)
    if args.commands_only:
        return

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
