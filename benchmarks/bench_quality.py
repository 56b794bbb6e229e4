"""Placement quality on the validation set (rooms and clips nobody tuned on), judged apart from the objective.

Run: .venv/bin/python benchmarks/bench_quality.py [--methods uniform geometric active] [--cases PATTERN]
     [--families matched mismatched real] [--touch-up] [--json OUT.json] [--variants [FOLDER]]

Every case of paak/resources/validation/cases.json (a clip of paak/resources/validation/clips/ in a room of
paak/resources/rooms/) is placed with each method and judged by ``paak.validation`` on the meshes (Open3D
closest points and ray casts, libigl winding numbers): success (every part of the case's rule holds),
the metrics' non-collision and pass-through, the judge's touch share (the worst required touch), its
collision-free share of frames, the placement time (search, refinement and metrics; grids cached), and
what failed. Then the totals per method and the interaction estimate's posture confusion on the clips
against their authored postures.

With ``--variants`` (issue 25) the cases in the six named rooms are placed in each room as designers also get it
(``paak.validation.VARIANTS``: names stripped, a y-up OBJ, one y-up PLY mesh, a y-up OBJ in centimetres, written
into FOLDER), each loaded as a user would (no --up, no --scale), judged by the named room's judge; then the
success per variant beside the named room's.

With ``--touch-up`` every placement is also touched up (``paak.touchup``) and judged again, and a table per
case family (matched heights, mismatched heights, real recordings) gives success rigid vs touched up, foot skating
and the largest change. A real recording has no authored postures: the judge reads the interaction estimate's.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import time
from pathlib import Path

import numpy as np

from paak.interaction import POSTURE_INDEX, POSTURES
from paak.io.scenes import load_scene_mesh
from paak.pipeline import prepare_clip, run_placement, weigh
from paak.posture_training import confusion_markdown
from paak.scene import load_scene
from paak.touchup import touch_up
from paak.validation import VARIANTS, MeshJudge, authored_postures, judge, load_cases, write_variant

NAMED_ROOMS = ("living", "bedroom", "kitchen", "dining", "office", "cluttered")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=["uniform", "geometric", "active"])
    parser.add_argument("--cases", default="*", help="fnmatch pattern over room/clip names")
    parser.add_argument("--families", nargs="+", default=["matched", "mismatched", "real"])
    parser.add_argument("--touch-up", action="store_true", help="also judge each placement touched up")
    parser.add_argument("--json", help="write every row here")
    parser.add_argument("--variants", nargs="?", const="/tmp/paak-variants", metavar="FOLDER",
                        help="place the named rooms' cases in each variant of their room (written here)")
    args = parser.parse_args()
    cases = [case for case in load_cases()
             if fnmatch.fnmatch(case.name, args.cases) and case.family in args.families]
    if args.variants:
        variants(cases, args.methods, Path(args.variants), args.json)
        return
    scenes, judges, clips, rows = {}, {}, {}, []
    print(f"{'case':<40} {'method':<10} {'success':>7} {'non-coll':>8} {'foot-fl':>7} {'pass-thr':>8} {'touch':>6} "
          f"{'coll-free':>9} {'time':>6}  failed")
    for case in cases:
        if case.room not in scenes:
            scenes[case.room] = load_scene(case.room, scale=case.scale)
            judges[case.room] = MeshJudge(load_scene_mesh(case.room, scale=case.scale))
        if case.clip not in clips:
            clips[case.clip] = prepare_clip(case.clip)
        scene, prepared = scenes[case.room], clips[case.clip]
        postures = (authored_postures(case.clip, prepared.clip.source_frames) if case.clip.suffix == ".npz"
                    else np.asarray(prepared.interactions.posture_names))
        for method in args.methods:
            started = time.perf_counter()
            outcome = run_placement(scene, prepared, weigh(prepared, method))
            seconds = time.perf_counter() - started
            verdict = judge(judges[case.room], prepared.body, outcome.transform, postures, case.rule)
            m = outcome.metrics
            row = {"case": case.name, "method": method, "success": verdict.success,
                   "non_collision": m.non_collision, "foot_floor": m.foot_floor, "pass_through": m.pass_through,
                   "touch": verdict.touch, "feet_on_floor": verdict.feet_on_floor,
                   "collision_free": verdict.collision_free, "judge_pass_through_frames": verdict.pass_through_frames,
                   "worst_depth_m": verdict.worst_depth, "time_s": seconds, "failed": list(verdict.reasons),
                   "transform": outcome.transform.tolist(), "family": case.family}
            print(f"{case.name:<40} {method:<10} {'yes' if verdict.success else 'NO':>7} {m.non_collision:>8.3f} "
                  f"{m.foot_floor:>7.3f} {m.pass_through:>8.3f} {verdict.touch:>6.2f} {verdict.collision_free:>9.2f} "
                  f"{seconds:>6.2f}  "
                  f"{'; '.join(verdict.reasons)}", flush=True)
            if args.touch_up:
                fitted = touch_up(scene, prepared.clip, prepared.body, prepared.interactions, outcome.transform,
                                  outcome.metrics)
                touched = judge(judges[case.room], fitted.body, outcome.transform, postures, case.rule)
                row["touch_up"] = {**fitted.report.as_dict(), "success": touched.success,
                                   "failed": list(touched.reasons), "touch": touched.touch}
                after = fitted.report.metrics_after
                print(f"{'':<40} {'touch-up':<10} {'yes' if touched.success else 'NO':>7} "
                      f"{after.non_collision:>8.3f} {after.foot_floor:>7.3f} {after.pass_through:>8.3f} "
                      f"{touched.touch:>6.2f} "
                      f"{touched.collision_free:>9.2f}         {fitted.report.summary()}; "
                      f"{'; '.join(touched.reasons)}", flush=True)
            rows.append(row)
    print()
    print(f"{'method':<10} {'success':>9} {'non-coll':>8} {'foot-fl':>7} {'pass-thr':>8} {'touch':>6} {'coll-free':>9} "
          f"{'time':>6}  pass-through on successes")
    for method in args.methods:
        mine = [row for row in rows if row["method"] == method]
        won = [row for row in mine if row["success"]]
        print(f"{method:<10} {len(won):>3}/{len(mine):<3} {np.mean([r['non_collision'] for r in mine]):>10.3f} "
              f"{np.mean([r['foot_floor'] for r in mine]):>7.3f} {np.mean([r['pass_through'] for r in mine]):>8.3f} "
              f"{np.mean([r['touch'] for r in mine]):>6.2f} "
              f"{np.mean([r['collision_free'] for r in mine]):>9.2f} {np.mean([r['time_s'] for r in mine]):>6.2f}  "
              f"{max([r['pass_through'] for r in won], default=0.0):.3f}")
    if args.touch_up:
        print()
        print(f"{'family':<11} {'method':<10} {'rigid':>7} {'touched':>7} {'worse':>5} {'applied':>7} "
              f"{'skating before/after (cm)':>26} {'root (cm)':>9} {'joint (deg)':>11}")
        for family in args.families:
            for method in args.methods:
                mine = [row for row in rows if row["method"] == method and row["family"] == family]
                if not mine:
                    continue
                fits = [row["touch_up"] for row in mine]
                worse = sum(row["success"] and not row["touch_up"]["success"] for row in mine)
                print(f"{family:<11} {method:<10} {sum(r['success'] for r in mine):>3}/{len(mine):<3} "
                      f"{sum(f['success'] for f in fits):>3}/{len(mine):<3} {worse:>5} "
                      f"{sum(f['applied'] for f in fits):>3}/{len(mine):<3} "
                      f"{100 * max(f['foot_skating_before_m'] for f in fits):>12.1f} / "
                      f"{100 * max(f['foot_skating_after_m'] for f in fits):<11.1f} "
                      f"{100 * max(f['largest_root_offset_m'] for f in fits):>9.1f} "
                      f"{max(f['largest_joint_change_deg'] for f in fits):>11.1f}")
    table = np.zeros((len(POSTURES), len(POSTURES)), np.int64)
    for path, prepared in clips.items():
        if path.suffix != ".npz":
            continue
        truth = authored_postures(path, prepared.clip.source_frames)
        np.add.at(table, ([POSTURE_INDEX[name] for name in truth], prepared.interactions.posture), 1)
    print()
    print(f"posture confusion on the {len(clips)} validation clips (authored rows, estimated columns):")
    print(confusion_markdown(table))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


def variants(cases: list, methods: list[str], folder: Path, json_out: str | None) -> None:
    """Each named room's cases of furniture its clips fit (the matched family: what the variants must not change),
    in every variant of the room, judged by the named room's judge."""
    cases = [case for case in cases
             if case.room.stem in NAMED_ROOMS and case.room.suffix == ".glb" and case.family == "matched"]
    judges, clips, rows = {}, {}, []
    print(f"{'case':<28} {'variant':<13} {'method':<9} {'success':>7} {'foot-fl':>7} {'touch':>6} {'coll-free':>9} "
          f"{'load':>6}  failed")
    for room in dict.fromkeys(case.room for case in cases):
        named = load_scene_mesh(room)
        judges[room] = MeshJudge(named)
        for variant in VARIANTS:
            path = write_variant(named, variant, folder)
            started = time.perf_counter()
            scene = load_scene(path)
            loaded = time.perf_counter() - started
            for case in (c for c in cases if c.room == room):
                if case.clip not in clips:
                    clips[case.clip] = prepare_clip(case.clip)
                prepared = clips[case.clip]
                postures = authored_postures(case.clip, prepared.clip.source_frames)
                for method in methods:
                    outcome = run_placement(scene, prepared, weigh(prepared, method))
                    verdict = judge(judges[room], prepared.body, outcome.transform, postures, case.rule)
                    rows.append({"case": case.name, "variant": variant, "method": method, "success": verdict.success,
                                 "foot_floor": outcome.metrics.foot_floor, "touch": verdict.touch,
                                 "collision_free": verdict.collision_free, "failed": list(verdict.reasons),
                                 "transform": outcome.transform.tolist()})
                    print(f"{case.name:<28} {variant:<13} {method:<9} {'yes' if verdict.success else 'NO':>7} "
                          f"{outcome.metrics.foot_floor:>7.3f} {verdict.touch:>6.2f} {verdict.collision_free:>9.2f} "
                          f"{loaded:>6.1f}  {'; '.join(verdict.reasons)}", flush=True)
                    loaded = 0.0
    print()
    print(f"{'method':<9} " + " ".join(f"{variant:>13}" for variant in VARIANTS))
    for method in methods:
        counts = []
        for variant in VARIANTS:
            mine = [row for row in rows if row["method"] == method and row["variant"] == variant]
            counts.append(f"{sum(row['success'] for row in mine):>3}/{len(mine):<3}")
        print(f"{method:<9} " + " ".join(f"{count:>13}" for count in counts))
    if json_out:
        Path(json_out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
