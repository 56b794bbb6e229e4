"""BVH import and export: the parser, the retarget onto the SMPL-X body on a real CMU walk and on written
files with known joints, bad files as one-line input errors, and the export read back."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paak.body import PART_INDEX, MannequinBody, pose_clip
from paak.body.retarget import BvhImport, import_bvh
from paak.cli import main
from paak.errors import InputError
from paak.io.bvh import read_bvh
from paak.joints import BODY_JOINT_NAMES, BODY_PARENTS, JOINT
from paak.readers import read_clip

CMU_WALK = Path(__file__).resolve().parent / "data" / "mocap" / "cmu_131_02_start_walk_stop.bvh"
LEGS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot", "right_foot")
PLANTED_SPEED = 0.15  # m/s: a foot whose lowest point moves slower than this stands
PLANTED_HEIGHT = 0.05  # m
MIN_STEP_FRAMES = 4
Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True).as_matrix()

# A Mixamo-named hierarchy with the mannequin's own bones: (name, SMPL-X joint, parent name).
MIXAMO = (
    ("Hips", "pelvis", None), ("LeftUpLeg", "left_hip", "Hips"), ("LeftLeg", "left_knee", "LeftUpLeg"),
    ("LeftFoot", "left_ankle", "LeftLeg"), ("LeftToeBase", "left_foot", "LeftFoot"),
    ("RightUpLeg", "right_hip", "Hips"), ("RightLeg", "right_knee", "RightUpLeg"),
    ("RightFoot", "right_ankle", "RightLeg"), ("RightToeBase", "right_foot", "RightFoot"),
    ("Spine", "spine1", "Hips"), ("Spine1", "spine2", "Spine"), ("Spine2", "spine3", "Spine1"),
    ("Neck", "neck", "Spine2"), ("Head", "head", "Neck"),
    ("LeftShoulder", "left_collar", "Spine2"), ("LeftArm", "left_shoulder", "LeftShoulder"),
    ("LeftForeArm", "left_elbow", "LeftArm"), ("LeftHand", "left_wrist", "LeftForeArm"),
    ("RightShoulder", "right_collar", "Spine2"), ("RightArm", "right_shoulder", "RightShoulder"),
    ("RightForeArm", "right_elbow", "RightArm"), ("RightHand", "right_wrist", "RightForeArm"),
)
A_POSE_DEG = 45.0
KNEE_BEND_DEG = 60.0
YAW_DEG = 90.0


@pytest.fixture(scope="module")
def walk() -> tuple[BvhImport, np.ndarray, list[np.ndarray]]:
    """The CMU walk imported, its body joints [T, 22, 3] and each foot's vertices [T, M, 3]."""
    imported = import_bvh(CMU_WALK)
    body = pose_clip(imported.clip)
    feet = [body.vertices[:, body.parts == PART_INDEX[name]] for name in ("foot_l", "foot_r")]
    return imported, body.joints, feet


def test_body_parents_are_the_mannequin_skeleton() -> None:
    assert tuple(MannequinBody().model.parents[: len(BODY_JOINT_NAMES)]) == BODY_PARENTS


def test_cmu_walk_is_read_whole() -> None:
    bvh = read_bvh(CMU_WALK)
    assert len(bvh.names) == 31 and bvh.motion.shape == (1247, 96) and bvh.fps == 120.0
    assert bvh.names[0] == "Hips" and bvh.channels[0][:3] == ("Xposition", "Yposition", "Zposition")


def test_cmu_walk_maps_onto_the_body(walk) -> None:
    imported, joints, _ = walk
    clip = imported.clip
    assert clip.kind == "smplx" and clip.fps == 30.0 and clip.source_fps == 120.0 and clip.num_frames == 312
    assert clip.poses.shape == (312, 165) and np.isfinite(clip.poses).all() and not clip.warnings
    assert imported.up == "+y" and 0.05 < imported.scale < 0.06  # CMU's unit is about 0.056 m
    named = dict(zip(BODY_JOINT_NAMES, imported.sources, strict=True))
    assert named["left_hip"] == "LeftHip" and named["left_shoulder"] == "LeftShoulder"
    assert named["left_collar"] == "LeftCollar" and named["spine3"] is None  # between Chest2 and Neck
    assert np.array_equal(clip.source_frames[:3], [0, 4, 8])


