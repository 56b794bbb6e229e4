"""Many people in one scene (issue 11): the session, placement against other actors, projects, ``paak populate``."""

import json
import shutil
import subprocess
from pathlib import Path

import igl
import numpy as np
import pygltflib
import pytest

from paak.cli import main
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip
from paak.scene import load_scene
from paak.session import Config, Session, read_project, write_project
from paak.transforms import transform_points

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
CLIPS = RESOURCES / "clips"


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEMO_SCENE)


def _seated_pelvis(actor) -> np.ndarray:
    return transform_points(actor.prepared.body.joints[-1, 0], actor.transform)


def test_two_sitters_take_two_seats_and_never_touch(scene):
    session = Session(scene_path=str(DEMO_SCENE), scene=scene)
    prepared = prepare_clip(CLIPS / "sit_down.npz")
    first, second = (session.add_actor(CLIPS / "sit_down.npz", prepared) for _ in range(2))
    assert second.name == "sit_down 2" and first.colour != second.colour
    session.place_all()
    assert first.placed and second.placed
    assert np.linalg.norm(_seated_pelvis(first)[:2] - _seated_pelvis(second)[:2]) > 0.4  # not one seat
    inter = session.inter_actor()
    assert inter["closest_m"] > 0 and inter["touching_frames"] == 0
    assert first.metrics.pass_through == 0 and second.metrics.pass_through == 0


def test_a_walk_placed_after_a_sitter_never_intersects_it(scene):
    session = Session(scene_path=str(DEMO_SCENE), scene=scene)
    sitter = session.add_actor(CLIPS / "sit_down.npz", prepare_clip(CLIPS / "sit_down.npz"))
    session.place(sitter)
    walker = session.add_actor(CLIPS / "walk.npz", prepare_clip(CLIPS / "walk.npz"))
    walker.start_frame = 20
    assert len(session.obstacles_for(walker)) == 1
    session.place(walker)
    inter = session.inter_actor()
    assert inter["closest_m"] > 0 and inter["touching_frames"] == 0
    assert session.timeline_frames == 20 + walker.frames
    # Checked on the meshes too, as a player shows them (each holding its first and last pose): no vertex of the
    # walker inside the sitter at any frame of the timeline.
    sitter_body, walker_body = sitter.ready.body, walker.ready.body
    for frame in range(session.timeline_frames):
        inside = igl.fast_winding_number(
            transform_points(sitter_body.vertices[sitter.clip_frame(frame)], sitter.transform).astype(np.float64),
            sitter_body.faces,
            transform_points(walker_body.vertices[walker.clip_frame(frame)], walker.transform).astype(np.float64))
        assert (np.abs(inside) < 0.5).all(), f"scene frame {frame}"


def test_place_all_keeps_locked_actors_and_places_the_most_constrained_first(scene):
    session = Session(scene_path=str(DEMO_SCENE), scene=scene)
    walker = session.add_actor(CLIPS / "walk.npz", prepare_clip(CLIPS / "walk.npz"))
    lier = session.add_actor(CLIPS / "lie_back.npz", prepare_clip(CLIPS / "lie_back.npz"))
    sitter = session.add_actor(CLIPS / "sit_down.npz", prepare_clip(CLIPS / "sit_down.npz"))
    assert session.placement_order() == [lier, sitter, walker]
    session.place(walker)
    walker.locked = True
    kept = walker.transform.copy()
    assert session.place_all() == [lier, sitter]
    assert np.array_equal(walker.transform, kept) and lier.placed and sitter.placed


def test_version_1_project_opens_as_one_actor(tmp_path):
    path = tmp_path / "old.paak.json"
    path.write_text(json.dumps({
        "format": "paak-studio-project", "version": 1, "scene": str(DEMO_SCENE), "clip": str(CLIPS / "walk.npz"),
        "settings": {"method": "geometric", "lambda_m": 0.3}, "weights": [1.0] * 82,
        "placement": {"candidates": [{"translation": [1, 2, 0], "yaw": 0.5, "energy": 3.0}], "chosen": 0},
        "frame": 12}))
    session = read_project(path)
    assert session.scene_path == str(DEMO_SCENE) and session.frame == 12 and len(session.actors) == 1
    actor = session.actors[0]
    assert actor.name == "walk" and actor.config.method == "geometric" and actor.config.lambda_m == 0.3
    assert actor.used.shape == (82,) and actor.placed and np.allclose(actor.transform[:3, 3], [1, 2, 0])


