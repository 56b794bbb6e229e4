"""The touch-up stage (issue 26): two-bone IK against exact answers on generated chains, the ramps, and the stage
fitting a sit-down recorded on a 0.43 m seat to seats 5 cm higher and lower in a generated room."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rooms import slab_room

from paak import synth
from paak.body import PART_INDEX, pose_clip
from paak.ik import rotation_angles, two_bone_ik
from paak.interaction import estimate_interactions
from paak.io.clips import load_clip
from paak.metrics import Metrics, Penetration, evaluate, penetration, placed_sdf
from paak.pipeline import prepare_clip, touched_up_clip
from paak.posture import POSTURE_INDEX
from paak.ramps import held_blend, ramp_weights, runs_of
from paak.scene import load_scene
from paak.touchup import (
    SEAT_SHIFT,
    SKATING_BOUND,
    foot_skating,
    planted_feet,
    seat_share,
    seat_shifts,
    touch_up,
)

CLIP_SEAT = 0.43


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.3).map(
    lambda v: v / np.linalg.norm(v))


@st.composite
def chains(draw: st.DrawFn, in_plane: bool) -> tuple[np.ndarray, ...]:
    """A bent two-bone chain (root, mid, end), its bending normal and a reachable target (in its plane if asked)."""
    root = np.array(draw(st.tuples(*[st.floats(-2, 2)] * 3)))
    upper, lower = draw(st.floats(0.15, 0.5)), draw(st.floats(0.15, 0.5))
    first = draw(unit_vectors)
    side = draw(unit_vectors)
    normal = np.cross(first, side)
    if np.linalg.norm(normal) < 0.2:
        normal = np.cross(first, [1.0, 0.0, 0.0] if abs(first[0]) < 0.9 else [0.0, 1.0, 0.0])
    normal /= np.linalg.norm(normal)
    bend = np.radians(draw(st.floats(10, 170)))
    mid = root + upper * first
    end = mid + lower * (_rotation(normal, -bend) @ first)  # bent to the side of first x normal's opposite
    low, high = abs(upper - lower) + 0.01, upper + lower - 0.01
    distance = draw(st.floats(low, high))
    if in_plane:
        angle = np.radians(draw(st.floats(0, 360)))
        direction = _rotation(normal, angle) @ first
    else:
        direction = draw(unit_vectors)
    return root, mid, end, root + distance * direction, normal


def _apply(root, mid, end, upper_turn, lower_turn):
    new_mid = root + upper_turn @ (mid - root)
    return new_mid, new_mid + lower_turn @ upper_turn @ (end - mid)


@given(chains(in_plane=False))
def test_two_bone_ik_reaches_the_target_keeping_the_bone_lengths(chain: tuple[np.ndarray, ...]) -> None:
    root, mid, end, target, _ = chain
    upper_turn, lower_turn, new_mid = two_bone_ik(root, mid, end, target, np.array([1.0, 0.0, 0.0]))
    for turn in (upper_turn, lower_turn):
        np.testing.assert_allclose(turn @ turn.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(turn) == pytest.approx(1.0, abs=1e-9)
    moved_mid, moved_end = _apply(root, mid, end, upper_turn, lower_turn)
    np.testing.assert_allclose(moved_mid, new_mid, atol=1e-9)
    np.testing.assert_allclose(moved_end, target, atol=1e-7)
    assert np.linalg.norm(moved_mid - root) == pytest.approx(np.linalg.norm(mid - root), abs=1e-9)
    assert np.linalg.norm(moved_end - moved_mid) == pytest.approx(np.linalg.norm(end - mid), abs=1e-9)


@given(chains(in_plane=False))
def test_two_bone_ik_keeps_the_bending_plane_as_near_as_the_target_allows(chain: tuple[np.ndarray, ...]) -> None:
    """The new plane holds the root and the target, its normal is the old one made orthogonal to the reach, and the
    middle joint bends to the same side."""
    root, mid, end, target, _ = chain
    old_normal = np.cross(mid - root, end - root)
    old_normal /= np.linalg.norm(old_normal)
    upper_turn, lower_turn, new_mid = two_bone_ik(root, mid, end, target, np.array([1.0, 0.0, 0.0]))
    reach = (target - root) / np.linalg.norm(target - root)
    expected = old_normal - (old_normal @ reach) * reach
    if np.linalg.norm(expected) < 1e-3:  # the target on the old normal's line: no plane to keep
        return
    expected /= np.linalg.norm(expected)
    new_normal = np.cross(new_mid - root, target - root)
    assert np.linalg.norm(new_normal) > 1e-9
    np.testing.assert_allclose(new_normal / np.linalg.norm(new_normal), expected, atol=1e-6)


@given(chains(in_plane=True))
def test_a_target_in_the_plane_keeps_the_middle_joint_in_it_on_the_same_side(chain: tuple[np.ndarray, ...]) -> None:
    root, mid, end, target, normal = chain
    old_normal = np.cross(mid - root, end - root)
    old_normal /= np.linalg.norm(old_normal)
    _, _, new_mid = two_bone_ik(root, mid, end, target, np.array([1.0, 0.0, 0.0]))
    assert abs((new_mid - root) @ normal) < 1e-9
    new_normal = np.cross(new_mid - root, target - root)
    assert new_normal @ old_normal > 0  # bent the same way round


def test_a_target_out_of_reach_straightens_the_limb_toward_it() -> None:
    root, mid, end = np.zeros(3), np.array([0.0, 0.0, -0.4]), np.array([0.1, 0.0, -0.75])
    target = np.array([0.0, 0.3, -1.5])
    upper_turn, lower_turn, _ = two_bone_ik(root, mid, end, target, np.array([1.0, 0.0, 0.0]))
    moved_mid, moved_end = _apply(root, mid, end, upper_turn, lower_turn)
    length = 0.4 + np.linalg.norm(end - mid)
    np.testing.assert_allclose(moved_end, target / np.linalg.norm(target) * length, atol=1e-6)


def test_a_straight_limb_bends_about_its_fallback_normal() -> None:
    root, mid, end = np.zeros(3), np.array([0.0, 0.0, -0.4]), np.array([0.0, 0.0, -0.8])
    target = np.array([0.0, 0.0, -0.6])
    _, _, new_mid = two_bone_ik(root, mid, end, target, np.array([1.0, 0.0, 0.0]))
    # Bending about +x puts the middle joint on the side of reach x normal: (0, 0, -1) x (1, 0, 0) = (0, -1, 0).
    assert new_mid[1] < -0.1 and abs(new_mid[0]) < 1e-9


@given(st.integers(2, 40), st.integers(0, 30), st.integers(1, 30))
def test_ramps_are_one_on_the_stretch_and_smooth_around_it(ramp: int, start: int, length: int) -> None:
    mask = np.zeros(100, bool)
    mask[start + 10: start + 10 + length] = True
    weights = ramp_weights(mask, ramp)
    assert (weights[mask] == 1).all()
    assert ((weights >= 0) & (weights <= 1)).all()
    assert (weights[: max(0, start + 10 - ramp)] == 0).all()
    # The minimum-jerk profile's largest acceleration is 10 / sqrt(3) per ramp squared.
    assert np.abs(np.diff(weights, 2)).max() <= 10 / np.sqrt(3) / ramp**2 + 1e-9


@given(st.lists(st.tuples(st.integers(1, 25), st.integers(1, 20), st.floats(-0.1, 0.1)), min_size=1, max_size=6),
       st.integers(2, 15))
def test_a_held_blend_holds_each_stretchs_offset_exactly_and_moves_between_them_smoothly(
        pieces: list[tuple[int, int, float]], ramp: int) -> None:
    """Stretches (gap before, length, offset) laid out in order: inside each the offset exactly (a planted foot's
    floor does not move under it); between two close ones a monotone passage from one offset to the next; around
    far ones a ramp to zero within ``ramp`` frames; nowhere a step larger than the minimum-jerk profile's."""
    stretches, frame = [], 0
    for gap, length, offset in pieces:
        stretches.append((slice(frame + gap, frame + gap + length), offset))
        frame += gap + length
    frames = frame + 30
    out = held_blend(stretches, frames, ramp)
    for stretch, offset in stretches:
        assert (out[stretch] == offset).all()
    for (before, low), (after, high) in zip(stretches, stretches[1:], strict=False):
        between = out[before.stop:after.start]
        if after.start - before.stop < 2 * ramp:
            assert (np.diff(np.concatenate([[low], between, [high]])) * np.sign(high - low) >= -1e-12).all()
        else:
            assert (between[ramp - 1: len(between) - ramp + 1] == 0).all()
    last, offset = stretches[-1]
    assert (out[last.stop + ramp - 1:] == 0).all() and (out[: max(0, stretches[0][0].start - ramp + 1)] == 0).all()
    # The minimum-jerk profile's largest step is 1.875 of the change per passage length.
    changes = [abs(b[1] - a[1]) / min(b[0].start - a[0].stop + 1, ramp) for a, b in zip(stretches, stretches[1:],
                                                                                         strict=False)]
    assert np.abs(np.diff(out)).max() <= 1.875 * max([*changes, *(abs(o) / ramp for _, o in stretches)]) + 1e-9


