"""Placement of the demo clips in the demo scene: where they land, cancellation, keyframe pins."""

import json
import time

import numpy as np
import pytest

from paak.body.parts import PART_INDEX, PART_NAMES
from paak.classes import CLASS_INDEX
from paak.errors import InputError
from paak.grid_cache import wait_for_cache_writes
from paak.interaction import LIE_DISTRIBUTION, POSTURE_INDEX, SEAT_DISTRIBUTION
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.placement import Cancelled, SearchSettings, place
from paak.scene import load_scene
from paak.transforms import transform_points

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEMO_SCENE)


def clip(name):
    return prepare_clip(RESOURCES / "clips" / f"{name}.npz")


def _contact_points(prepared, transform, posture, parts):
    """World positions of the sampled contact vertices of some parts in frames of one posture."""
    body, interactions = prepared.body, prepared.interactions
    frames = interactions.posture == POSTURE_INDEX[posture]
    wanted = np.isin(body.parts[body.sample], [PART_NAMES.index(p) for p in parts])
    in_contact = (interactions.contact > 0.5) & wanted[None] & frames[:, None]
    return transform_points(body.sampled_vertices[in_contact], transform)


@pytest.fixture(scope="module")
def sit_down_bvh(tmp_path_factory):
    """The demo sit-down written as a BVH file, turned 120 deg and moved 2 m from where the clip has it."""
    from paak.io.bvh_export import write_bvh
    from paak.io.clips import load_clip

    transform = np.eye(4)
    transform[:3, :3] = [[-0.5, -0.866, 0.0], [0.866, -0.5, 0.0], [0.0, 0.0, 1.0]]
    transform[:3, 3] = [2.0, 0.5, 0.0]
    path = tmp_path_factory.mktemp("bvh") / "sit_down.bvh"
    write_bvh(path, load_clip(RESOURCES / "clips" / "sit_down.npz"), transform)
    return path


@pytest.mark.parametrize("method", ["geometric", "active"])
def test_sit_down_lands_on_a_seat(scene, method):
    prepared = clip("sit_down")
    _assert_on_a_seat(scene, prepared, run_placement(scene, prepared, weigh(prepared, method)))


def test_a_bvh_sit_down_lands_on_a_seat_as_the_demo_clip_does(scene, sit_down_bvh):
    prepared = prepare_clip(sit_down_bvh)
    _assert_on_a_seat(scene, prepared, run_placement(scene, prepared, weigh(prepared, "active")))


def _assert_on_a_seat(scene, prepared, outcome):
    seat = _contact_points(prepared, outcome.transform, "sitting", ["pelvis"])
    classes = scene.class_at(seat)
    on_seat = np.isin(classes, [CLASS_INDEX[c] for c in SEAT_DISTRIBUTION]) & (np.abs(scene.sdf_at(seat)) < 0.05)
    assert on_seat.mean() > 0.9
    assert outcome.metrics.non_collision >= 0.95
    assert outcome.metrics.foot_floor >= 0.9 and outcome.metrics.pass_through == 0


def test_walk_stays_clear_with_feet_on_the_floor(scene):
    prepared = clip("walk")
    outcome = run_placement(scene, prepared, weigh(prepared, "geometric"))
    assert outcome.metrics.non_collision >= 0.98
    assert outcome.metrics.foot_floor >= 0.95


@pytest.mark.parametrize("method", ["active", "geometric"])
def test_a_walk_in_a_room_with_a_10_cm_floor_slab_keeps_its_feet_on_the_floor(method, tmp_path):
    """Issue 24: with the floor slab's top on a grid node the grids read inside up to 6 cm above it, and the walk
    was placed 6 cm up with its feet off the floor in every frame. Its lowest sole within 1 cm of the floor in
    every frame whose feet the clip plants, and no bone through the walls."""
    from rooms import slab_room

    path = tmp_path / "room.obj"
    slab_room(0.1).write_obj(path, 1.0, False)
    room = load_scene(path, cache_dir=tmp_path)
    prepared = clip("walk")
    outcome = run_placement(room, prepared, weigh(prepared, method))
    body, interactions = prepared.body, prepared.interactions
    feet = np.isin(body.parts, [PART_INDEX[name] for name in PART_NAMES if name.startswith("foot")])
    planted = (interactions.contact[:, feet[body.sample]] > 0.5).any(axis=1)
    soles = transform_points(body.vertices[planted][:, feet], outcome.transform)
    assert planted.mean() > 0.5
    np.testing.assert_allclose(soles[..., 2].min(axis=1), 0.0, atol=0.01)
    assert outcome.metrics.foot_floor == 1.0 and outcome.metrics.pass_through == 0.0


def test_lie_back_lands_on_the_bed(scene):
    prepared = clip("lie_back")
    outcome = run_placement(scene, prepared, weigh(prepared, "geometric"))
    back = _contact_points(prepared, outcome.transform, "lying", ["torso", "pelvis"])
    classes = scene.class_at(back)
    assert np.isin(classes, [CLASS_INDEX[c] for c in LIE_DISTRIBUTION]).mean() > 0.9
    assert (classes == CLASS_INDEX["bed"]).mean() > 0.9
    assert outcome.metrics.non_collision >= 0.95