def test_version_2_project_round_trip(tmp_path):
    session = Session(scene_path=str(DEMO_SCENE))
    actor = session.add_actor(CLIPS / "walk.npz", config=Config(method="uniform", seed=3))
    actor.start_frame, actor.locked, actor.used = 15, True, np.linspace(0, 1, 82)
    session.add_actor(CLIPS / "sit_down.npz", name="guest")
    session.exclude = [(2.5, 4.0, 3.5, 4.8), (0.0, 0.0, 1.0, 0.5)]
    path = tmp_path / "two.paak.json"
    write_project(path, session)
    again = read_project(path)
    assert [a.name for a in again.actors] == ["walk", "guest"] and again.exclude == session.exclude
    assert again.search_settings(again.actors[0]).exclude == tuple(session.exclude)
    first = again.actors[0]
    assert first.config == Config(method="uniform", seed=3) and first.start_frame == 15 and first.locked
    assert np.allclose(first.used, actor.used) and first.colour == pytest.approx(actor.colour)


def test_a_bad_excluded_area_is_an_input_error(tmp_path):
    from paak.errors import InputError

    path = tmp_path / "bad.paak.json"
    path.write_text(json.dumps({"format": "paak-studio-project", "version": 2, "scene": str(DEMO_SCENE),
                                "exclude": [[1, 1, 0, 2]], "actors": []}))
    with pytest.raises(InputError, match="excluded area"):
        read_project(path)


@pytest.mark.parametrize("problem, record", [
    ("start", {"start_frame": -3}),
    ("unknown method", {"settings": {"method": "magic"}}),
])
def test_bad_project_actors_are_input_errors(tmp_path, capsys, problem, record):
    path = tmp_path / "bad.paak.json"
    path.write_text(json.dumps({"format": "paak-studio-project", "version": 2, "scene": str(DEMO_SCENE),
                                "actors": [{"name": "a", "clip": str(CLIPS / "walk.npz"), **record}]}))
    from paak.errors import InputError

    with pytest.raises(InputError, match=problem):
        read_project(path)


def test_populate_writes_json_glb_and_project(tmp_path, capsys):
    out = tmp_path / "pop"
    code = main(["populate", str(DEMO_SCENE), str(CLIPS / "sit_down.npz"), str(CLIPS / "walk.npz"), "--count", "1",
                 "--json", str(out / "pop.json"), "--glb", str(out / "pop.glb"),
                 "--project", str(out / "pop.paak.json")])
    printed = capsys.readouterr().out
    assert code == 0 and "sit_down:" in printed and "walk:" in printed and "closest approach" in printed
    record = json.loads((out / "pop.json").read_text())
    assert set(record) == {"version", "scene", "actors", "metrics"} and record["scene"] == str(DEMO_SCENE)
    assert [a["name"] for a in record["actors"]] == ["sit_down", "walk"]
    for actor in record["actors"]:
        assert {"transform", "translation", "yaw_deg", "candidates", "weights", "metrics", "name", "start_frame",
                "frames", "fps"} <= set(actor)
        assert np.asarray(actor["transform"]).shape == (4, 4) and actor["metrics"]["pass_through"] == 0.0
    inter = record["metrics"]["inter_actor"]
    assert set(inter) == {"closest_m", "penetration_m", "touching_frames"}
    assert inter["closest_m"] > 0 and inter["penetration_m"] == 0
    gltf = pygltflib.GLTF2().load(str(out / "pop.glb"))
    assert [a.name for a in gltf.animations] == ["populated"]
    animated = {gltf.nodes[c.target.node].name.split("_", 1)[0] for c in gltf.animations[0].channels}
    assert {"sit", "walk"} <= animated  # every actor's joints move in the one animation
    assert len(gltf.skins) == 2
    if shutil.which("node") and (ROOT / "tools/gltf/node_modules").exists():
        report = json.loads(subprocess.run(["node", str(ROOT / "tools/gltf/validate.mjs"), str(out / "pop.glb")],
                                           check=True, capture_output=True, text=True).stdout)
        assert report["issues"]["numErrors"] == 0
    project = read_project(out / "pop.paak.json")
    assert [a.name for a in project.actors] == ["sit_down", "walk"] and all(a.placed for a in project.actors)
    assert np.allclose(project.actors[0].transform, record["actors"][0]["transform"])
