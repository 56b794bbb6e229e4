"""Time loading, posing and estimating interactions for each demo clip.

Run: .venv/bin/python benchmarks/bench_interactions.py
"""

from __future__ import annotations

import time

from paak.body import pose_clip
from paak.interaction import estimate_interactions
from paak.io.clips import load_clip
from paak.pipeline import RESOURCES

CLIPS = ("sit_down", "lie_back", "walk", "reach_table")
REPEATS = 5


def main() -> None:
    pose_clip(load_clip(RESOURCES / "clips" / "walk.npz"))  # the one-off sample computation, not per clip
    print(f"{'clip':<12} {'frames':>6} {'load ms':>8} {'pose ms':>8} {'interactions ms':>16}")
    for name in CLIPS:
        path = RESOURCES / "clips" / f"{name}.npz"
        load = pose = estimate = float("inf")
        for _ in range(REPEATS):
            started = time.perf_counter()
            clip = load_clip(path)
            loaded = time.perf_counter()
            body = pose_clip(clip)
            posed = time.perf_counter()
            estimate_interactions(body)
            done = time.perf_counter()
            load, pose, estimate = min(load, loaded - started), min(pose, posed - loaded), min(estimate, done - posed)
        print(f"{name:<12} {clip.num_frames:>6} {load * 1e3:>8.1f} {pose * 1e3:>8.1f} {estimate * 1e3:>16.1f}")


if __name__ == "__main__":
    main()
