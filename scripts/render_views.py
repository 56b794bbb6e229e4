"""Render a placement from several viewpoints into one picture, to judge it by eye.

Run: .venv/bin/python scripts/render_views.py SCENE PLACEMENT.json OUT.png [--frames 0 40 85]
     [--views 3] [--size 480x400] [--actor NAME]

PLACEMENT.json is a ``paak place --json`` record (one body) or a ``paak populate --json`` record (every
actor drawn in its colour at its start frame; the cameras look at ``--actor``, default the first). Each
row is one scene frame, each column a camera orbiting the body looked at (azimuths spread around it,
walls facing the camera cut away as in the application). It draws with the application's own render
code (``app.render_process``), so what it shows is what a designer sees.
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
from app.geometry import ActorFrame, BodyArrays, Frame, SceneArrays, ViewOptions
from app.render_process import _Content
from paak.body import pose_clip
from paak.io.json_file import read_json
from paak.pipeline import PreparedClip, prepare_clip, touched_up_clip
from paak.scene import load_scene
from paak.session import actor_colour
from paak.transforms import transform_points


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("placement", help="a place --json or populate --json record")
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, nargs="+",
                        help="scene frames to show (default: first, top weight, last of the body looked at)")
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--size", default="480x400")
    parser.add_argument("--elevation", type=float, default=25.0)
    parser.add_argument("--distance", type=float, default=2.6)
    parser.add_argument("--actor", help="with a populate record: the actor the cameras look at")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    record = read_json(args.placement)
    records = record.get("actors", [record])
    looked_at = next((i for i, r in enumerate(records) if r.get("name") == args.actor), 0)
    scene = load_scene(args.scene)
    # A touched-up record (place --touch-up) carries its fitted motion: drawn as exported.
    prepared = [prepare_clip(r["clip"]) for r in records]
    if "touch_up" in record:
        fitted = touched_up_clip(args.placement, prepared[0].clip)
        prepared[0] = PreparedClip(fitted, pose_clip(fitted), prepared[0].interactions, {})
    bodies = {index: BodyArrays.of(p.body, p.interactions) for index, p in enumerate(prepared)}
    versions = {"scene": 1, **{index: 1 for index in bodies}}
    transforms = [np.asarray(r["transform"], float) for r in records]
    starts = [int(r.get("start_frame", 0)) for r in records]
    target = records[looked_at]
    frames = args.frames
    if frames is None:
        frame_count = prepared[looked_at].body.num_frames
        used = np.asarray(target["weights"]["used"]) if "weights" in target else np.ones(frame_count)
        frames = [starts[looked_at] + f for f in (0, int(used.argmax()), len(used) - 1)]
    content = _Content((width, height))
    scene_arrays = SceneArrays.of(scene.mesh)
    rows = []
    for frame in frames:
        clip_frames = [int(np.clip(frame - start, 0, len(bodies[i].vertices) - 1)) for i, start in enumerate(starts)]
        actors = tuple(ActorFrame(i, clip_frames[i], transforms[i], actor_colour(i)) for i in range(len(records)))
        transform = transforms[looked_at]
        centre = transform_points(prepared[looked_at].body.vertices[clip_frames[looked_at]], transform).mean(axis=0)
        row = []
        for view in range(args.views):
            yaw = np.degrees(np.arctan2(transform[1, 0], transform[0, 0]))
            camera = OrbitCamera(target=tuple(centre), distance=args.distance, elevation=args.elevation,
                                 azimuth=yaw + 360.0 * view / args.views + 30.0)
            request = Frame((width, height), camera, ViewOptions(show_candidates=False), actors, looked_at)
            row.append(content.render(scene_arrays, bodies, versions, request))
        rows.append(np.concatenate(row, axis=1))
    picture = np.concatenate(rows, axis=0)
    import open3d as o3d

    o3d.io.write_image(args.out, o3d.geometry.Image(np.ascontiguousarray(picture)))
    print(f"{args.out}: scene frames {frames}, {args.views} views")
    return 0


if __name__ == "__main__":
    sys.exit(main())