def _planted(feet: list[np.ndarray], fps: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per foot: (its lowest point [T, 3], planted [T] bool) from that point's speed and height."""
    result = []
    for foot in feet:
        lowest = foot[np.arange(len(foot)), foot[..., 2].argmin(axis=1)]
        speed = np.r_[0.0, np.linalg.norm(np.diff(lowest[:, :2], axis=0), axis=1) * fps]
        result.append((lowest, (speed < PLANTED_SPEED) & (lowest[:, 2] < PLANTED_HEIGHT)))
    return result


def _steps(planted: np.ndarray) -> list[tuple[int, int]]:
    """Runs [start, end) of planted frames at least MIN_STEP_FRAMES long."""
    edges = np.flatnonzero(np.diff(np.r_[0, planted.astype(int), 0]))
    return [(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= MIN_STEP_FRAMES]


def test_cmu_walk_stands_on_the_floor(walk) -> None:
    imported, _, feet = walk
    (left, left_planted), (right, right_planted) = _planted(feet, imported.clip.fps)
    standing = left_planted | right_planted
    lowest = np.abs(np.minimum(left[:, 2], right[:, 2])[standing])
    assert standing.mean() > 0.5
    # Not every frame: the recording's own floor wanders by 2-3 cm, and at 1.5 s its left toe dips 8 cm below it.
    assert np.median(lowest) < 0.01 and np.percentile(lowest, 90) < 0.025, np.percentile(lowest, [50, 90, 100])


def test_cmu_walk_feet_do_not_slide(walk) -> None:
    imported, _, feet = walk
    slides = []
    for lowest, planted in _planted(feet, imported.clip.fps):  # the contact point: it rolls from heel to toe
        for start, end in _steps(planted):
            slides.append(np.linalg.norm(lowest[end - 1, :2] - lowest[start, :2]))
    assert len(slides) >= 8 and max(slides) < 0.03, np.round(slides, 3)


def test_cmu_walk_goes_its_distance_at_walking_speed(walk) -> None:
    imported, joints, _ = walk
    fps = imported.clip.fps
    pelvis = joints[:, 0, :2]
    assert abs(np.linalg.norm(pelvis[-1] - pelvis[0]) - 1.7) < 0.15  # "about 1.7 m straight ahead"
    second = int(fps)
    speed = np.linalg.norm(pelvis[second:] - pelvis[:-second], axis=1)  # metres per second, over one second
    walking = speed > 0.5 * speed.max()
    assert 0.2 < speed[walking].mean() < 2.0 and walking.mean() > 0.3


def test_cmu_walk_joints_follow_the_source(walk) -> None:
    imported, joints, _ = walk
    error = np.linalg.norm(joints - imported.targets, axis=-1).mean(axis=0)
    table = {name: round(float(e) * 100, 2) for name, e in zip(BODY_JOINT_NAMES, error, strict=True) if e == e}
    print("mean error per joint (cm):", table)
    assert all(table[name] < 5.0 for name in LEGS), table
    assert table["pelvis"] < 5.0 and table["spine1"] < 5.0


# ---------------------------------------------------------------- written files with known joints


def _z_up_rest() -> np.ndarray:
    """The mannequin's rest joints [22, 3] in the world (z up, facing -y), metres."""
    return MannequinBody().rest_joints() @ Y_UP_TO_Z_UP.T


def _a_pose_offsets(rest: np.ndarray) -> dict[str, np.ndarray]:
    """Offsets (cm) of the Mixamo joints from their parents, the arms lowered by A_POSE_DEG."""
    offsets = {}
    for name, joint, parent in MIXAMO:
        offset = np.zeros(3) if parent is None else rest[JOINT[joint]] - rest[BODY_PARENTS[JOINT[joint]]]
        if joint in ("left_elbow", "left_wrist", "right_elbow", "right_wrist"):
            sign = 1.0 if joint.startswith("left") else -1.0
            offset = Rotation.from_euler("y", sign * A_POSE_DEG, degrees=True).apply(offset)
        offsets[name] = offset * 100.0
    return offsets


def _write_mixamo(path: Path, frames: np.ndarray, offsets: dict[str, np.ndarray], channels: str = "ZXY") -> Path:
    """A BVH with mixamorig: names; ``frames`` [F, C] in hierarchy order (root position and rotation first)."""
    lines = ["HIERARCHY"]
    rotation = " ".join(f"{axis}rotation" for axis in channels)

    def joint(name: str, depth: int) -> None:
        pad = "  " * depth
        root = depth == 0
        lines.extend([f"{pad}{'ROOT' if root else 'JOINT'} mixamorig:{name}", f"{pad}{{",
                      f"{pad}  OFFSET {' '.join(f'{v:.6f}' for v in offsets[name])}",
                      f"{pad}  CHANNELS {6 if root else 3} {'Xposition Yposition Zposition ' if root else ''}"
                      f"{rotation}"])
        children = [child for child, _, parent in MIXAMO if parent == name]
        for child in children:
            joint(child, depth + 1)
        if not children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0 5", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint("Hips", 0)
    lines.extend(["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.0333333"])
    lines.extend(" ".join(f"{v:.6f}" for v in row) for row in frames)
    path.write_text("\n".join(lines) + "\n")
    return path


def _hierarchy_order() -> list[str]:
    order: list[str] = []

    def visit(name: str) -> None:
        order.append(name)
        for child, _, parent in MIXAMO:
            if parent == name:
                visit(child)

    visit("Hips")
    return order


def _known_frames(rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motion [4, C] (rest, T pose, then a yawed bent knee twice) and the expected joints [3, 22, 3] (cm)."""
    order = _hierarchy_order()
    hips = rest[0] * 100.0 + np.array([30.0, -20.0, 0.0])
    frames = np.zeros((4, 3 + 3 * len(order)))
    frames[:, :3] = hips

    def angle(row: int, name: str, axis: str, degrees: float) -> None:
        frames[row, 3 + 3 * order.index(name) + "ZXY".index(axis)] = degrees

    for row in (1, 2, 3):
        angle(row, "LeftArm", "Y", -A_POSE_DEG)
        angle(row, "RightArm", "Y", A_POSE_DEG)
    for row in (2, 3):
        angle(row, "Hips", "Z", YAW_DEG)
        angle(row, "LeftLeg", "X", KNEE_BEND_DEG)
    t_pose = rest * 100.0 - rest[0] * 100.0 + hips
    bent = t_pose.copy()
    knee, bend = bent[JOINT["left_knee"]], Rotation.from_euler("x", KNEE_BEND_DEG, degrees=True)
    for joint in ("left_ankle", "left_foot"):
        bent[JOINT[joint]] = knee + bend.apply(bent[JOINT[joint]] - knee)
    yawed = Rotation.from_euler("z", YAW_DEG, degrees=True).apply(bent - hips) + hips
    return frames, np.stack([t_pose, yawed, yawed])


def test_mixamo_a_pose_centimetres_z_up_gives_the_known_joints(tmp_path: Path) -> None:
    rest = _z_up_rest()
    frames, expected = _known_frames(rest)
    path = _write_mixamo(tmp_path / "mixamo.bvh", frames, _a_pose_offsets(rest))
    imported = import_bvh(path)
    clip = imported.clip
    assert imported.up == "+z" and imported.scale == pytest.approx(0.01, rel=1e-6)
    assert clip.warnings == ("dropped frame 0: every rotation is zero there (the rest pose before the motion)",)
    assert clip.num_frames == 3 and np.array_equal(clip.source_frames, [1, 2, 3])
    joints = pose_clip(clip).joints
    expected = expected / 100.0
    relative = (joints - joints[:, :1]) - (expected - expected[:, :1])
    assert np.abs(relative).max() < 0.01, np.abs(relative).max(axis=(0, 2))
    assert np.abs(joints[:, 0, :2] - expected[:, 0, :2]).max() < 0.01  # the floor moves z only


def test_other_rotation_orders_give_the_same_joints(tmp_path: Path) -> None:
    rest = _z_up_rest()
    frames, _ = _known_frames(rest)
    offsets = _a_pose_offsets(rest)
    reference = pose_clip(read_clip(_write_mixamo(tmp_path / "zxy.bvh", frames, offsets))).joints
    count = len(_hierarchy_order())
    rotations = frames[:, 3:].reshape(len(frames), count, 3)
    as_xyz = Rotation.from_euler("ZXY", rotations.reshape(-1, 3), degrees=True).as_euler("XYZ", degrees=True)
    xyz = np.concatenate((frames[:, :3], as_xyz.reshape(len(frames), -1)), axis=1)
    joints = pose_clip(read_clip(_write_mixamo(tmp_path / "xyz.bvh", xyz, offsets, "XYZ"))).joints
    assert np.abs(joints - reference).max() < 1e-4


# ---------------------------------------------------------------- bad files


def _good_text(tmp_path: Path) -> str:
    rest = _z_up_rest()
    frames, _ = _known_frames(rest)
    return _write_mixamo(tmp_path / "good.bvh", frames, _a_pose_offsets(rest)).read_text()


@pytest.mark.parametrize(("change", "words"), [
    (lambda t: t[: t.rindex("\n", 0, len(t) - 1) - 40], "truncated MOTION"),
    (lambda t: t.rstrip("\n").rsplit(" ", 1)[0] + "\n", "channel count mismatch"),
    (lambda t: t.replace("Xrotation Yrotation", "Xrotation Xrotation", 1), "unknown rotation order"),
    (lambda t: t.replace("Xrotation", "Wrotation", 1), "unknown channel 'Wrotation'"),
    (lambda t: t.replace("mixamorig:LeftLeg", "mixamorig:Shin"), "no left_knee"),
    (lambda t: t.replace("mixamorig:Hips", "mixamorig:Root").replace("UpLeg", "Thigh0"), "no pelvis, left_hip"),
    (lambda t: re.sub(r"(Frame Time: \S+\n)\S+", r"\1nan", t), "NaN"),
    (lambda t: t.replace("MOTION", ""), "no MOTION"),
    (lambda t: t.replace("HIERARCHY", "HIERARCH"), "not a BVH file"),
    (lambda t: t.replace("Frames: 4", "Frames: 1"), "at least 2"),
    (lambda t: t.replace("}\nMOTION", "\nMOTION"), "unbalanced"),
])
def test_bad_files_are_one_line_input_errors(tmp_path: Path, change, words: str, capsys) -> None:
    path = tmp_path / "bad.bvh"
    path.write_text(change(_good_text(tmp_path)))
    with pytest.raises(InputError) as caught:
        read_clip(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message and words in message, message
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err


def test_info_shows_the_dropped_rest_frame(tmp_path: Path, capsys) -> None:
    path = tmp_path / "walk.bvh"
    path.write_text(_good_text(tmp_path))
    assert main(["info", str(path)]) == 0
    assert "warning: dropped frame 0" in capsys.readouterr().out


# ---------------------------------------------------------------- export


def test_export_reads_back_to_the_same_joints(walk, tmp_path: Path, capsys) -> None:
    imported, joints, _ = walk
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("z", 37, degrees=True).as_matrix()
    transform[:3, 3] = [1.5, -2.0, 0.0]
    placement = tmp_path / "placement.json"
    placement.write_text(json.dumps({"clip": str(CMU_WALK), "transform": transform.tolist()}))
    out = tmp_path / "placed.bvh"
    assert main(["export-bvh", str(placement), str(out)]) == 0
    assert "22 SMPL-X joints" in capsys.readouterr().out
    back = import_bvh(out)
    assert back.up == "+y" and back.scale == pytest.approx(0.01, rel=1e-5)
    assert back.sources == BODY_JOINT_NAMES and back.clip.num_frames == imported.clip.num_frames
    placed = joints @ transform[:3, :3].T + transform[:3, 3]
    assert np.linalg.norm(pose_clip(back.clip).joints - placed, axis=-1).max() < 0.01
    assert sorted(p.name for p in tmp_path.iterdir()) == ["placed.bvh", "placement.json"]  # no temporary left


def test_export_of_a_mesh_sequence_is_an_input_error(tmp_path: Path, capsys) -> None:
    from paak.io.clips import save_mesh_clip_npz

    mesh = tmp_path / "mesh.npz"
    save_mesh_clip_npz(mesh, np.zeros((3, 3, 3)), np.array([[0, 1, 2]]), np.zeros((3, 22, 3)), 30.0)
    placement = tmp_path / "placement.json"
    placement.write_text(json.dumps({"clip": str(mesh), "transform": np.eye(4).tolist()}))
    assert main(["export-bvh", str(placement), str(tmp_path / "out.bvh")]) == 2
    assert "no skeleton" in capsys.readouterr().err and not (tmp_path / "out.bvh").exists()


@pytest.mark.slow
def test_cmu_walk_is_placed_in_the_demo_room() -> None:
    from paak.pipeline import DEMO_SCENE, prepare_clip, run_placement, weigh
    from paak.scene import load_scene

    prepared = prepare_clip(CMU_WALK)
    outcome = run_placement(load_scene(DEMO_SCENE), prepared, weigh(prepared, "active"))
    print("placed CMU walk:", outcome.metrics.as_dict())
    assert outcome.metrics.foot_floor > 0.9 and outcome.metrics.non_collision > 0.95
