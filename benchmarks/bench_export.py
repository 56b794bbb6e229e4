"""Size and time of the demo exports: the demo scene with the demo clip placed in it, as GLB and (with usd-core)
USDZ and USDA; and the README's five-actor scene (sit_down twice, lie_back, walk, reach_table) as GLB and USDZ.

Run: .venv/bin/python benchmarks/bench_export.py [--placement placement.json] [--repeat 5]
Without --placement fixed transforms stand in for the search (the export does not depend on where the bodies are).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from paak.body import pose_clip
from paak.errors import InputError
from paak.io.clips import load_clip
from paak.io.gltf_export import PlacedBody, export_glb, scene_export_meshes
from paak.io.scenes import load_scene_mesh
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, RESOURCES

FIVE = ("sit_down", "sit_down", "lie_back", "walk", "reach_table")  # the README's `paak populate` example


def machine() -> str:
    return f"{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}"


def _writers() -> dict[str, Callable[[Path, list, list[PlacedBody]], None]]:
    """The export of each file suffix: GLB always, USDZ and USDA when usd-core is installed."""
    writers: dict[str, Callable[[Path, list, list[PlacedBody]], None]] = {
        ".glb": lambda path, meshes, bodies: export_glb(path, meshes, bodies, one_animation="populated")}
    try:
        from paak.io.usd_export import export_usd
    except InputError as error:
        print(f"({error}: USD rows left out)")
        return writers
    return writers | {".usdz": export_usd, ".usda": export_usd}


def _timed_export(write: Callable, path: Path, meshes: list, bodies: list[PlacedBody],
                  repeat: int) -> tuple[float, int]:
    """Median seconds of ``repeat`` exports, and the file size in bytes."""
    seconds = []
    for _ in range(repeat):
        started = time.perf_counter()
        write(path, meshes, bodies)
        seconds.append(time.perf_counter() - started)
    return statistics.median(seconds), path.stat().st_size


def _five_actors() -> list[PlacedBody]:
    """The five demo clips side by side, each started 10 frames after the one before."""
    posed = {name: pose_clip(load_clip(RESOURCES / "clips" / f"{name}.npz")) for name in set(FIVE)}
    bodies = []
    for k, name in enumerate(FIVE):
        transform = np.eye(4)
        transform[:3, 3] = (1.0 + 0.8 * k, 1.5, 0.0)
        bodies.append(PlacedBody(f"{name}_{k}", posed[name], transform, start_frame=10 * k))
    return bodies


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--placement", help="a place --json file whose transform to use")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    transform = np.eye(4)
    transform[:3, 3] = (1.5, 1.5, 0.0)
    if args.placement:
        transform = np.asarray(json.loads(Path(args.placement).read_text())["transform"], float)
    print(machine(), "(shared with other engineers' work: times are indicative)")
    body = pose_clip(load_clip(DEMO_CLIP))
    meshes = scene_export_meshes(load_scene_mesh(DEMO_SCENE))
    placed = [PlacedBody(DEMO_CLIP.stem, body, transform)]
    print(f"body: {body.num_frames} frames at {body.fps:g} fps, {body.vertices.shape[1]} vertices, "
          f"{len(body.skeleton.joint_names)} joints; scene: {len(meshes)} objects")
    writers = _writers()
    rows = [("demo (scene + body)", meshes, placed), ("body only", [], placed), ("scene only", meshes, []),
            ("five actors + scene", meshes, _five_actors())]
    print(f"{'export':<22} {'format':<6} {'time s':>7} {'size MB':>8} {'of demo':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for suffix, write in writers.items():
            total = None
            for label, m, b in rows:
                seconds, size = _timed_export(write, Path(folder) / f"out{suffix}", m, b, args.repeat)
                total = total or size
                print(f"{label:<22} {suffix[1:]:<6} {seconds:>7.3f} {size / 1e6:>8.2f} {size / total:>8.1%}")
    per_frame = body.vertices[0].nbytes
    print(f"(one frame of posed vertices as float32 would be {per_frame / 1e6:.2f} MB; "
          f"the skinned body stores the mesh once plus {body.num_frames} keys per joint)")


if __name__ == "__main__":
    main()