def test_rotation_angles() -> None:
    assert rotation_angles(_rotation(np.array([1.0, 2.0, 3.0]), 0.7)) == pytest.approx(0.7)


# ---- the stage on a generated room: a seat box under the clip's seated pelvis ---------------------------------


@pytest.fixture(scope="module")
def sit_clip(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("clip") / "sit.npz"
    synth.sit_down(synth.MotionParams(seat_height=CLIP_SEAT, seed=3)).save(path)
    clip = load_clip(path)
    body = pose_clip(clip)
    return clip, body, estimate_interactions(body)


def _room_with_seat(folder: Path, body, seat: float, back: float = 0.25):
    """A generated room with a 0.4 x 0.5 m seat box ``seat`` high whose back edge is ``back`` behind the middle of
    the clip's seated buttocks."""
    room = slab_room(0.1)
    buttocks = body.vertices[-1, body.parts == PART_INDEX["pelvis"]]
    x, y = buttocks[:, 0].mean(), buttocks[:, 1].mean()
    # The synth clips face +x: the seat runs from behind the buttocks to short of the knees.
    room.add_box("chair", np.array([x - back + 0.2, y, seat / 2]), np.array([0.4, 0.5, seat]))
    folder.mkdir(parents=True, exist_ok=True)
    room.write_obj(folder / "room.obj", 1.0, False)
    return load_scene(folder / "room.obj", cache_dir=folder / "cache")


@pytest.mark.slow
@pytest.mark.parametrize("difference", [0.05, -0.05])
def test_a_sit_on_a_seat_5_cm_off_is_fitted(sit_clip, tmp_path: Path, difference: float) -> None:
    clip, body, interactions = sit_clip
    scene = _room_with_seat(tmp_path, body, CLIP_SEAT + difference)
    transform = np.eye(4)
    fitted = touch_up(scene, clip, body, interactions, transform)
    report = fitted.report
    assert report.applied, report.reason
    assert report.support_gap_before_m == pytest.approx(abs(difference), abs=0.015)
    assert report.support_gap_after_m <= 0.01
    assert report.largest_root_offset_m == pytest.approx(abs(difference), abs=0.015)
    seated = fitted.body.joints[-1, 0, 2] - body.joints[-1, 0, 2]
    assert seated == pytest.approx(difference, abs=0.015)  # raised onto the higher seat, lowered onto the lower
    assert report.largest_joint_change_deg <= 30
    assert report.foot_skating_after_m <= report.foot_skating_before_m + 0.01
    # Planted feet stay where the clip plants them.
    feet = body.parts == PART_INDEX["foot_l"]
    planted = planted_feet(body, interactions)["foot_l"]
    moved = np.linalg.norm(fitted.body.vertices[planted][:, feet] - body.vertices[planted][:, feet], axis=-1)
    assert moved.max() < 0.01
    # The skeleton that export writes and the vertices agree.
    assert fitted.body.skeleton is not None
    np.testing.assert_allclose(fitted.body.skeleton.skinned_vertices(), fitted.body.vertices, atol=1e-4)
    after = evaluate(scene, fitted.body, interactions, transform)
    assert after == report.metrics_after and after.pass_through <= report.metrics_before.pass_through
    # Smooth: the root offset's acceleration stays that of a minimum-jerk ramp over 0.4 s.
    assert report.largest_root_acceleration <= 10 / np.sqrt(3) * abs(difference) / 0.4**2 * 1.2


@pytest.mark.slow
def test_the_depth_test_compares_with_the_penetration_the_placements_metrics_carry(sit_clip, tmp_path: Path) -> None:
    clip, body, interactions = sit_clip
    scene = _room_with_seat(tmp_path, body, CLIP_SEAT + 0.05)
    transform = np.eye(4)
    measured = evaluate(scene, body, interactions, transform)
    carried = measured.penetration
    assert carried is not None
    expected = penetration(placed_sdf(scene, body.vertices, transform)[1])
    np.testing.assert_array_equal(carried.deep_share, expected.deep_share)
    np.testing.assert_array_equal(carried.depth, expected.depth)
    assert "penetration" not in measured.as_dict() and Metrics.from_dict(measured.as_dict()) == measured
    # The same fit whether the metrics carry it, come from a file without it, or are measured by the touch-up.
    reports = [touch_up(scene, clip, body, interactions, transform, before).report
               for before in (measured, Metrics.from_dict(measured.as_dict()), None)]
    assert reports[0].applied and reports[0] == reports[1] == reports[2]
    # What the metrics carry is what the fit is compared with: a rigid body said to be in nothing at all refuses it.
    clear = Penetration(np.full(body.num_frames, -1.0), np.full(body.num_frames, -1.0))
    refused = touch_up(scene, clip, body, interactions, transform, dataclasses.replace(measured, penetration=clear))
    assert not refused.report.applied and "deeper into the scene" in refused.report.reason


@pytest.mark.slow
def test_a_matched_seat_is_left_alone_and_a_far_one_refused(sit_clip, tmp_path: Path) -> None:
    clip, body, interactions = sit_clip
    matched = touch_up(_room_with_seat(tmp_path / "matched", body, CLIP_SEAT), clip, body, interactions, np.eye(4))
    assert not matched.report.applied and matched.report.reason == ""
    assert matched.body is body
    far = touch_up(_room_with_seat(tmp_path / "far", body, CLIP_SEAT + 0.2), clip, body, interactions, np.eye(4))
    assert not far.report.applied and "more than 15 cm" in far.report.reason
    assert far.body is body
    assert foot_skating(far.body, planted_feet(body, interactions)) == far.report.foot_skating_after_m


@pytest.mark.slow
def test_buttocks_left_on_the_seats_edge_are_moved_onto_it(sit_clip, tmp_path: Path) -> None:
    """The seat at the clip's height, its back edge 2 cm in front of the middle of the seated buttocks: the back half
    hangs over it. The touch-up moves the root forward along the floor (the small horizontal offset), no higher, the
    planted feet where they were."""
    clip, body, interactions = sit_clip
    scene = _room_with_seat(tmp_path, body, CLIP_SEAT, back=-0.02)
    fitted = touch_up(scene, clip, body, interactions, np.eye(4))
    report = fitted.report
    assert report.applied, report.reason
    moved = fitted.body.joints[-1, 0] - body.joints[-1, 0]  # the seated pelvis
    assert 0.02 <= moved[0] <= SEAT_SHIFT + 1e-6 and abs(moved[1]) <= 0.011 and abs(moved[2]) <= 0.01
    assert report.largest_root_offset_m == pytest.approx(np.linalg.norm(moved), abs=0.005)
    buttocks = body.parts == PART_INDEX["pelvis"]

    def on_seat(vertices: np.ndarray) -> float:
        lowest = vertices[buttocks][:, 2] <= vertices[buttocks][:, 2].min() + 0.02
        return seat_share(scene, vertices[buttocks][lowest])

    assert on_seat(fitted.body.vertices[-1]) >= on_seat(body.vertices[-1]) + 0.2
    feet = body.parts == PART_INDEX["foot_l"]
    planted = planted_feet(body, interactions)["foot_l"]
    slid = np.linalg.norm(fitted.body.vertices[planted][:, feet] - body.vertices[planted][:, feet], axis=-1)
    assert slid.max() < 0.01
    assert report.largest_root_acceleration <= 10 / np.sqrt(3) * SEAT_SHIFT / 0.4**2 * 1.2


@pytest.mark.slow
def test_a_body_well_on_its_seat_is_not_moved_along_the_floor(sit_clip, tmp_path: Path) -> None:
    clip, body, interactions = sit_clip
    scene = _room_with_seat(tmp_path, body, CLIP_SEAT)
    seated = interactions.posture == POSTURE_INDEX["sitting"]
    assert seat_shifts(scene, body.vertices, np.eye(4), body.parts == PART_INDEX["pelvis"], seated) == []


CMU_WALK = Path(__file__).resolve().parent / "data" / "mocap" / "cmu_131_02_start_walk_stop.bvh"


@pytest.fixture(scope="module")
def cmu_walk():
    return prepare_clip(CMU_WALK)


@pytest.mark.slow
@pytest.mark.parametrize("lift", [0.03, -0.02])
def test_a_real_walk_placed_off_the_floor_is_put_on_it_without_sliding_its_feet(cmu_walk, tmp_path: Path,
                                                                               lift: float) -> None:
    """The CMU walk (real motion capture) over a generated flat floor, placed ``lift`` above it (or sunk into it):
    the touch-up puts its planted feet on the floor (one stance of the recording is 6 cm below the others: that
    foot is raised onto the floor with the body) and they slide less than the issue's 1 cm, though the recording
    itself slides 1.3 cm (its feet are locked where their soles first touch). Before the first fix the skating
    rose from 1.3 to 2.1 cm (an offset blended into a planted stretch from its neighbours made the foot rise and
    sink while planted); before the lock it stayed at the recording's 1.3 cm."""
    room = slab_room(0.1)
    room.write_obj(tmp_path / "room.obj", 1.0, False)
    scene = load_scene(tmp_path / "room.obj", cache_dir=tmp_path / "cache")
    body, interactions = cmu_walk.body, cmu_walk.interactions
    transform = np.eye(4)
    transform[:2, 3] = -body.joints[:, 0, :2].mean(axis=0)  # the walk in the middle of the room
    transform[2, 3] = lift - interactions.floor_height
    report = touch_up(scene, cmu_walk.clip, body, interactions, transform).report
    assert report.applied, report.reason
    assert report.support_gap_before_m >= abs(lift) - 0.005 and report.support_gap_after_m <= 0.01
    assert report.foot_skating_before_m > SKATING_BOUND  # the recording slides
    assert report.foot_skating_after_m <= SKATING_BOUND


# ---- the command line: --touch-up on place, its record, export-bvh of it ---------------------------------------


@pytest.mark.slow
def test_place_touch_up_records_the_fit_and_export_bvh_writes_the_fitted_motion(sit_clip, tmp_path: Path,
                                                                                capsys) -> None:
    from paak.body.retarget import import_bvh
    from paak.cli import main

    clip, body, _ = sit_clip
    _room_with_seat(tmp_path, body, CLIP_SEAT + 0.05)
    placement = tmp_path / "placement.json"
    assert main(["place", str(tmp_path / "room.obj"), clip.path, "--touch-up", "--json", str(placement)]) == 0
    out = capsys.readouterr().out
    record = json.loads(placement.read_text())
    fit = record["touch_up"]
    assert "touch-up:" in out and fit["applied"], out
    assert fit["support_gap_after_m"] <= 0.01 and record["metrics"] == fit["metrics_after"]
    assert np.shape(fit["motion"]["body_pose"]) == (clip.num_frames, 66)
    # The BVH of the record is the touched-up motion: its pelvis where the fitted clip puts it, not the rigid one's.
    assert main(["export-bvh", str(placement), str(tmp_path / "placed.bvh")]) == 0
    back = pose_clip(import_bvh(tmp_path / "placed.bvh").clip).joints
    transform = np.asarray(record["transform"])
    fitted = pose_clip(touched_up_clip(placement, clip)).joints @ transform[:3, :3].T + transform[:3, 3]
    rigid = body.joints @ transform[:3, :3].T + transform[:3, 3]
    # The BVH reader puts the lowest point of the first second on z = 0: the same motion, up to that height.
    grounding = np.median(back[..., 2] - fitted[..., 2])
    assert abs(grounding) < 0.02
    assert np.linalg.norm(back - fitted - [0.0, 0.0, grounding], axis=-1).max() < 0.01
    assert np.ptp(back[:, 0, 2] - rigid[:, 0, 2]) > 0.03  # lowered onto the floor standing, raised seated
    # Without the flag nothing is touched.
    assert main(["place", str(tmp_path / "room.obj"), clip.path, "--no-touch-up", "--json", str(placement)]) == 0
    assert "touch_up" not in json.loads(placement.read_text())


@pytest.mark.slow
def test_populate_touch_up_keeps_the_setting_in_the_project(sit_clip, tmp_path: Path) -> None:
    """What ``populate --touch-up --project`` exported is what the application shows: the project has the touch-up on
    for the actor, whose body it computes again on opening."""
    from paak.cli import main
    from paak.session import read_project

    clip, body, _ = sit_clip
    _room_with_seat(tmp_path, body, CLIP_SEAT + 0.05)
    project, record = tmp_path / "seat.paak.json", tmp_path / "populated.json"
    assert main(["populate", str(tmp_path / "room.obj"), clip.path, "--touch-up", "--project", str(project),
                 "--json", str(record)]) == 0
    (actor,) = read_project(project).actors
    assert actor.touch_up and actor.placed
    assert json.loads(record.read_text())["actors"][0]["touch_up"]["applied"]


def test_a_record_with_a_damaged_motion_is_an_input_error_naming_it(sit_clip, tmp_path: Path, capsys) -> None:
    from paak.cli import main

    clip, _, _ = sit_clip
    placement = tmp_path / "placement.json"
    motion = {"body_pose": np.zeros((3, 66)).tolist(), "trans": np.zeros((3, 3)).tolist()}
    record = {"clip": clip.path, "transform": np.eye(4).tolist(), "touch_up": {"motion": motion}}
    placement.write_text(json.dumps(record))
    assert main(["export-bvh", str(placement), str(tmp_path / "out.bvh")]) == 2
    err = capsys.readouterr().err
    assert "placement.json" in err and "expected" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.bvh").exists()


def test_foot_skating_reads_a_slide_of_a_planted_foot(sit_clip) -> None:
    _, body, interactions = sit_clip
    planted = planted_feet(body, interactions)
    still = foot_skating(body, planted)
    assert still < 0.01  # the generated sit-down rolls its feet without slipping
    stretch = max(runs_of(planted["foot_l"]), key=lambda run: run.stop - run.start)
    slide = np.zeros(body.num_frames)
    slide[stretch] = np.linspace(0.0, 0.05, stretch.stop - stretch.start)
    slide[stretch.stop:] = 0.05
    vertices = body.vertices.copy()
    vertices[:, body.parts == PART_INDEX["foot_l"], 0] += slide[:, None].astype(np.float32)
    assert foot_skating(dataclasses.replace(body, vertices=vertices), planted) == pytest.approx(0.05, abs=still + 1e-3)
