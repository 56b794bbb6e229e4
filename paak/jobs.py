"""The jobs the commands run, as library functions: place a clip, populate a scene, read a placement, write a
placed clip as BVH. ``paak.cli`` parses the arguments, calls these and prints; ``paak.batch`` runs the first two in
its workers. Each writes the outputs asked for atomically and raises ``InputError`` on bad input.

Progress and warnings go where the caller says: ``progress`` makes a display for each search (the command line's
bar; none in a batch), ``warn`` gets each warning of the scene's grids as one ``path: warning`` line.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from paak import __version__
from paak.classes import CLASS_NAMES
from paak.errors import InputError
from paak.io.atomic import write_json, write_npz
from paak.io.json_file import read_json

if TYPE_CHECKING:
    from paak.io.clips import Clip
    from paak.pipeline import PlacementOutcome
    from paak.placement import Progress
    from paak.scene import Scene


class ProgressDisplay(Protocol):
    """What shows one search's progress: called with each ``Progress``, closed when the search ends."""

    def __call__(self, progress: Progress) -> None: ...

    def close(self) -> None: ...


def open_scene(path: str, scale: float | None = None, up: str | None = None,
               warn: Callable[[str], None] | None = None) -> Scene:
    """The scene with its grids (through the cache); ``warn`` gets each grid warning as ``path: warning``."""
    from paak.scene import load_scene

    scene = load_scene(path, scale=scale, up=up)
    if warn is not None:
        for warning in scene.grid_warnings:
            warn(f"{path}: {warning}")
    return scene


def _search(place: Callable[[ProgressDisplay | None], PlacementOutcome],
            progress: Callable[[], ProgressDisplay] | None) -> PlacementOutcome:
    """One search, with a progress display of its own (closed however the search ends) when one is asked for."""
    display = progress() if progress is not None else None
    try:
        return place(display)
    finally:
        if display is not None:
            display.close()


def place_clip(scene_path: str, clip_path: str, *, method: str, seed: int = 0, keyframes: str | None = None,
               body_model: str | None = None, scale: float | None = None, up: str | None = None,
               scene: Scene | None = None, json_out: str | Path | None = None, npz_out: str | Path | None = None,
               glb_out: str | Path | None = None, usdz_out: str | Path | None = None,
               usda_out: str | Path | None = None, body_only: bool = False,
               progress: Callable[[], ProgressDisplay] | None = None, warn: Callable[[str], None] | None = None,
               touch_up: bool = False) -> tuple[dict, PlacementOutcome]:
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

    check_usd_outputs(usdz_out, usda_out)
    started = time.perf_counter()
    scene = scene if scene is not None else open_scene(scene_path, scale, up, warn)
    scene_loaded = time.perf_counter()
    prepared = prepare_clip(clip_path, body_model)
    weighed_at = time.perf_counter()
    weights = weigh(prepared, method, keyframes)
    keyframes_at = time.perf_counter()
    outcome = _search(lambda display: run_placement(scene, prepared, weights, SearchSettings(seed=seed), display),
                      progress)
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
        export_scene(meshes, [PlacedBody(Path(clip_path).stem, prepared.body, outcome.transform)],
                     glb_out, usdz_out, usda_out)
    return record, outcome


def check_usd_outputs(usdz_out: str | Path | None, usda_out: str | Path | None) -> None:
    """Before any placement runs: usd-core is installed and the USD outputs have their suffixes (one-line errors)."""
    if usdz_out or usda_out:
        from paak.io.usd_export import check_target

        for path, suffix in ((usdz_out, ".usdz"), (usda_out, ".usda")):
            if path:
                check_target(path, suffix)


def export_scene(meshes: list, bodies: list, glb_out: str | Path | None, usdz_out: str | Path | None,
                 usda_out: str | Path | None, one_animation: str | None = None) -> None:
    """The scene and its placed bodies as each file asked for: GLB, USDZ, USDA."""
    if glb_out:
        from paak.io.gltf_export import export_glb

        export_glb(glb_out, meshes, bodies, one_animation=one_animation)
    for usd_out in (usdz_out, usda_out):
        if usd_out:
            from paak.io.usd_export import export_usd

            export_usd(usd_out, meshes, bodies)


