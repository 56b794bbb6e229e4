"""Scene grids: cold and cached build time, memory and answers, now against an earlier revision, in one run.

Run: .venv/bin/python benchmarks/bench_grids.py [--before REV] [--repeats 2]

Rooms: the demo living room and an apartment of four of them side by side (2 x 2, 15.6 x 10.5 m). Each figure is
measured in a fresh process (peak memory is the process's maximum resident set): ``compute_grids`` of ``--before``'s
``paak/grids.py`` and of this tree's, alternating ``--repeats`` times (each with its import of Open3D and libigl),
cold grids (``build_scene`` with an empty cache, until the grids are ready: the cache file is written behind),
cached grids, and a placement of the demo sit-down on cached grids. ``--before`` (default: the commit before the
coarse-to-fine pyramid) also builds the demo's grids with that revision's code and compares answers node by node
with Open3D's exact distance.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np

from paak.io.scene_mesh import SceneMesh

ROOT = Path(__file__).resolve().parents[1]
CELL = 0.02  # build_scene's default
BEFORE = "4a0da72"  # main before the pyramid: dense exact distances on a grid twice as coarse


def tiled(mesh: SceneMesh, columns: int, rows: int) -> SceneMesh:
    """``mesh`` repeated on a columns x rows layout, each copy its own objects (an apartment of equal rooms)."""
    size = mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)
    copies = [(c, r) for c in range(columns) for r in range(rows)]
    shift = [np.array([c * size[0], r * size[1], 0.0], np.float32) for c, r in copies]
    objects = len(mesh.object_names)
    return replace(mesh,
                   vertices=np.concatenate([mesh.vertices + s for s in shift]),
                   faces=np.concatenate([mesh.faces + i * len(mesh.vertices) for i in range(len(copies))]),
                   face_class=np.tile(mesh.face_class, len(copies)),
                   face_object=np.concatenate([mesh.face_object + i * objects for i in range(len(copies))]),
                   object_names=[f"{name}.{i}" for i in range(len(copies)) for name in mesh.object_names],
                   object_classes=np.tile(mesh.object_classes, len(copies)),
                   face_material=np.tile(mesh.face_material, len(copies)),
                   vertex_colors=None if mesh.vertex_colors is None else np.tile(mesh.vertex_colors, (len(copies), 1)),
                   digest=f"{mesh.digest}|tiled {columns}x{rows}")


def room(name: str) -> SceneMesh:
    from paak.io.scenes import load_scene_mesh
    from paak.pipeline import DEMO_SCENE

    mesh = load_scene_mesh(DEMO_SCENE)
    return mesh if name == "demo" else tiled(mesh, 2, 2)


def grids_module(revision: str, folder: Path) -> ModuleType:
    """``paak/grids.py`` as it was at ``revision``, imported from a copy in ``folder``."""
    source = subprocess.run(["git", "show", f"{revision}:paak/grids.py"], check=True, capture_output=True,
                            text=True, cwd=ROOT).stdout
    path = folder / "grids_before.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("grids_before", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while it runs
    spec.loader.exec_module(module)
    return module


def measure(task: str, name: str, cache: str) -> dict:
    """One figure in this process: 'cold', 'cached' or 'place' on room ``name`` with grid cache ``cache``, or
    'compute-REV': the grids computed by revision REV's code ('compute-now': this tree's)."""
    from paak.scene import build_scene, grid_box

    mesh = room(name)
    if task.startswith("compute-"):
        lo, shape = grid_box(mesh, CELL)  # build_scene's default cell and padding, as "cold" below
        revision = task.removeprefix("compute-")
        started = time.perf_counter()  # as build_scene's cold path: Open3D and libigl imported on the way
        with tempfile.TemporaryDirectory() as folder:
            module = importlib.import_module("paak.grids") if revision == "now" else grids_module(revision,
                                                                                                  Path(folder))
            module.compute_grids(mesh, lo, CELL, shape, lambda *_: None)
        return {"seconds": time.perf_counter() - started, "cells": int(np.prod(shape)), "shape": shape,
                "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    started = time.perf_counter()
    scene = build_scene(mesh, cache_dir=cache)
    seconds = time.perf_counter() - started
    if task == "place":
        from paak.pipeline import RESOURCES, prepare_clip, run_placement, weigh

        clip = prepare_clip(RESOURCES / "clips" / "sit_down.npz")
        started = time.perf_counter()
        run_placement(scene, clip, weigh(clip, "active"))
        seconds = time.perf_counter() - started
    return {"seconds": seconds, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "cells": int(np.prod(scene.shape)), "shape": scene.shape}


def in_process(task: str, name: str, cache: str) -> dict:
    """``measure`` in a fresh Python process, so that its peak memory is its own."""
    out = subprocess.run([sys.executable, __file__, "--measure", task, name, cache], check=True,
                         capture_output=True, text=True, cwd=ROOT)
    return json.loads(out.stdout.splitlines()[-1])


def compare_with(revision: str) -> None:
    """Build the demo grids with ``revision``'s paak/grids.py and now, and compare both with exact distances."""
    import open3d as o3d

    import paak.grids
    from paak.scene import build_scene

    with tempfile.TemporaryDirectory() as folder:
        before = grids_module(revision, Path(folder))
        mesh = room("demo")
        with tempfile.TemporaryDirectory() as cache:
            scene = build_scene(mesh, cache_dir=cache)
        origin, cell, shape = scene.origin, scene.cell, scene.shape
        started = time.perf_counter()
        sdf_before, classes_before, floor_before = before.compute_grids(mesh, origin, cell, shape, lambda *_: None)
        print(f"{revision} grids in this process: {time.perf_counter() - started:.2f} s")
    flat = np.random.default_rng(0).choice(sdf_before.size, 200_000, replace=False)
    points = origin + cell * np.stack(np.unravel_index(flat, shape), axis=1)
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    exact = raycaster.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
    above = points[:, 2] > 1e-3  # below the floor top both are the depth
    now, then = scene.sdf.reshape(-1)[flat], sdf_before.reshape(-1)[flat]
    print("\n| distance to a surface | nodes | now - exact: max, 99 % (cm) | before - exact (cm) "
          "| |now| - |before| (cm) |")
    print("|---|---:|---|---|---|")
    band = paak.grids.EXACT_BAND_CELLS * cell
    for lo, hi in ((0, band), (band, 2 * band), (2 * band, 0.5), (0.5, 99.0)):
        m = above & (exact > lo) & (exact <= hi)
        err_now, err_then = np.abs(np.abs(now[m]) - exact[m]), np.abs(np.abs(then[m]) - exact[m])
        diff = np.abs(np.abs(now[m]) - np.abs(then[m]))  # the sign apart (counted below)
        print(f"| {lo:.2f}-{hi:.2f} m | {m.sum()} | {100 * err_now.max():.2f}, {100 * np.percentile(err_now, 99):.2f} "
              f"| {100 * err_then.max():.2f}, {100 * np.percentile(err_then, 99):.2f} "
              f"| {100 * diff.max():.2f}, {100 * np.percentile(diff, 99):.2f} |")
    near = np.abs(then) <= 0.1
    class_now, class_then = scene.classes.reshape(-1)[flat], classes_before.reshape(-1)[flat]
    classes_differ = near & (class_now != class_then)
    floors_equal = np.array_equal(scene.floor_height, floor_before, equal_nan=True)
    signs_differ = np.sign(now) != np.sign(then)
    off_surface = (np.abs(now) > 1e-5) & (np.abs(then) > 1e-5)  # on a surface one may be 0 and the other 6e-6 m
    not_ties = not_a_tie(mesh, points, class_now, class_then, classes_differ)
    print(f"\nsign differs on {np.mean(signs_differ) * 100:.4f} % of nodes, on "
          f"{np.mean(signs_differ[off_surface]) * 100:.4f} % of those more than 1e-5 m off a surface; class differs "
          f"on {np.mean(classes_differ[near]) * 100:.3f} % of nodes within 10 cm, {np.mean(not_ties[near]) * 100:.3f} "
          f"% not a tie; floor height equal: {floors_equal}")


