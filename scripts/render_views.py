"""Render a placement from several viewpoints into one picture, to judge it by eye.

Run: .venv/bin/python scripts/render_views.py SCENE CLIP PLACEMENT.json OUT.png [--frames 0 40 85]
     [--views 3] [--size 480x400]

Each row is one frame of the clip, each column a camera orbiting the placed body (azimuths spread
around it, walls facing the camera cut away as in the application). It draws with the application's
own render code (``app.render_process``), so what it shows is what a designer sees.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from app.camera import OrbitCamera
from app.geometry import BodyArrays, Frame, SceneArrays, ViewOptions
from app.render_process import _Content
from paak.io.json_file import read_json
from paak.pipeline import prepare_clip
from paak.scene import load_scene
from paak.transforms import transform_points


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("clip")
    parser.add_argument("placement", help="a place --json record (its transform is used)")
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, nargs="+", help="frames to show (default: first, top weight, last)")
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--size", default="480x400")
    parser.add_argument("--elevation", type=float, default=25.0)
    parser.add_argument("--distance", type=float, default=2.6)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    record = read_json(args.placement)
    transform = np.asarray(record["transform"], float)
    scene = load_scene(args.scene)
    prepared = prepare_clip(args.clip)
    body = BodyArrays.of(prepared.body, prepared.interactions)
    frames = args.frames
    if frames is None:
        used = np.asarray(record["weights"]["used"]) if "weights" in record else np.ones(prepared.body.num_frames)
        frames = [0, int(used.argmax()), len(used) - 1]
    content = _Content((width, height))
    rows = []
    for frame in frames:
        centre = transform_points(prepared.body.vertices[frame], transform).mean(axis=0)
        row = []
        for view in range(args.views):
            yaw = np.degrees(np.arctan2(transform[1, 0], transform[0, 0]))
            camera = OrbitCamera(target=tuple(centre), distance=args.distance, elevation=args.elevation,
                                 azimuth=yaw + 360.0 * view / args.views + 30.0)
            request = Frame((width, height), camera, ViewOptions(show_candidates=False), frame, transform)
            row.append(content.render(SceneArrays.of(scene.mesh), body, (1, 1), request))
        rows.append(np.concatenate(row, axis=1))
    picture = np.concatenate(rows, axis=0)
    import open3d as o3d

    o3d.io.write_image(args.out, o3d.geometry.Image(np.ascontiguousarray(picture)))
    print(f"{args.out}: frames {frames}, {args.views} views")
    return 0


if __name__ == "__main__":
    sys.exit(main())
