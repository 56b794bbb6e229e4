"""Placements that are right, not just scored well (issue 10): judged on the meshes, in rooms nobody tuned on."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from paak.body.bones import body_bone_radii, bone_fractions, bone_points, rest_joints
from paak.body.parts import PART_INDEX
from paak.classes import CLASS_NAMES
from paak.io.scenes import load_scene_mesh
from paak.joints import JOINT
from paak.metrics import evaluate
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip, run_placement, weigh
from paak.placement import placement_matrix
from paak.placement.objective import SceneField, energy, make_terms
from paak.posture import POSTURE_INDEX
from paak.scene import build_scene, load_scene
from paak.transforms import transform_points
from paak.validation import MeshJudge, authored_postures, judge, load_cases

pytestmark = pytest.mark.slow
CLIPS = RESOURCES / "validation" / "clips"


def case(name: str):
    return next(c for c in load_cases() if c.name == name)


def placed_case(name: str, method: str = "active"):
    """(case, prepared clip, outcome, verdict) of a validation case placed with a method."""
    c = case(name)
    prepared = prepare_clip(c.clip)
    outcome = run_placement(load_scene(c.room, scale=c.scale), prepared, weigh(prepared, method))
    verdict = judge(MeshJudge(load_scene_mesh(c.room, scale=c.scale)), prepared.body, outcome.transform,
                    authored_postures(c.clip, prepared.clip.source_frames), c.rule)
    return c, prepared, outcome, verdict


@pytest.fixture(scope="module")
def board_scene(tmp_path_factory: pytest.TempPathFactory):
    """A floor and a 2 cm shelf board, 1 m square, 0.25 m above it (shin height)."""
    floor = trimesh.creation.box((4.0, 4.0, 0.1))
    floor.apply_translation((0, 0, -0.05))
    board = trimesh.creation.box((1.0, 1.0, 0.02))
    board.apply_translation((0, 0, 0.25))
    path = tmp_path_factory.mktemp("board") / "board.obj"
    trimesh.Scene({"floor": floor, "shelf_board": board}).export(path)
    return build_scene(load_scene_mesh(path), cache_dir=path.parent)


def _through_and_clear(prepared) -> tuple[np.ndarray, np.ndarray]:
    """Placements of a standing clip with its shins through the board, and 1.5 m away from it."""
    shins = prepared.body.joints[0, [JOINT["left_knee"], JOINT["right_knee"]], :2].mean(axis=0)
    return (placement_matrix(np.array([-shins[0], -shins[1], 0.0]), 0.0),
            placement_matrix(np.array([-shins[0] - 1.5, -shins[1], 0.0]), 0.0))


def test_a_thin_board_through_the_shins_is_a_pass_through(board_scene) -> None:
    prepared = prepare_clip(CLIPS / "reach_table.npz")  # stands still for its first frames
    through, clear = _through_and_clear(prepared)
    inside = evaluate(board_scene, prepared.body, prepared.interactions, through)
    outside = evaluate(board_scene, prepared.body, prepared.interactions, clear)
    assert inside.pass_through > 0.5 and outside.pass_through == 0.0
    # Counting vertices inside barely registers it: the bone test is what sees it.
    assert inside.non_collision > 0.97


def test_the_objective_prices_a_bone_through_a_thin_board(board_scene) -> None:
    prepared = prepare_clip(CLIPS / "reach_table.npz")
    through, clear = _through_and_clear(prepared)
    body, interactions = prepared.body, prepared.interactions
    bone, fraction = bone_fractions(rest_joints(body))
    terms = make_terms(body.sampled_vertices, interactions.contact, interactions.contact_gap,
                       interactions.class_probs, np.ones(body.num_frames), bone_points(body.joints, bone, fraction),
                       body_bone_radii(body)[bone])
    field = SceneField(board_scene)

    def e(transform: np.ndarray) -> float:
        yaw = np.array([np.arctan2(transform[1, 0], transform[0, 0])], np.float32)
        return float(energy(field, terms, transform[None, :3, 3].astype(np.float32), yaw)[0])

    assert e(through) > e(clear) + 1000.0


def _seat_under(mesh, point: np.ndarray) -> int:
    """The object whose surface is nearest a point (the seat under the buttocks)."""
    judge_mesh = MeshJudge(mesh)
    import open3d as o3d

    hit = judge_mesh.raycaster.compute_closest_points(o3d.core.Tensor(point[None].astype(np.float32)))
    return int(mesh.face_object[int(hit["primitive_ids"].numpy()[0])])


@pytest.mark.parametrize("method", ["uniform", "geometric", "active"])
def test_demo_sit_down_sits_on_a_seat_facing_away_from_its_backrest(method: str) -> None:
    scene = load_scene(DEMO_SCENE)
    prepared = prepare_clip(RESOURCES / "clips" / "sit_down.npz")
    outcome = run_placement(scene, prepared, weigh(prepared, method))
    assert outcome.metrics.pass_through == 0.0
    body, last = prepared.body, prepared.body.num_frames - 1
    placed = transform_points(body.vertices[last], outcome.transform)
    buttocks = placed[body.parts == PART_INDEX["pelvis"]]
    buttocks = buttocks[buttocks[:, 2] < buttocks[:, 2].min() + 0.02].mean(axis=0)
    seat = _seat_under(scene.mesh, buttocks)
    assert CLASS_NAMES[scene.mesh.object_classes[seat]] in ("chair", "sofa", "stool", "seating")
    vertices = scene.mesh.vertices[np.unique(scene.mesh.object_faces(seat))]
    backrest = vertices[vertices[:, 2] > buttocks[2] + 0.2].mean(axis=0)
    joints = transform_points(body.joints[last], outcome.transform)
    across = joints[JOINT["left_hip"]] - joints[JOINT["right_hip"]]
    forward = np.array([across[1], -across[0]]) / np.linalg.norm(across[:2])
    assert np.dot(backrest[:2] - joints[JOINT["pelvis"], :2], forward) < -0.05  # the backrest is behind


def test_bar_stool_clip_lands_on_a_stool() -> None:
    c, prepared, outcome, verdict = placed_case("kitchen/sit_bar_stool")
    assert verdict.touch >= 0.8, verdict.reasons  # the buttocks on a stool (the rule accepts nothing else)
    assert verdict.success, verdict.reasons


def test_sit_stand_walk_is_collision_free_after_standing_up() -> None:
    c, prepared, outcome, verdict = placed_case("living/sit_stand_walk")
    postures = authored_postures(c.clip, prepared.clip.source_frames)
    after = np.flatnonzero(postures == "sitting").max() + 1
    walking = np.zeros(len(postures), bool)
    walking[after:] = True
    assert (postures[walking] == "walking").any()
    assert verdict.collision_free == 1.0 and verdict.pass_through_frames == 0, verdict.reasons
    assert outcome.metrics.pass_through == 0.0


def test_real_mocap_layout_smplh_120fps_16_betas_places_seated_with_feet_on_the_floor() -> None:
    data = np.load(CLIPS / "sit_mocap_smplh.npz")
    assert data["poses"].shape[1] == 156 and data["betas"].shape == (16,) and float(data["mocap_framerate"]) == 120
    c, prepared, outcome, verdict = placed_case("office/sit_mocap_smplh")
    assert verdict.success, verdict.reasons  # on a seat, feet on the floor while seated, clear of everything
    assert outcome.metrics.foot_floor >= 0.9


def test_never_standing_clips_find_their_floor() -> None:
    seated = prepare_clip(CLIPS / "sit_mocap_smplh.npz")
    soles = seated.body.vertices[:, np.isin(seated.body.parts, [PART_INDEX["foot_l"], PART_INDEX["foot_r"]]), 2]
    assert abs(seated.interactions.floor_height - np.median(soles.min(axis=1))) < 0.01
    lying = prepare_clip(CLIPS / "lie_down.npz")
    assert abs(lying.interactions.floor_height) < 0.01


@pytest.mark.parametrize("clip, posture, share", [
    ("sit_bar_stool", "sitting", 0.95),  # feet on a footrest, not airborne
    ("reach_counter", "reaching", 0.95),  # hands on a counter at 0.95 m
    ("lie_down", "lying", 0.95),
    ("jump_arms_up", "crouching", 0.9),  # the crouch before the jump is not a seat
])
def test_postures_read_what_the_body_does(clip: str, posture: str, share: float) -> None:
    path = CLIPS / f"{clip}.npz"
    prepared = prepare_clip(path)
    truth = authored_postures(path, prepared.clip.source_frames)
    frames = truth == posture
    assert frames.any()
    assert (prepared.interactions.posture[frames] == POSTURE_INDEX[posture]).mean() >= share


def test_the_judge_rejects_the_old_backwards_demo_placement() -> None:
    # Where the demo sit-down used to land (paak 0.1.0 before this issue): on dining_chair_3, facing away from
    # the table with both shins through the backrest.
    transform = placement_matrix(np.array([1.59, 0.318, -0.008]), np.radians(321.6))
    prepared = prepare_clip(RESOURCES / "clips" / "sit_down.npz")
    postures = authored_postures(RESOURCES / "clips" / "sit_down.npz", prepared.clip.source_frames)
    rule = case("living/sit_chair").rule
    verdict = judge(MeshJudge(load_scene_mesh(DEMO_SCENE)), prepared.body, transform, postures, rule)
    assert not verdict.success and verdict.pass_through_frames > 40
    metrics = evaluate(load_scene(DEMO_SCENE), prepared.body, prepared.interactions, transform)
    assert metrics.pass_through > 0.5


def test_validation_files_exist() -> None:
    for c in load_cases():
        assert Path(c.room).exists() and Path(c.clip).exists(), c.name