def touch_up_line(record: dict) -> str:
    """The touch-up report of a record as the terminal's line."""
    from paak.metrics import Metrics
    from paak.touchup import TouchUpReport

    fields = {key: value for key, value in record.items() if key != "motion"}
    fields["metrics_before"], fields["metrics_after"] = (Metrics.from_dict(fields[key]) for key in
                                                         ("metrics_before", "metrics_after"))
    return TouchUpReport(**fields).summary()


def populate_scene(scene_path: str, clip_paths: Sequence[str], *, count: int = 1, method: str, seed: int = 0,
                   body_model: str | None = None, scale: float | None = None, up: str | None = None,
                   scene: Scene | None = None, json_out: str | Path | None = None, npz_out: str | Path | None = None,
                   glb_out: str | Path | None = None, usdz_out: str | Path | None = None,
                   usda_out: str | Path | None = None, project_out: str | Path | None = None,
                   progress: Callable[[], ProgressDisplay] | None = None, warn: Callable[[str], None] | None = None,
                   report: Callable[[str], None] = print, touch_up: bool = False) -> dict:
    """Place ``count`` actors per clip, each clear of the others (each touched up if asked, before the next is
    placed), write the outputs asked for (``paak populate``; ``paak batch`` passes its shared ``scene``) and give
    the populate record; ``report`` gets a line per actor."""
    from paak.pipeline import placed_vertices, placement_record, prepare_clip, touch_up_record
    from paak.session import Config, Session, touch_up_actor, write_project

    if count < 1:
        raise InputError(None, f"--count must be 1 or more, got {count}")
    check_usd_outputs(usdz_out, usda_out)
    scene = scene if scene is not None else open_scene(scene_path, scale, up, warn)
    session = Session(scene_path=scene_path, scene=scene)
    config = Config(method=method, seed=seed)
    for clip in clip_paths:
        prepared = prepare_clip(clip, body_model)
        for _ in range(count):
            session.add_actor(clip, prepared, config=config).touch_up = touch_up  # as the project will say
    records = {}
    for actor in session.placement_order():
        begun = time.perf_counter()
        outcome = _search(partial(session.place, actor), progress)
        touched = {}
        if touch_up:  # before the next actor is placed: it meets this one as touched up (``Actor.shown``)
            actor.touch_up, actor.touched = True, touch_up_actor(scene, actor, body_model)
            fitted = actor.touched.report
            outcome = replace(outcome, metrics=fitted.metrics_after)
            touched = {"touch_up": touch_up_record(actor.shown, fitted)}
        seconds = time.perf_counter() - begun
        records[actor.name] = {**placement_record(scene_path, actor.shown, outcome,
                                                  {**outcome.timings_s, "total": seconds}),
                               "name": actor.name, "start_frame": actor.start_frame, **touched}
        best, m = outcome.result.best, outcome.metrics
        report(f"{actor.name}: {Path(actor.clip_path).name} at {np.round(best.translation[:2], 2).tolist()} "
               f"yaw {best.yaw_deg:.0f} deg  non-collision {m.non_collision:.3f}  contact {m.contact:.3f}  "
               f"semantic {m.semantic_match:.3f}  foot-floor {m.foot_floor:.3f}  pass-through {m.pass_through:.3f}  "
               f"({seconds:.1f} s)")
        if touched:
            report(f"{actor.name}: {touch_up_line(touched['touch_up'])}")
    record = {"version": __version__, "scene": str(scene_path), "actors": [records[a.name] for a in session.actors],
              "metrics": {"inter_actor": session.inter_actor()}}
    if json_out:
        write_json(json_out, record)
    if npz_out:  # per actor k, in the order of the record's actors: vertices_k [T, N, 3] world, faces_k, frames_k
        arrays: dict[str, np.ndarray] = {}
        for k, actor in enumerate(session.actors):
            arrays |= {f"vertices_{k}": placed_vertices(actor.shown.body, actor.transform),
                       f"faces_{k}": actor.shown.body.faces, f"frames_{k}": actor.shown.clip.source_frames}
        write_npz(npz_out, False, names=np.array([a.name for a in session.actors]), **arrays)
    if glb_out or usdz_out or usda_out:
        from paak.io.gltf_export import PlacedBody, scene_export_meshes

        bodies = [PlacedBody(a.name, a.shown.body, a.transform, (*a.colour, 1.0), a.start_frame)
                  for a in session.actors]
        export_scene(scene_export_meshes(scene.mesh), bodies, glb_out, usdz_out, usda_out, one_animation="populated")
    if project_out:
        write_project(project_out, session)
    return record