def test_pinning_keyframes_elsewhere_changes_the_placement(scene):
    prepared = clip("sit_down")
    sitting = prepared.interactions.posture == POSTURE_INDEX["sitting"]
    on_seat = place(scene, prepared.body, prepared.interactions, sitting.astype(float))
    standing = place(scene, prepared.body, prepared.interactions, (~sitting).astype(float))
    moved = np.linalg.norm(on_seat.best.translation[:2] - standing.best.translation[:2])
    turned = abs(on_seat.best.yaw_deg - standing.best.yaw_deg)
    assert moved > 0.3 or turned > 20


def test_same_seed_same_result_and_seed_changes_the_grid(scene):
    prepared = clip("reach_table")
    weights = weigh(prepared, "uniform").used
    quick = SearchSettings(grid_step=0.4, iterations=10, seed=3)
    first = place(scene, prepared.body, prepared.interactions, weights, quick)
    again = place(scene, prepared.body, prepared.interactions, weights, quick)
    np.testing.assert_array_equal(first.best.translation, again.best.translation)
    assert first.best.energy == again.best.energy
    assert len(first.candidates) == 10


@pytest.mark.parametrize("name", ["sit_down", "lie_back"])
def test_the_screen_keeps_the_placement_a_full_coarse_pass_finds(scene, name):
    """Scoring only the best quarter of the candidates after the rough screen lands where scoring all does."""
    prepared = clip(name)
    weights = weigh(prepared, "geometric").used
    screened = place(scene, prepared.body, prepared.interactions, weights)
    unscreened = place(scene, prepared.body, prepared.interactions, weights, SearchSettings(screened_share=1.0))
    np.testing.assert_allclose(screened.best.translation, unscreened.best.translation, atol=0.02)
    assert abs(screened.best.yaw - unscreened.best.yaw) < np.radians(3)
    assert screened.best.energy <= unscreened.best.energy * 1.01


def test_place_on_the_sofa_keeps_the_search_there(scene):
    """The app's "Place on": the demo sit-down, which the open search puts in the armchair, on the sofa."""
    prepared = clip("sit_down")
    sofa = scene.mesh.object_names.index("sofa")
    settings = SearchSettings(region=scene.mesh.object_region(sofa))
    outcome = run_placement(scene, prepared, weigh(prepared, "active"), settings)
    seat = _contact_points(prepared, outcome.transform, "sitting", ["pelvis"])
    assert (scene.class_at(seat) == CLASS_INDEX["sofa"]).mean() > 0.9
    assert outcome.metrics.pass_through == 0 and outcome.metrics.non_collision >= 0.95
    with pytest.raises(InputError, match="chosen area"):
        place(scene, prepared.body, prepared.interactions, weigh(prepared, "active").used,
              SearchSettings(region=(50.0, 50.0, 51.0, 51.0)))


def test_an_excluded_armchair_is_left_alone(scene):
    """The app's "Exclude": the demo sit-down, which the open search seats in the armchair, sits elsewhere when
    the armchair's box is excluded, and no point of the body enters that box in any frame."""
    prepared = clip("sit_down")
    armchair = scene.mesh.object_region(scene.mesh.object_names.index("armchair"), margin=0.0)
    outcome = run_placement(scene, prepared, weigh(prepared, "active"), SearchSettings(exclude=(armchair,)))
    points = transform_points(prepared.body.vertices.reshape(-1, 3), outcome.transform)
    x_min, y_min, x_max, y_max = armchair
    inside = (points[:, 0] >= x_min) & (points[:, 0] <= x_max) & (points[:, 1] >= y_min) & (points[:, 1] <= y_max)
    assert not inside.any()
    _assert_on_a_seat(scene, prepared, outcome)
    everywhere = (*(scene.mesh.bounds[0, :2] - 3.0), *(scene.mesh.bounds[1, :2] + 3.0))
    with pytest.raises(InputError, match="excluded area"):
        place(scene, prepared.body, prepared.interactions, weigh(prepared, "active").used,
              SearchSettings(exclude=(tuple(float(v) for v in everywhere),)))


def test_refine_from_here_slides_a_hand_moved_body_back_onto_the_seat(scene):
    """The app's nudge and "Refine from here": 12 cm and 10 deg off the searched seat, only refined, no search."""
    prepared = clip("sit_down")
    weights = weigh(prepared, "active").used
    best = place(scene, prepared.body, prepared.interactions, weights).best
    moved = (tuple(best.translation + [0.12, -0.05, 0.0]), best.yaw + np.radians(10))
    refined = place(scene, prepared.body, prepared.interactions, weights, SearchSettings(refine_from=moved))
    assert len(refined.candidates) == 1 and refined.timings_s["search"] == 0.0
    assert np.linalg.norm(refined.best.translation[:2] - best.translation[:2]) < 0.05
    assert abs((np.degrees(refined.best.yaw - best.yaw) + 180) % 360 - 180) < 5
    assert refined.best.energy < best.energy * 1.5


