"""The view's cost per frame: Open3D's offscreen renderer on the demo room, by resolution, shadows and post-processing.

Run: .venv/bin/python benchmarks/bench_render.py [--frames 8]

Each setting in a fresh process (one renderer size per process, as the app's render process has): the median
seconds of ``render_to_image`` over an orbit of the camera, the scene as the app draws it (``app.drawing``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SETTINGS = (  # (width, height, lighting profile, post-processing)
    (1106, 636, "SOFT_SHADOWS", True),  # the app's view in bench_app.py's 1400 x 900 window
    (1106, 636, "NO_SHADOWS", True),
    (1106, 636, "SOFT_SHADOWS", False),
    (1106, 636, "NO_SHADOWS", False),
    (552, 318, "SOFT_SHADOWS", True),
    (552, 318, "NO_SHADOWS", False),
    (368, 212, "NO_SHADOWS", False),  # the size of the app's preview frames in that view (app.render_process)
    (276, 159, "NO_SHADOWS", False),
)


def measure(width: int, height: int, profile: str, post_processing: bool, frames: int) -> float:
    """Median seconds per frame of one setting, in this process."""
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    import numpy as np
    from open3d.visualization import rendering

    from app import drawing
    from app.geometry import SceneArrays
    from app.render_process import BACKGROUND, SUN
    from paak.io.scenes import load_scene_mesh
    from paak.pipeline import DEMO_SCENE

    renderer = rendering.OffscreenRenderer(width, height)
    material = rendering.MaterialRecord()
    material.shader = "defaultLit"
    rest, walls = drawing.scene_parts(SceneArrays.of(load_scene_mesh(DEMO_SCENE)), False)
    renderer.scene.add_geometry("scene", rest, material)
    for index, (_, mesh) in enumerate(walls):
        renderer.scene.add_geometry(f"wall{index}", mesh, material)
    renderer.scene.set_background(list(BACKGROUND))
    renderer.scene.set_lighting(getattr(rendering.Open3DScene.LightingProfile, profile), np.array(SUN))
    renderer.scene.view.set_post_processing(post_processing)
    times = []
    for frame in range(frames + 2):  # the first two warm up
        angle = 0.1 * frame
        eye = np.array([3 + 6 * np.cos(angle), 2.5 + 6 * np.sin(angle), 4.0], np.float32)
        renderer.setup_camera(45.0, np.array([3, 2.5, 0.5], np.float32), eye, np.array([0, 0, 1], np.float32))
        started = time.perf_counter()
        renderer.render_to_image()
        times.append(time.perf_counter() - started)
    return statistics.median(times[2:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--measure", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        width, height, profile, post = args.measure
        print(json.dumps(measure(int(width), int(height), profile, post == "on", args.frames)))
        return
    root = Path(__file__).resolve().parents[1]
    print("| size | lighting | post-processing | ms per frame |")
    print("|---|---|---|---:|")
    for width, height, profile, post in SETTINGS:
        out = subprocess.run([sys.executable, __file__, "--frames", str(args.frames), "--measure", str(width),
                              str(height), profile, "on" if post else "off"], check=True, capture_output=True,
                             text=True, cwd=root, env={**os.environ, "PYTHONPATH": str(root)})
        seconds = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"| {width} x {height} | {profile} | {'on' if post else 'off'} | {1000 * seconds:.0f} |", flush=True)


if __name__ == "__main__":
    main()