def clip_weights(clip_path: str, body_model: str | None = None) -> dict:
    """The active keyframe weights of a clip and what they are made of, per frame (``paak weights``): the
    geometric parts (W_s, W_m, K_g), the network's K_g_hat, the diversity W_d, K_a, each frame's posture and its
    most frequent contact class."""
    from paak.pipeline import prepare_clip, weigh

    prepared = prepare_clip(clip_path, body_model)
    weights = weigh(prepared, "active")
    assert weights.K_g_hat is not None and weights.W_d is not None and weights.K_a is not None  # the active method's
    g = weights.geometric
    return {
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
        "frame_class": [CLASS_NAMES[_frame_dominant(row)] for row in prepared.interactions.class_labels],
        "posture": prepared.interactions.posture_names,
    }


def _frame_dominant(labels: np.ndarray) -> int:
    """The most frequent non-void label of one frame (floor counts here), or void."""
    counts = np.bincount(labels, minlength=len(CLASS_NAMES))
    counts[0] = 0
    return int(counts.argmax()) if counts.any() else 0


def read_placement(path: str) -> np.ndarray:
    """The [4, 4] transform of a placement JSON (``paak place --json``)."""
    data = read_json(path)
    try:
        transform = np.asarray(data["transform"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise InputError(path, 'expected a placement JSON with a 4x4 "transform"') from None
    if transform.shape != (4, 4) or not np.isfinite(transform).all():
        raise InputError(path, f'"transform" must be a finite 4x4 matrix, got shape {transform.shape}')
    return transform


def evaluate_placement(scene_path: str, clip_path: str, placement: str, *, body_model: str | None = None,
                       scale: float | None = None, up: str | None = None, json_out: str | Path | None = None,
                       warn: Callable[[str], None] | None = None) -> dict[str, float]:
    """The metrics of a placement JSON's transform for a clip in a scene (``paak evaluate``), written if asked."""
    from paak.metrics import evaluate
    from paak.pipeline import prepare_clip

    transform = read_placement(placement)
    scene = open_scene(scene_path, scale, up, warn)
    prepared = prepare_clip(clip_path, body_model)
    metrics = evaluate(scene, prepared.body, prepared.interactions, transform).as_dict()
    if json_out:
        write_json(json_out, {"scene": scene_path, "clip": clip_path, "metrics": metrics})
    return metrics


def export_placement_bvh(placement: str, out: str | Path) -> Clip:
    """Write a placement JSON's clip (touched up if the placement was) as BVH in the world frame; the clip."""
    from paak.io.bvh_export import write_bvh
    from paak.pipeline import touched_up_clip
    from paak.readers import read_clip

    transform = read_placement(placement)
    clip_path = read_json(placement).get("clip")
    if not isinstance(clip_path, str):
        raise InputError(placement, 'expected a placement JSON naming its "clip"')
    clip = read_clip(clip_path)
    if clip.kind != "smplx":
        raise InputError(clip_path, "a mesh sequence has no skeleton to write as BVH")
    clip = touched_up_clip(placement, clip)
    write_bvh(out, clip, transform)
    return clip