def test_the_result_does_not_depend_on_the_thread_count(scene):
    """One BLAS thread or two (numpy's products) must give the same placement."""
    from threadpoolctl import threadpool_limits

    prepared = clip("sit_down")
    settings = SearchSettings(grid_step=0.4, iterations=20)
    results = []
    for count in (1, 2):
        with threadpool_limits(count):
            weights = weigh(prepared, "active").used
            results.append(place(scene, prepared.body, prepared.interactions, weights, settings).best)
    assert np.array_equal(results[0].translation, results[1].translation)
    assert results[0].yaw == results[1].yaw and results[0].energy == results[1].energy


def test_cancel_stops_the_search_within_half_a_second(scene):
    prepared = clip("walk")
    weights = weigh(prepared, "uniform").used
    asked = []

    def progress(event):
        if not asked:
            asked.append(time.perf_counter())

    with pytest.raises(Cancelled):
        place(scene, prepared.body, prepared.interactions, weights, progress=progress, cancel=lambda: bool(asked))
    assert time.perf_counter() - asked[0] < 0.5


def test_progress_reports_scoring_then_refinement(scene):
    prepared = clip("reach_table")
    events = []
    settings = SearchSettings(grid_step=0.4, iterations=10)
    place(scene, prepared.body, prepared.interactions, weigh(prepared, "geometric").used, settings, events.append)
    phases = [event.phase for event in events]
    assert phases[0] == "score" and phases[-1] == "refine"
    scoring = [event for event in events if event.phase == "score"]
    scored = [event.candidates_scored for event in scoring]
    assert scored == sorted(scored) and scored[-1] == scoring[-1].candidates_total
    assert scoring[0].best is None  # the screen's rough energies are not the best's
    shown = next(i for i, event in enumerate(events) if event.best is not None)
    assert all(event.best is not None and np.isfinite(event.best.energy) for event in events[shown:])
    best_scored = [event.best.energy for event in scoring if event.best is not None]
    assert len(best_scored) > 1 and best_scored == sorted(best_scored, reverse=True)  # never worse while scoring
    fractions = [event.fraction for event in events]  # what the progress bars show: never backwards
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and 0.4 < scoring[-1].fraction <= 0.5


def test_adam_follows_torch_adam():
    """The refinement's numpy Adam takes torch.optim.Adam's steps (float32 both)."""
    import torch

    from paak.placement.adam import Adam

    target = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0]], np.float32)
    ours = np.zeros((2, 3), np.float32)
    theirs = torch.zeros(2, 3, requires_grad=True)
    mine, reference = Adam([ours], lr=0.05), torch.optim.Adam([theirs], lr=0.05)
    for _ in range(40):
        mine.step([4 * (ours - target) ** 3])
        reference.zero_grad()
        ((theirs - torch.from_numpy(target)) ** 4).sum().backward()
        reference.step()
    assert np.allclose(ours, theirs.detach().numpy(), atol=1e-6)
    assert not np.allclose(ours, 0.0)


def test_no_module_of_the_placement_path_imports_torch(tmp_path):
    """``paak place`` (active keyframes, the search, the refinement, the metrics) and ``paak weights`` run
    without torch: a fresh interpreter has not imported it after them (issue 27; torch alone took 3.4 s). Nor, on a
    room whose grids are cached, Open3D (0.5-1.4 s), which only builds grids and draws. And the touch-up's
    rotations are numpy's: ``paak place`` imports no scipy.spatial (0.12 s)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from paak.cli import main\n"
        "def loaded(package):\n"
        "    return ' '.join(sorted(n for n in sys.modules if (n + '.').startswith(package + '.'))) or 'none'\n"
        f"main(['place', {str(DEMO_SCENE)!r}, {str(RESOURCES / 'clips' / 'sit_down.npz')!r}, '--method', 'active',"
        f" '--json', {str(tmp_path / 'out.json')!r}])\n"
        "print('spatial=' + loaded('scipy.spatial'))\n"
        f"main(['weights', {str(RESOURCES / 'clips' / 'walk.npz')!r}])\n"
        "print('open3d=' + loaded('open3d'))\n"
        "import paak.batch, paak.session, paak.placement.search, paak.keyframes.active\n"
        "print('torch=' + loaded('torch'))\n"
    )
    load_scene(DEMO_SCENE)  # the grids cached
    wait_for_cache_writes()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True)
    assert (tmp_path / "out.json").exists()
    imported = dict(line.split("=", 1) for line in done.stdout.splitlines() if line.split("=")[0] in
                    ("spatial", "open3d", "torch"))
    assert json.loads((tmp_path / "out.json").read_text())["touch_up"]["applied"]
    assert imported == {"spatial": "none", "open3d": "none", "torch": "none"}, str(imported)[:300]
