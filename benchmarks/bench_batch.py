"""``paak batch`` throughput: jobs per minute with 1 and 2 workers, and with the grids shared or not.

Run: .venv/bin/python benchmarks/bench_batch.py [--jobs 12] [--sharing-jobs 4]

Every run starts its own local Ray instance and is timed whole (start-up, scene tasks, jobs, shutdown), as
``paak batch`` runs. The worker comparison runs the same manifest (``--jobs`` placements of walk_short and
sit_down over the demo room and the bedroom, seeds 0, 1, ...) on 1 and 2 workers with the grids already in the
on-disk cache. The sharing comparison runs ``--sharing-jobs`` jobs on 2 workers four ways: from an empty grid
cache, shared through the object store (each room's grids built once, by one task) or not shared with the on-disk
cache off (every job builds its room's grids); with the grids in the on-disk cache, shared (one task per room reads
them, the jobs map them from the object store) or not (every job reads them from disk, as from a shared path).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from paak.batch import BatchOptions, Job, run_batch
from paak.grid_cache import wait_for_cache_writes
from paak.pipeline import DEMO_SCENE, RESOURCES
from paak.scene import load_scene

ROOMS = (str(DEMO_SCENE), str(RESOURCES / "rooms" / "bedroom.glb"))
CLIPS = (str(RESOURCES / "validation" / "clips" / "walk_short.npz"), str(RESOURCES / "clips" / "sit_down.npz"))


def manifest(count: int) -> list[Job]:
    """``count`` place jobs alternating rooms and clips."""
    return [Job(f"job{k:02d}", ROOMS[k % 2], (CLIPS[(k // 2) % 2],), seed=k) for k in range(count)]


def timed_run(jobs: list[Job], workers: int, share_grids: bool, cache_dir: Path) -> tuple[float, float]:
    """Jobs per minute of one batch into a fresh output folder, with the grid cache at ``cache_dir``, and the mean
    seconds of a job in its worker."""
    os.environ["PAAK_CACHE_DIR"] = str(cache_dir)  # the local Ray instance's workers inherit it
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as out:
        started = time.perf_counter()
        summary = run_batch(jobs, BatchOptions(out=Path(out), workers=workers, share_grids=share_grids,
                                               show_progress=False))
        seconds = time.perf_counter() - started
    failed = [r for r in summary.results if not r.ok]
    if failed:
        raise SystemExit(f"bench_batch: {failed[0].id} failed: {failed[0].reason}")
    return 60 * len(jobs) / seconds, sum(r.timings_s["total"] for r in summary.results) / len(jobs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=12, help="jobs of the 1- and 2-worker runs")
    parser.add_argument("--sharing-jobs", type=int, default=4, help="jobs of each grid-sharing run")
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-grids-") as scratch:
        warm = Path(scratch) / "warm"
        for room in ROOMS:
            load_scene(room, cache_dir=warm)
        wait_for_cache_writes()
        jobs = manifest(args.jobs)
        one = timed_run(jobs, 1, True, warm)
        two = timed_run(jobs, 2, True, warm)
        rows += [(f"{args.jobs} jobs, 1 worker, grids cached", one),
                 (f"{args.jobs} jobs, 2 workers, grids cached", two)]
        sharing = manifest(args.sharing_jobs)
        no_cache = Path(scratch) / "not-a-folder"
        no_cache.write_text("")  # a cache under a file cannot be written: every load builds the grids
        rows += [
            (f"{args.sharing_jobs} jobs, 2 workers, shared, cold", timed_run(sharing, 2, True, Path(scratch) / "cold")),
            (f"{args.sharing_jobs} jobs, 2 workers, not shared, no disk cache",
             timed_run(sharing, 2, False, no_cache / "grids")),
            (f"{args.sharing_jobs} jobs, 2 workers, shared, warm disk cache", timed_run(sharing, 2, True, warm)),
            (f"{args.sharing_jobs} jobs, 2 workers, not shared, warm disk cache", timed_run(sharing, 2, False, warm)),
        ]
    print(f"{'run':<52} {'jobs/min':>9} {'s/job in a worker':>18}")
    for name, (rate, job_seconds) in rows:
        print(f"{name:<52} {rate:>9.1f} {job_seconds:>18.1f}")
    print(f"2 workers / 1 worker: {two[0] / one[0]:.2f}x; load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
