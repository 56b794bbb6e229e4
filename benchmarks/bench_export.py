"""Size and time of the demo GLB export: the demo scene with the demo clip placed in it.

Run: .venv/bin/python benchmarks/bench_export.py [--placement placement.json] [--repeat 5]
Without --placement a fixed transform stands in for the search (the export does not depend on where the body is).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from paak.body import pose_clip
from paak.io.clips import load_clip
from paak.io.gltf_export import PlacedBody, export_glb, scene_export_meshes
from paak.io.scenes import load_scene_mesh
from paak.pipeline import DEMO_CLIP, DEMO_SCENE


def machine() -> str:
    return f"{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}"


def _timed_export(path: Path, meshes: list, bodies: list[PlacedBody], repeat: int) -> tuple[float, int]:
    """Median seconds of ``repeat`` exports, and the file size in bytes."""
    seconds = []
    for _ in range(repeat):
        started = time.perf_counter()
        export_glb(path, meshes, bodies)
        seconds.append(time.perf_counter() - started)
    return statistics.median(seconds), path.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--placement", help="a place --json file whose transform to use")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    transform = np.eye(4)
    transform[:3, 3] = (1.5, 1.5, 0.0)
    if args.placement:
        transform = np.asarray(json.loads(Path(args.placement).read_text())["transform"], float)
    print(machine())
    body = pose_clip(load_clip(DEMO_CLIP))
    meshes = scene_export_meshes(load_scene_mesh(DEMO_SCENE))
    placed = [PlacedBody(DEMO_CLIP.stem, body, transform)]
    print(f"body: {body.num_frames} frames at {body.fps:g} fps, {body.vertices.shape[1]} vertices, "
          f"{len(body.skeleton.joint_names)} joints; scene: {len(meshes)} objects")
    with tempfile.TemporaryDirectory() as folder:
        rows = [("demo (scene + body)", meshes, placed), ("body only", [], placed), ("scene only", meshes, [])]
        results = {label: _timed_export(Path(folder) / "out.glb", m, b, args.repeat) for label, m, b in rows}
    total = results["demo (scene + body)"][1]
    print(f"{'export':<22} {'time s':>7} {'size MB':>8} {'share':>6}")
    for label, (seconds, size) in results.items():
        print(f"{label:<22} {seconds:>7.3f} {size / 1e6:>8.2f} {size / total:>6.1%}")
    per_frame = body.vertices[0].nbytes
    print(f"(one frame of posed vertices as float32 would be {per_frame / 1e6:.2f} MB; "
          f"the skinned body stores the mesh once plus {body.num_frames} keys per joint)")


if __name__ == "__main__":
    main()
