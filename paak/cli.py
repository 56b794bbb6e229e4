"""The ``paak`` command (design 5): info, weights, place, populate, batch, cache, evaluate, export-bvh, demo."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from paak import __version__
from paak.errors import InputError
from paak.io.atomic import write_json
from paak.io.formats import is_scene
from paak.io.orientation import UP_AXES

if TYPE_CHECKING:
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


def _warn(line: str) -> None:
    sys.stderr.write(f"paak: warning: {line}\n")


def _load_scene(path: str, scale: float | None = None, up: str | None = None) -> Scene:
    from paak.jobs import open_scene

    return open_scene(path, scale, up, warn=_warn)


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
    # Coordinate by coordinate: the skinned vertices are a transposed view, and reshaping them copies 25 MB.
    low = np.array([body.vertices[..., axis].min() for axis in range(3)])
    high = np.array([body.vertices[..., axis].max() for axis in range(3)])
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
    from paak.jobs import clip_weights

    record = clip_weights(args.clip, args.body_model)
    if args.json_out:
        write_json(args.json_out, record)
        return 0
    print(f"{'frame':>5} {'posture':<10} {'class':<10} {'W_s':>6} {'W_m':>7} {'K_g':>6} {'K_g^':>6} "
          f"{'W_d':>6} {'K_a':>6}")
    for t in range(len(record["K_g"])):
        print(f"{t:>5} {record['posture'][t]:<10} {record['frame_class'][t]:<10} {record['W_s'][t]:>6.0f} "
              f"{record['W_m'][t]:>7.4f} {record['K_g'][t]:>6.3f} {record['K_g_hat'][t]:>6.3f} "
              f"{record['W_d'][t]:>6.3f} {record['K_a'][t]:>6.3f}")
    return 0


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


def _place(args: argparse.Namespace) -> int:
    from paak.jobs import place_clip, touch_up_line
    from paak.metrics import doubts

    record, outcome = place_clip(args.scene, args.clip, method=args.method, seed=args.seed, keyframes=args.keyframes,
                                 body_model=args.body_model, scale=args.scale, up=args.up, json_out=args.json_out,
                                 npz_out=args.npz_out, glb_out=args.glb_out, usdz_out=args.usdz_out,
                                 usda_out=args.usda_out, body_only=args.body_only, progress=_TerminalProgress,
                                 warn=_warn, touch_up=args.touch_up)
    best = outcome.result.best
    metrics = outcome.metrics
    print(f"placed {Path(args.clip).name} in {Path(args.scene).name} ({args.method}): "
          f"translation {np.round(best.translation, 3).tolist()} yaw {best.yaw_deg:.1f} deg "
          f"energy {best.energy:.4g}")
    print(f"metrics: non-collision {metrics.non_collision:.3f}  contact {metrics.contact:.3f}  "
          f"semantic {metrics.semantic_match:.3f}  foot-floor {metrics.foot_floor:.3f}  "
          f"pass-through {metrics.pass_through:.3f}  ({record['timings_s']['total']:.2f} s)")
    if "touch_up" in record:
        print(touch_up_line(record["touch_up"]))
    found = doubts(metrics)
    for doubt in found:
        _warn(doubt)
    if found:
        sys.stderr.write("paak: try --seed, or --keyframes to pin the frames that matter\n")
    return 0


def _populate(args: argparse.Namespace) -> int:
    from paak.jobs import populate_scene

    started = time.perf_counter()
    record = populate_scene(args.scene, args.clips, count=args.count, method=args.method, seed=args.seed,
                            body_model=args.body_model, scale=args.scale, up=args.up, json_out=args.json_out,
                            npz_out=args.npz_out, glb_out=args.glb_out, usdz_out=args.usdz_out,
                            usda_out=args.usda_out, project_out=args.project_out, progress=_TerminalProgress,
                            warn=_warn, touch_up=args.touch_up)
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


def _evaluate(args: argparse.Namespace) -> int:
    from paak.jobs import evaluate_placement

    metrics = evaluate_placement(args.scene, args.clip, args.placement, body_model=args.body_model, scale=args.scale,
                                 up=args.up, json_out=args.json_out, warn=_warn)
    print("  ".join(f"{name} {value:.3f}" for name, value in metrics.items()))
    return 0


def _export_bvh(args: argparse.Namespace) -> int:
    from paak.jobs import export_placement_bvh

    clip = export_placement_bvh(args.placement, args.out)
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
