"""Six actors into the demo room (two sit, one lies, one reaches, two walk): time and metrics per actor.

Run: .venv/bin/python benchmarks/bench_populate.py [--method active]

Each actor is placed against the ones placed before it (most constrained first, as ``paak populate``
does); for comparison every clip is also placed alone. Prints seconds per actor (search, refinement and
metrics, grids cached), its metrics and obstacle count, the totals, and the inter-actor metrics.
"""

from __future__ import annotations

import argparse
import time

from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.scene import load_scene
from paak.session import Config, Session

CLIPS = ("sit_down", "sit_down", "lie_back", "reach_table", "walk", "walk")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="active")
    args = parser.parse_args()
    scene = load_scene(DEMO_SCENE)
    prepared = {name: prepare_clip(RESOURCES / "clips" / f"{name}.npz") for name in dict.fromkeys(CLIPS)}
    run_placement(scene, prepared["walk"], weigh(prepared["walk"], args.method))  # one-time loading, untimed
    alone = {}
    for name, clip in prepared.items():
        begun = time.perf_counter()
        run_placement(scene, clip, weigh(clip, args.method))
        alone[name] = time.perf_counter() - begun
    session = Session(scene_path=str(DEMO_SCENE), scene=scene)
    for index, name in enumerate(CLIPS):
        actor = session.add_actor(RESOURCES / "clips" / f"{name}.npz", prepared[name],
                                  config=Config(method=args.method))
        actor.start_frame = 10 * index  # staggered, as a designer would start them
    print(f"{'actor':<14} {'obstacles':>9} {'time':>6} {'alone':>6} {'non-coll':>8} {'contact':>7} {'semantic':>8} "
          f"{'foot':>5} {'pass':>5}")
    total = 0.0
    for actor in session.placement_order():
        obstacles = len(session.obstacles_for(actor))
        begun = time.perf_counter()
        outcome = session.place(actor)
        seconds = time.perf_counter() - begun
        total += seconds
        m = outcome.metrics
        clip = actor.clip_path.rsplit("/", 1)[-1][:-4]
        print(f"{actor.name:<14} {obstacles:>9} {seconds:>6.2f} {alone[clip]:>6.2f} {m.non_collision:>8.3f} "
              f"{m.contact:>7.3f} {m.semantic_match:>8.3f} {m.foot_floor:>5.2f} {m.pass_through:>5.2f}", flush=True)
    inter = session.inter_actor()
    single = sum(alone[name] for name in CLIPS)
    print(f"total {total:.1f} s for {len(CLIPS)} actors; the same clips placed alone: {single:.1f} s "
          f"({total / single:.2f} times)")
    print(f"inter-actor over the timeline (held poses included): closest approach {inter['closest_m']:.3f} m, "
          f"penetration {inter['penetration_m']:.3f} m, touching in {inter['touching_frames']:.0%} of the frames")


if __name__ == "__main__":
    main()