def not_a_tie(mesh: SceneMesh, points: np.ndarray, one: np.ndarray, other: np.ndarray, where: np.ndarray) -> np.ndarray:
    """[N] bool, at ``where``: the nearest triangle of class ``one`` and of class ``other`` differ in distance by more
    than 1e-5 m (else either class is an answer)."""
    import open3d as o3d

    def distance_to(classes: np.ndarray) -> np.ndarray:
        out = np.zeros(len(classes), np.float32)
        for c in np.unique(classes):
            raycaster = o3d.t.geometry.RaycastingScene()
            faces = mesh.faces[mesh.face_class == c].astype(np.uint32)
            raycaster.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(faces))
            out[classes == c] = raycaster.compute_distance(
                o3d.core.Tensor(points[where][classes == c].astype(np.float32))).numpy()
        return out

    differ = np.zeros(len(points), bool)
    differ[where] = np.abs(distance_to(one[where]) - distance_to(other[where])) > 1e-5
    return differ


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=BEFORE)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--measure", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(*args.measure)))
        return
    print(f"| room | cells | compute s ({args.before}) | its peak MB | compute s (now) | its peak MB | cold s "
          "| cold peak MB | cached s | placement s (cached grids) | placement peak MB |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in ("demo", "apartment"):
        with tempfile.TemporaryDirectory() as cache:
            runs = [(in_process(f"compute-{args.before}", name, cache), in_process("compute-now", name, cache))
                    for _ in range(args.repeats)]  # alternating: the machine's load moves both alike
            cold = in_process("cold", name, cache)
            cached = min((in_process("cached", name, cache) for _ in range(args.repeats)), key=lambda r: r["seconds"])
            place = in_process("place", name, cache)
        (before, before_peak), (now, now_peak) = ((min(run[i]["seconds"] for run in runs),
                                                   max(run[i]["peak_mb"] for run in runs)) for i in (0, 1))
        print(f"| {name} | {cold['cells'] / 1e6:.1f} M | {before:.2f} | {before_peak:.0f} | "
              f"{now:.2f} | {now_peak:.0f} | {cold['seconds']:.2f} | {cold['peak_mb']:.0f} | "
              f"{cached['seconds']:.2f} | {place['seconds']:.2f} | {place['peak_mb']:.0f} |", flush=True)
        print("  each run (before, now):", ", ".join(f"{b['seconds']:.2f} {n['seconds']:.2f}" for b, n in runs))
    compare_with(args.before)


if __name__ == "__main__":
    main()
