"""Time importing the CMU walk (BVH, 120 fps, 31 joints) and print the retargeting error per SMPL-X joint."""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paak.body import pose_clip  # noqa: E402 (after the sys.path insert)
from paak.body.retarget import import_bvh  # noqa: E402
from paak.io.bvh import read_bvh  # noqa: E402
from paak.joints import BODY_JOINT_NAMES, BODY_PARENTS  # noqa: E402

CMU_WALK = ROOT / "tests" / "data" / "mocap" / "cmu_131_02_start_walk_stop.bvh"
REPEATS = 3


def main() -> None:
    """Print the machine, the parse and import times per second of motion, then the error table."""
    print(f"machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}")
    import_bvh(CMU_WALK)  # the mannequin built once, as in a running program
    parse = min(_seconds(lambda: read_bvh(CMU_WALK)) for _ in range(REPEATS))
    full = min(_seconds(lambda: import_bvh(CMU_WALK)) for _ in range(REPEATS))
    imported = import_bvh(CMU_WALK)
    motion_s = imported.clip.num_frames / imported.clip.fps
    print(f"{CMU_WALK.name}: {motion_s:.2f} s of motion, scale {imported.scale:.4f} m/unit, up {imported.up}")
    print(f"parse {parse * 1000:.0f} ms, import (parse, retarget, resample, floor) {full * 1000:.0f} ms = "
          f"{full / motion_s * 1000:.0f} ms per second of motion")
    joints = pose_clip(imported.clip).joints
    error = np.linalg.norm(joints - imported.targets, axis=-1) * 100
    # Where the bodies' proportions differ, positions drift apart along the chain although every bone points
    # the way its source bone does: the angle between each bone and its source bone tells the two apart.
    parents = np.array([max(parent, 0) for parent in BODY_PARENTS])
    ours, theirs = joints - joints[:, parents], imported.targets - imported.targets[:, parents]
    cosine = (ours * theirs).sum(-1) / np.maximum(np.linalg.norm(ours, axis=-1) * np.linalg.norm(theirs, axis=-1), 1e-9)
    angle = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    print(f"{'joint':<15} {'source':<14} {'mean cm':>8} {'max cm':>8} {'bone deg':>8}")
    for index, (name, source) in enumerate(zip(BODY_JOINT_NAMES, imported.sources, strict=True)):
        bone = f"{angle[:, index].mean():>8.1f}" if BODY_PARENTS[index] >= 0 else f"{'':>8}"
        print(f"{name:<15} {source or '(between)':<14} {error[:, index].mean():>8.2f} {error[:, index].max():>8.2f} "
              f"{bone}")


def _seconds(run) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
