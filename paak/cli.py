"""The ``paak`` command (design 5): info, weights, place, populate, batch, cache, evaluate, export-bvh, demo."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from paak import __version__
from paak.classes import CLASS_NAMES
from paak.errors import InputError
from paak.io.atomic import write_json, write_npz
from paak.io.formats import is_scene
from paak.io.json_file import read_json
from paak.io.orientation import UP_AXES

if TYPE_CHECKING:
    from paak.pipeline import PlacementOutcome
    from paak.scene import Scene

PROGRESS_DELAY_S = 1.0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, as for every user error
        sys.stderr.write(f"paak: {message}\n")
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="paak", description="Place human animations into 3D scenes (PAAK).")
    parser.add_argument("--version", action="version", version=f"paak {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    info = commands.add_parser("info", help="describe a scene or a clip")
    info.add_argument("path")
    _scene_frame_arguments(info)

    weights = commands.add_parser("weights", help="per-frame keyframe weights of a clip")
    weights.add_argument("clip")
    weights.add_argument("--json", dest="json_out")
    weights.add_argument("--body-model")

    place = commands.add_parser("place", help="place a clip in a scene")
    _placement_arguments(place)
    place.add_argument("--json", dest="json_out")
    place.add_argument("--npz", dest="npz_out")
    place.add_argument("--glb", dest="glb_out", help="export the populated scene as GLB")
    place.add_argument("--usdz", dest="usdz_out", help="the same as USDZ (Apple AR Quick Look; needs usd-core)")
    place.add_argument("--usda", dest="usda_out", help="the same as a USD text layer (needs usd-core)")
    place.add_argument("--body-only", action="store_true", help="leave the scene out of the GLB and USD")

    populate = commands.add_parser("populate", help="place several clips in one scene, each clear of the others")
    populate.add_argument("scene")
    populate.add_argument("clips", nargs="+", metavar="clip")
    populate.add_argument("--count", type=int, default=1, help="actors per clip (default 1)")
    populate.add_argument("--method", choices=_methods(), default=_default_method())
    populate.add_argument("--seed", type=int, default=0)
    populate.add_argument("--body-model", help="folder or file of real SMPL-X model files")
    _scene_frame_arguments(populate)
    populate.add_argument("--json", dest="json_out")
    populate.add_argument("--npz", dest="npz_out", help="the placed bodies: vertices_k, faces_k, frames_k per actor k")
    populate.add_argument("--glb", dest="glb_out", help="the populated scene as GLB, every actor animated")
    populate.add_argument("--usdz", dest="usdz_out", help="the same as USDZ (Apple AR Quick Look; needs usd-core)")
    populate.add_argument("--usda", dest="usda_out", help="the same as a USD text layer (needs usd-core)")
    populate.add_argument("--project", dest="project_out", help="a project (.paak.json) PAAK Studio opens")
    _touch_up_argument(populate)

    batch = commands.add_parser("batch", help="run a manifest of place/populate jobs on Ray (local or a cluster)")
    batch.add_argument("manifest", help="JSON Lines (or .csv): id, scene, clip or clips, count, method, seed")
    batch.add_argument("--out", required=True, help="one folder per job and summary.jsonl; rerun to resume")
    batch.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="CPUs of the local Ray instance, one job each (default: all)")
    batch.add_argument("--address", help="a running Ray cluster's address instead of a local instance")
    batch.add_argument("--method", choices=_methods(), default=_default_method(), help="for jobs that name none")
    batch.add_argument("--seed", type=int, default=0, help="for jobs that give none")
    batch.add_argument("--retries", type=int, default=2, help="attempts after a job raises or its worker dies")
    batch.add_argument("--usdz", action="store_true", help="every job also writes populated.usdz (needs usd-core)")
    _touch_up_argument(batch)
    batch.add_argument("--retry-failed", action="store_true",
                       help="run again the jobs that failed on bad input that has not changed since")

    cache = commands.add_parser("cache", help="the grid cache: what it holds (info), or empty it (clear)")
    cache.add_argument("action", choices=("info", "clear"))

    evaluate = commands.add_parser("evaluate", help="metrics of a placement")
    evaluate.add_argument("scene")
    evaluate.add_argument("clip")
    evaluate.add_argument("--placement", required=True)
    evaluate.add_argument("--json", dest="json_out")
    evaluate.add_argument("--body-model")
    _scene_frame_arguments(evaluate)

    export_bvh = commands.add_parser("export-bvh", help="a placement's clip as BVH in the world frame (y up, cm)")
    export_bvh.add_argument("placement", help="a placement JSON (place --json): its clip and transform")
    export_bvh.add_argument("out", help="the BVH file to write")

    demo = commands.add_parser("demo", help="place the demo clip in the demo scene, headless")
    demo.add_argument("--out", default="paak-demo")

    train = commands.add_parser("train", help="train the keyframe network on a directory of clips")
    train.add_argument("corpus_dir")
    train.add_argument("--out", required=True, help="the weights to write (.npz)")
    train.add_argument("--epochs", type=int, default=10)
    train.add_argument("--lr", type=float, default=1e-3)
    return parser


def _methods() -> tuple[str, ...]:
    from paak.keyframes.weights import METHODS

    return METHODS


def _default_method() -> str:
    from paak.keyframes.weights import DEFAULT_METHOD

    return DEFAULT_METHOD


def _placement_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene")
    parser.add_argument("clip")
    parser.add_argument("--method", choices=_methods(), default=_default_method())
    parser.add_argument("--keyframes", help='JSON: {"weights": [...]} or {"pins": {"frame": weight}}')
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--body-model", help="folder or file of real SMPL-X model files")
    _scene_frame_arguments(parser)
    _touch_up_argument(parser)


def _scene_frame_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scale", type=float, help="metres per unit of the scene file (default: guessed from its "
                                                    "size; 0.01 for centimetres)")
    parser.add_argument("--up", choices=UP_AXES, help="the scene file's up axis (default: detected for OBJ and PLY; "
                                                      "glTF is y up)")


def _touch_up_argument(parser: argparse.ArgumentParser) -> None:
    from paak.touchup import TOUCH_UP_DEFAULT

    parser.add_argument("--touch-up", action=argparse.BooleanOptionalAction, default=TOUCH_UP_DEFAULT,
                        help="fit the placed motion to the furniture: root height, planted feet, hands "
                             f"(default: {'on' if TOUCH_UP_DEFAULT else 'off'}; docs/placement.md)")


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_:  # --help, --version, or a usage error already reported on one line
        return int(exit_.code or 0)
    handlers = {"info": _info, "weights": _weights, "place": _place, "populate": _populate, "batch": _batch,
                "cache": _cache, "evaluate": _evaluate, "export-bvh": _export_bvh, "demo": _demo, "train": _train}
    try:
        return handlers[args.command](args)
    except InputError as error:
        sys.stderr.write(f"paak: {error}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("paak: interrupted\n")
        return 130


def _load_scene(path: str, scale: float | None = None, up: str | None = None):
    from paak.scene import load_scene

    scene = load_scene(path, scale=scale, up=up)
    for warning in scene.grid_warnings:
        sys.stderr.write(f"paak: warning: {path}: {warning}\n")
    return scene


def _info(args: argparse.Namespace) -> int:
    if is_scene(args.path):
        scene = _load_scene(args.path, args.scale, args.up)
        mesh = scene.mesh
        rows = mesh.class_rows()
        counts = Counter(cls for _, cls, _ in rows)
        low, high = mesh.bounds.astype(np.float64)
        print(f"scene: {args.path}")
        print(f"objects: {len(mesh.object_names)}  triangles: {len(mesh.faces)}")
        print(f"up axis: {mesh.up if mesh.up is not None else 'y (glTF, by its specification)'}")
        unit = mesh.unit
        print(f"scale: {unit.scale:g} m per unit ({'guessed' if unit.guessed else 'given'})")
        print("classes: " + ", ".join(f"{name} x{count}" for name, count in sorted(counts.items())))
        width = max(len(name) for name, _, _ in rows)
        for name, cls, source in rows:
            print(f"  {name:<{width}}  {cls:<16} {source}")
        print(f"bounding box (m, z up): min {np.round(low, 3).tolist()}  max {np.round(high, 3).tolist()}")
        print(f"grid: {scene.sdf.shape} cells of {scene.cell} m")
        for warning in mesh.warnings:
            print(f"warning: {warning}")
        return 0
    from paak.pipeline import prepare_clip

    prepared = prepare_clip(args.path)
    clip, body = prepared.clip, prepared.body
    frames = clip.num_frames
    low = body.vertices.reshape(-1, 3).min(axis=0)
    high = body.vertices.reshape(-1, 3).max(axis=0)
    postures = Counter(prepared.interactions.posture_names)
    print(f"clip: {args.path} ({clip.kind})")
    print(f"frames: {frames} at {clip.fps:g} fps (source {clip.source_fps:g} fps, "
          f"{len(np.unique(clip.source_frames))} source frames)  duration: {frames / clip.fps:.2f} s")
    print(f"body: {body.vertices.shape[1]} vertices, {len(body.sample)} sampled")
    print(f"bounding box (m, z up): min {np.round(low, 3).tolist()}  max {np.round(high, 3).tolist()}")
    print("postures: " + ", ".join(f"{name} x{count}" for name, count in postures.most_common()))
    for warning in clip.warnings:
        print(f"warning: {warning}")
    return 0


def _weights(args: argparse.Namespace) -> int:
    from paak.pipeline import prepare_clip, weigh

    prepared = prepare_clip(args.clip, args.body_model)
    weights = weigh(prepared, "active")
    assert weights.K_g_hat is not None and weights.W_d is not None and weights.K_a is not None  # the active method's
    g = weights.geometric
    labels = prepared.interactions.class_labels
    dominant = [CLASS_NAMES[_frame_dominant(row)] for row in labels]
    record = {
        "clip": prepared.clip.path,
        "frames": prepared.clip.source_frames.tolist(),
        "fps": prepared.clip.fps,
        "dominant_class": CLASS_NAMES[g.dominant_class],
        "W_s": g.W_s.tolist(),
        "W_m": g.W_m.tolist(),
        "K_g": g.K_g.tolist(),
        "K_g_hat": weights.K_g_hat.tolist(),
        "W_d": weights.W_d.tolist(),
        "K_a": weights.K_a.tolist(),
        "frame_class": dominant,
        "posture": prepared.interactions.posture_names,
    }
    if args.json_out:
        write_json(args.json_out, record)
    else:
        print(f"{'frame':>5} {'posture':<10} {'class':<10} {'W_s':>6} {'W_m':>7} {'K_g':>6} {'K_g^':>6} "
              f"{'W_d':>6} {'K_a':>6}")
        for t in range(len(g.K_g)):
            print(f"{t:>5} {record['posture'][t]:<10} {dominant[t]:<10} {g.W_s[t]:>6.0f} "
                  f"{g.W_m[t]:>7.4f} {g.K_g[t]:>6.3f} {weights.K_g_hat[t]:>6.3f} {weights.W_d[t]:>6.3f} "
                  f"{weights.K_a[t]:>6.3f}")
    return 0


def _frame_dominant(labels: np.ndarray) -> int:
    """The most frequent non-void label of one frame (floor counts here), or void."""
    counts = np.bincount(labels, minlength=len(CLASS_NAMES))
    counts[0] = 0
    return int(counts.argmax()) if counts.any() else 0


class _TerminalProgress:
    """A progress bar that appears only when the placement takes longer than a second."""

    def __init__(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=100, delay=PROGRESS_DELAY_S, unit="%", file=sys.stderr,
                         bar_format="{l_bar}{bar}| {elapsed} {postfix}", leave=False)

    def __call__(self, progress) -> None:
        scoring = progress.phase == "score"
        self._bar.set_description("scoring candidates" if scoring else "refining seeds", refresh=False)
        if progress.best is not None:
            self._bar.set_postfix_str(f"{'best' if scoring else 'leading seed'} E={progress.best.energy:.3g}",
                                      refresh=False)
        self._bar.update(max(0, min(100, round(100 * progress.fraction)) - self._bar.n))  # redrawn at most 10/s

    def close(self) -> None:
        self._bar.close()


def place_clip(scene_path: str, clip_path: str, *, method: str, seed: int = 0, keyframes: str | None = None,
               body_model: str | None = None, scale: float | None = None, up: str | None = None,
               scene: Scene | None = None, json_out: str | Path | None = None, npz_out: str | Path | None = None,
               glb_out: str | Path | None = None, usdz_out: str | Path | None = None,
               usda_out: str | Path | None = None, body_only: bool = False,
               show_progress: bool = True, touch_up: bool = False) -> tuple[dict, PlacementOutcome]:
    """Place one clip (touched up if asked) and write the outputs asked for (``paak place``; ``paak batch`` passes
    its shared ``scene``): the design-5 record and the outcome (its metrics the touched-up body's)."""
    from paak.pipeline import (
        placed_vertices,
        placement_record,
        prepare_clip,
        run_placement,
        touch_up_placement,
        touch_up_record,
        weigh,
    )
    from paak.placement import SearchSettings

    _check_usd_outputs(usdz_out, usda_out)
    started = time.perf_counter()
    scene = scene if scene is not None else _load_scene(scene_path, scale, up)
    scene_loaded = time.perf_counter()
    prepared = prepare_clip(clip_path, body_model)
    weighed_at = time.perf_counter()
    weights = weigh(prepared, method, keyframes)
    keyframes_at = time.perf_counter()
    bar = _TerminalProgress() if show_progress else None
    try:
        outcome = run_placement(scene, prepared, weights, SearchSettings(seed=seed), bar)
    finally:
        if bar is not None:
            bar.close()
    timings = {
        "load": (scene_loaded - started) + prepared.timings_s["load"],
        "interactions": prepared.timings_s["interactions"],
        "keyframes": keyframes_at - weighed_at,
        "search": outcome.timings_s["search"],
        "refine": outcome.timings_s["refine"],
    }
    touched = None
    if touch_up:
        prepared, report = touch_up_placement(scene, prepared, outcome.transform, outcome.metrics, body_model)
        outcome = replace(outcome, metrics=report.metrics_after)
        timings["touch_up"] = prepared.timings_s["touch_up"]
        touched = touch_up_record(prepared, report)
    timings["total"] = time.perf_counter() - started
    record = placement_record(scene_path, prepared, outcome, timings)
    if touched is not None:
        record["touch_up"] = touched
    if json_out:
        write_json(json_out, record)
    if npz_out:
        write_npz(npz_out, vertices=placed_vertices(prepared.body, outcome.transform),
                  faces=prepared.body.faces, frames=prepared.clip.source_frames)
    if glb_out or usdz_out or usda_out:
        from paak.io.gltf_export import PlacedBody, scene_export_meshes

        meshes = [] if body_only else scene_export_meshes(scene.mesh)
        _export_scene(meshes, [PlacedBody(Path(clip_path).stem, prepared.body, outcome.transform)],
                      glb_out, usdz_out, usda_out)
    return record, outcome


def _check_usd_outputs(usdz_out: str | Path | None, usda_out: str | Path | None) -> None:
    """Before any placement runs: usd-core is installed and the USD outputs have their suffixes (one-line errors)."""
    if usdz_out or usda_out:
        from paak.io.usd_export import check_target

        for path, suffix in ((usdz_out, ".usdz"), (usda_out, ".usda")):
            if path:
                check_target(path, suffix)


def _export_scene(meshes: list, bodies: list, glb_out: str | Path | None, usdz_out: str | Path | None,
                  usda_out: str | Path | None, one_animation: str | None = None) -> None:
    """The scene and its placed bodies as each file asked for: GLB, USDZ, USDA."""
    if glb_out:
        from paak.io.gltf_export import export_glb

        export_glb(glb_out, meshes, bodies, one_animation=one_animation)
    for usd_out in (usdz_out, usda_out):
        if usd_out:
            from paak.io.usd_export import export_usd

            export_usd(usd_out, meshes, bodies)


def _place(args: argparse.Namespace) -> int:
    from paak.metrics import doubts

    record, outcome = place_clip(args.scene, args.clip, method=args.method, seed=args.seed, keyframes=args.keyframes,
                                 body_model=args.body_model, scale=args.scale, up=args.up, json_out=args.json_out,
                                 npz_out=args.npz_out, glb_out=args.glb_out, usdz_out=args.usdz_out,
                                 usda_out=args.usda_out, body_only=args.body_only, touch_up=args.touch_up)
    best = outcome.result.best
    metrics = outcome.metrics
    print(f"placed {Path(args.clip).name} in {Path(args.scene).name} ({args.method}): "
          f"translation {np.round(best.translation, 3).tolist()} yaw {best.yaw_deg:.1f} deg "
          f"energy {best.energy:.4g}")
    print(f"metrics: non-collision {metrics.non_collision:.3f}  contact {metrics.contact:.3f}  "
          f"semantic {metrics.semantic_match:.3f}  foot-floor {metrics.foot_floor:.3f}  "
          f"pass-through {metrics.pass_through:.3f}  ({record['timings_s']['total']:.2f} s)")
    if "touch_up" in record:
        print(_touch_up_line(record["touch_up"]))
    found = doubts(metrics)
    for doubt in found:
        sys.stderr.write(f"paak: warning: {doubt}\n")
    if found:
        sys.stderr.write("paak: try --seed, or --keyframes to pin the frames that matter\n")
    return 0


def _touch_up_line(record: dict) -> str:
    """The touch-up report of a record as the terminal's line."""
    from paak.metrics import Metrics
    from paak.touchup import TouchUpReport

    fields = {key: value for key, value in record.items() if key != "motion"}
    fields["metrics_before"], fields["metrics_after"] = (Metrics(**fields[key]) for key in
                                                         ("metrics_before", "metrics_after"))
    return TouchUpReport(**fields).summary()


def populate_scene(scene_path: str, clip_paths: Sequence[str], *, count: int = 1, method: str, seed: int = 0,
                   body_model: str | None = None, scale: float | None = None, up: str | None = None,
                   scene: Scene | None = None, json_out: str | Path | None = None, npz_out: str | Path | None = None,
                   glb_out: str | Path | None = None, usdz_out: str | Path | None = None,
                   usda_out: str | Path | None = None, project_out: str | Path | None = None,
                   show_progress: bool = True, report: Callable[[str], None] = print, touch_up: bool = False) -> dict:
    """Place ``count`` actors per clip, each clear of the others (each touched up if asked, before the next is
    placed), write the outputs asked for (``paak populate``; ``paak batch`` passes its shared ``scene``) and give
    the populate record; ``report`` gets a line per actor."""
    from paak.pipeline import placed_vertices, placement_record, prepare_clip, touch_up_placement, touch_up_record
    from paak.session import Config, Session, write_project

    if count < 1:
        raise InputError(None, f"--count must be 1 or more, got {count}")
    _check_usd_outputs(usdz_out, usda_out)
    scene = scene if scene is not None else _load_scene(scene_path, scale, up)
    session = Session(scene_path=scene_path, scene=scene)
    config = Config(method=method, seed=seed)
    for clip in clip_paths:
        prepared = prepare_clip(clip, body_model)
        for _ in range(count):
            session.add_actor(clip, prepared, config=config)
    records = {}
    for actor in session.placement_order():
        begun = time.perf_counter()
        bar = _TerminalProgress() if show_progress else None
        try:
            outcome = session.place(actor, bar)
        finally:
            if bar is not None:
                bar.close()
        touched = {}
        if touch_up:
            actor.prepared, fitted = touch_up_placement(scene, actor.ready, outcome.transform, outcome.metrics,
                                                        body_model)
            actor.metrics = fitted.metrics_after
            outcome = replace(outcome, metrics=fitted.metrics_after)
            touched = {"touch_up": touch_up_record(actor.ready, fitted)}
        seconds = time.perf_counter() - begun
        records[actor.name] = {**placement_record(scene_path, actor.ready, outcome,
                                                  {**outcome.timings_s, "total": seconds}),
                               "name": actor.name, "start_frame": actor.start_frame, **touched}
        best, m = outcome.result.best, outcome.metrics
        report(f"{actor.name}: {Path(actor.clip_path).name} at {np.round(best.translation[:2], 2).tolist()} "
               f"yaw {best.yaw_deg:.0f} deg  non-collision {m.non_collision:.3f}  contact {m.contact:.3f}  "
               f"semantic {m.semantic_match:.3f}  foot-floor {m.foot_floor:.3f}  pass-through {m.pass_through:.3f}  "
               f"({seconds:.1f} s)")
        if touched:
            report(f"{actor.name}: {_touch_up_line(touched['touch_up'])}")
    record = {"version": __version__, "scene": str(scene_path), "actors": [records[a.name] for a in session.actors],
              "metrics": {"inter_actor": session.inter_actor()}}
    if json_out:
        write_json(json_out, record)
    if npz_out:  # per actor k, in the order of the record's actors: vertices_k [T, N, 3] world, faces_k, frames_k
        arrays: dict[str, np.ndarray] = {}
        for k, actor in enumerate(session.actors):
            arrays |= {f"vertices_{k}": placed_vertices(actor.ready.body, actor.transform),
                       f"faces_{k}": actor.ready.body.faces, f"frames_{k}": actor.ready.clip.source_frames}
        write_npz(npz_out, False, names=np.array([a.name for a in session.actors]), **arrays)
    if glb_out or usdz_out or usda_out:
        from paak.io.gltf_export import PlacedBody, scene_export_meshes

        bodies = [PlacedBody(a.name, a.ready.body, a.transform, (*a.colour, 1.0), a.start_frame)
                  for a in session.actors]
        _export_scene(scene_export_meshes(scene.mesh), bodies, glb_out, usdz_out, usda_out, one_animation="populated")
    if project_out:
        write_project(project_out, session)
    return record


def _populate(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    record = populate_scene(args.scene, args.clips, count=args.count, method=args.method, seed=args.seed,
                            body_model=args.body_model, scale=args.scale, up=args.up, json_out=args.json_out,
                            npz_out=args.npz_out, glb_out=args.glb_out, usdz_out=args.usdz_out,
                            usda_out=args.usda_out, project_out=args.project_out, touch_up=args.touch_up)
    inter = record["metrics"]["inter_actor"]
    print(f"{len(record['actors'])} actors in {Path(args.scene).name}: closest approach between bodies "
          f"{inter['closest_m']:.3f} m, touching in {inter['touching_frames']:.0%} of the frames "
          f"({time.perf_counter() - started:.1f} s)")
    if inter["penetration_m"] > 0:
        sys.stderr.write(f"paak: warning: two bodies intersect by up to {inter['penetration_m']:.3f} m; try --seed, "
                         "or fewer actors in this room\n")
    return 0


def _batch(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise InputError(None, f"--workers must be 1 or more, got {args.workers}")
    if args.retries < 0:
        raise InputError(None, f"--retries must be 0 or more, got {args.retries}")
    try:
        import ray  # noqa: F401 (only whether it is installed)
    except ImportError:
        raise InputError(None, "paak batch needs Ray: pip install 'paak-studio[batch]'") from None
    if args.usdz:
        import paak.io.usd_export  # noqa: F401 (the one-line error now, not in every job, if usd-core is missing)
    from paak.batch import BatchOptions, read_manifest, run_batch, summary_table

    jobs = read_manifest(args.manifest, method=args.method, seed=args.seed, usdz=args.usdz)
    summary = run_batch(jobs, BatchOptions(out=Path(args.out), workers=args.workers, address=args.address,
                                           retries=args.retries, touch_up=args.touch_up,
                                           retry_failed=args.retry_failed))
    print(summary_table(summary))
    if summary.interrupted:
        sys.stderr.write(f"paak: interrupted; the finished jobs are kept in {args.out}: run the same command to "
                         "resume\n")
        return 130
    return 1 if summary.count("failed") else 0


def _cache(args: argparse.Namespace) -> int:
    from paak.grid_cache import MAX_GB_ENV, cache_info, clear_cache

    if args.action == "clear":
        removed, freed = clear_cache()
        print(f"removed {removed} cached grid file{'s' if removed != 1 else ''} ({freed / 1e9:.2f} GB)")
    info = cache_info()
    print(f"grid cache: {info.folder} (PAAK_CACHE_DIR)")
    print(f"entries: {info.entries}, {info.entry_bytes / 1e9:.2f} GB of at most {info.max_bytes / 1e9:.2f} GB "
          f"({MAX_GB_ENV}; the least recently used are removed beyond it)")
    if info.temporaries:
        print(f"temporaries: {info.temporaries}, {info.temporary_bytes / 1e9:.2f} GB (being written, or left by a "
              "killed process: removed once a day old)")
    return 0


def _read_placement(path: str) -> np.ndarray:
    data = read_json(path)
    try:
        transform = np.asarray(data["transform"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise InputError(path, 'expected a placement JSON with a 4x4 "transform"') from None
    if transform.shape != (4, 4) or not np.isfinite(transform).all():
        raise InputError(path, f'"transform" must be a finite 4x4 matrix, got shape {transform.shape}')
    return transform


def _evaluate(args: argparse.Namespace) -> int:
    from paak.metrics import evaluate
    from paak.pipeline import prepare_clip

    transform = _read_placement(args.placement)
    scene = _load_scene(args.scene, args.scale, args.up)
    prepared = prepare_clip(args.clip, args.body_model)
    metrics = evaluate(scene, prepared.body, prepared.interactions, transform).as_dict()
    if args.json_out:
        write_json(args.json_out, {"scene": args.scene, "clip": args.clip, "metrics": metrics})
    print("  ".join(f"{name} {value:.3f}" for name, value in metrics.items()))
    return 0


def _export_bvh(args: argparse.Namespace) -> int:
    from paak.io.bvh_export import write_bvh
    from paak.io.clips import load_clip
    from paak.pipeline import touched_up_clip

    transform = _read_placement(args.placement)
    clip_path = read_json(args.placement).get("clip")
    if not isinstance(clip_path, str):
        raise InputError(args.placement, 'expected a placement JSON naming its "clip"')
    clip = load_clip(clip_path)
    if clip.kind != "smplx":
        raise InputError(clip_path, "a mesh sequence has no skeleton to write as BVH")
    clip = touched_up_clip(args.placement, clip)
    write_bvh(args.out, clip, transform)
    print(f"wrote {args.out}: {clip.num_frames} frames at {clip.fps:g} fps, 22 SMPL-X joints, y up, centimetres")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from paak.keyframes.weights import DEFAULT_METHOD
    from paak.pipeline import DEMO_CLIP, DEMO_SCENE
    from paak.touchup import TOUCH_UP_DEFAULT

    out = Path(args.out)
    return _place(argparse.Namespace(
        scene=str(DEMO_SCENE), clip=str(DEMO_CLIP), method=DEFAULT_METHOD, keyframes=None, seed=0,
        body_model=None, scale=1.0, up=None, json_out=str(out / "placement.json"), npz_out=None,
        glb_out=str(out / "populated.glb"), usdz_out=None, usda_out=None, body_only=False, touch_up=TOUCH_UP_DEFAULT,
    ))




def _train(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401 (only whether it is installed: nothing but training needs it)
    except ImportError:
        raise InputError(None, "paak train needs torch: pip install 'paak-studio[train]'") from None
    from tqdm import tqdm

    from paak.keyframes.train import train_network

    bars: dict[str, tqdm] = {}

    def advance(stage: str, done: int, total: int, postfix: str) -> None:
        if stage not in bars:
            bars[stage] = tqdm(total=total, desc=stage, unit="clip" if stage == "loading" else "step",
                               file=sys.stderr, leave=False)
        bars[stage].set_postfix_str(postfix, refresh=False)
        bars[stage].update(done - bars[stage].n)

    try:
        report = train_network(
            args.corpus_dir, args.out, epochs=args.epochs, lr=args.lr,
            progress=lambda step, total, loss: advance("training", step, total, f"loss {loss:.4f}"),
            loading=lambda done, total, name: advance("loading", done, total, name),
        )
    finally:
        for bar in bars.values():
            bar.close()
    print(f"trained on {report.train_clips} clips ({report.held_out_clips} held out), {report.epochs} epochs, "
          f"lr {report.lr:g}: train loss {report.train_loss_before:.4f} -> {report.train_loss_after:.4f}, "
          f"held-out loss {report.held_out_loss_before:.4f} -> {report.held_out_loss_after:.4f}, "
          f"held-out Pearson {report.held_out_pearson:.3f}; wrote {args.out}")
    return 0
