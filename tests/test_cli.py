"""The `paak` command line contract of design 5: outputs, fields and exit codes."""

import json
import re

import numpy as np
import pytest

import paak.cli
from paak.cli import main
from paak.pipeline import DEMO_SCENE, RESOURCES
from paak.touchup import TOUCH_UP_DEFAULT

CLIPS = RESOURCES / "clips"
PLACE_FIELDS = {"version", "scene", "clip", "method", "frames", "fps", "transform", "translation", "yaw_deg",
                "energy", "candidates", "weights", "metrics", "timings_s"}


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", ["sit_down", "lie_back", "walk", "reach_table"])
def test_info_on_every_demo_clip(capsys, name):
    code, out, err = run(capsys, "info", CLIPS / f"{name}.npz")
    assert code == 0, err
    assert "frames:" in out and "30 fps" in out and "duration:" in out and "bounding box" in out


def test_info_and_weights_on_a_clip_import_only_what_they_use():
    """``paak info`` and ``paak weights`` on a clip read, pose and weigh it: no Open3D, libigl or torch (issue 27:
    the metrics' bone test and the keyframe network's torch were imported with them, 2-3 s of a 3 s ``info``)."""
    import subprocess
    import sys

    clip = str(RESOURCES / "clips" / "sit_down.npz")
    code = ("import sys\nfrom paak.cli import main\n"
            f"assert main(['info', {clip!r}]) == 0 and main(['weights', {clip!r}]) == 0\n"
            "print(' '.join(sorted({name.split('.')[0] for name in sys.modules})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    imported = set(done.stdout.strip().splitlines()[-1].split())
    assert "paak" in imported and "mannequin" in imported
    assert not imported & {"open3d", "igl", "torch", "trimesh", "sklearn"}


def test_info_on_the_demo_scene_lists_classes_with_counts(capsys):
    code, out, _ = run(capsys, "info", DEMO_SCENE)
    assert code == 0
    for expected in ("sofa x1", "bed x1", "table x", "chair x", "floor x", "wall x"):
        assert expected in out


def test_weights_of_sit_down_peak_on_the_seated_frames(capsys, tmp_path):
    out_json = tmp_path / "w.json"
    code, _, err = run(capsys, "weights", CLIPS / "sit_down.npz", "--json", out_json)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    k_g = np.array(record["K_g"])
    postures = np.array(record["posture"])
    assert len(k_g) == len(postures) == len(record["W_s"]) == len(record["W_m"]) == len(record["frame_class"])
    assert record["dominant_class"] in ("chair", "sofa", "seating", "stool")
    assert postures[k_g.argmax()] == "sitting"
    assert k_g[postures == "sitting"].mean() > 4 * k_g[postures == "standing"].mean()
    for key in ("K_g_hat", "W_d", "K_a"):
        assert len(record[key]) == len(k_g)
    assert max(record["K_a"]) == pytest.approx(1.0) and min(record["K_a"]) >= 0


def test_place_defaults_to_active_weights(capsys, tmp_path):
    out_json = tmp_path / "p.json"
    code, _, err = run(capsys, "place", DEMO_SCENE, CLIPS / "walk.npz", "--json", out_json)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    assert record["method"] == "active"
    np.testing.assert_allclose(record["weights"]["used"], record["weights"]["K_a"])


def test_the_progress_bar_moves_forward_and_the_best_energy_only_falls_while_scoring(capsys, monkeypatch):
    monkeypatch.setattr(paak.cli, "PROGRESS_DELAY_S", 0.0)
    code, _, err = run(capsys, "place", DEMO_SCENE, CLIPS / "sit_down.npz")
    assert code == 0, err
    frame = r"(scoring candidates|refining seeds):\s*(\d+)%[^\r]*?(?:(best|leading seed) E=(\S+))?\s*(?:\r|$)"
    frames = re.findall(frame, err)
    percents = [int(percent) for _, percent, _, _ in frames]
    assert len(frames) >= 3 and percents == sorted(percents), err
    scoring = [float(energy) for phase, _, label, energy in frames if phase == "scoring candidates" and energy]
    assert {label for phase, _, label, _ in frames if phase == "scoring candidates" and label} <= {"best"}
    assert scoring == sorted(scoring, reverse=True), err


def test_place_writes_the_design_fields_and_the_npz(capsys, tmp_path):
    out_json, out_npz = tmp_path / "p.json", tmp_path / "p.npz"
    code, out, err = run(capsys, "place", DEMO_SCENE, CLIPS / "reach_table.npz", "--method", "uniform",
                         "--json", out_json, "--npz", out_npz)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    touched = {"touch_up"} if TOUCH_UP_DEFAULT else set()  # the touch-up's record, on by default
    assert set(record) == PLACE_FIELDS | touched
    frames = len(record["frames"])
    assert record["method"] == "uniform" and record["fps"] == 30
    assert np.array(record["transform"]).shape == (4, 4) and len(record["translation"]) == 3
    assert len(record["candidates"]) == 10
    assert set(record["candidates"][0]) == {"translation", "yaw_deg", "energy"}
    assert record["candidates"][0]["energy"] == record["energy"]
    assert set(record["weights"]) == {"K_g", "K_a", "used"} and len(record["weights"]["used"]) == frames
    assert set(record["metrics"]) == {"non_collision", "contact", "semantic_match", "foot_floor", "pass_through"}
    assert set(record["timings_s"]) == {"load", "interactions", "keyframes", "search", "refine", "total"} | touched
    placed = np.load(out_npz)
    assert set(placed.files) == {"vertices", "faces", "frames"}
    assert placed["vertices"].dtype == np.float32 and placed["vertices"].shape[0] == frames
    np.testing.assert_array_equal(placed["frames"], record["frames"])

    code, out, err = run(capsys, "evaluate", DEMO_SCENE, CLIPS / "reach_table.npz", "--placement", out_json)
    assert code == 0, err
    assert f"non_collision {record['metrics']['non_collision']:.3f}" in out


def _one_line_exit_2(capsys, *args):
    code, _, err = run(capsys, *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


def test_bad_inputs_exit_2_with_one_line(capsys, tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not a zip")
    err = _one_line_exit_2(capsys, "place", DEMO_SCENE, text)
    assert str(text) in err
    err = _one_line_exit_2(capsys, "place", tmp_path / "missing.glb", CLIPS / "walk.npz")
    assert "missing.glb" in err
    _one_line_exit_2(capsys, "place", DEMO_SCENE, CLIPS / "walk.npz", "--method", "psychic")
    keyframes = tmp_path / "k.json"
    keyframes.write_text('{"weights": [1, 2, 3]}')
    err = _one_line_exit_2(capsys, "place", DEMO_SCENE, CLIPS / "walk.npz", "--keyframes", keyframes)
    assert "k.json" in err
    placement = tmp_path / "p.json"
    placement.write_text('{"transform": [[1, 0], [0, 1]]}')
    err = _one_line_exit_2(capsys, "evaluate", DEMO_SCENE, CLIPS / "walk.npz", "--placement", placement)
    assert "4x4" in err
    _one_line_exit_2(capsys, "weights", tmp_path / "none.npz")
    _one_line_exit_2(capsys, "info", text)


def test_train_without_torch_says_it_needs_it(capsys, tmp_path, monkeypatch):
    """torch is the [train] extra (issue 27): without it ``paak train`` is one line and exit 2, nothing written."""
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # as if not installed: ``import torch`` raises ImportError
    assert main(["train", str(RESOURCES / "clips"), "--out", str(tmp_path / "net.npz")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "paak train needs torch" in error and "[train]" in error
    assert not (tmp_path / "net.npz").exists()


def test_user_errors_of_every_kind_exit_2_with_one_line(capsys, tmp_path):
    import trimesh

    from paak.io.clips import save_clip_npz

    # A scene without a floor: furniture only.
    box = trimesh.creation.box((0.5, 0.5, 0.5))
    box.apply_translation((0, 0, 0.25))
    floorless = tmp_path / "floorless.obj"
    trimesh.Scene({"table": box}).export(floorless)
    err = _one_line_exit_2(capsys, "place", floorless, CLIPS / "walk.npz")
    assert "floorless.obj" in err and "no walkable floor" in err
    # A keyframes file with one weight too many.
    keyframes = tmp_path / "long.json"
    keyframes.write_text(json.dumps({"weights": [1.0] * 83}))
    err = _one_line_exit_2(capsys, "place", DEMO_SCENE, CLIPS / "walk.npz", "--keyframes", keyframes)
    assert "long.json" in err and "82" in err
    # A clip of one frame, and a clip whose translation is 1e9 m.
    single = tmp_path / "single.npz"
    save_clip_npz(single, np.zeros((1, 165)), np.zeros((1, 3)), np.zeros(10), 30.0)
    assert "single.npz" in _one_line_exit_2(capsys, "place", DEMO_SCENE, single)
    far = tmp_path / "far.npz"
    save_clip_npz(far, np.zeros((5, 165)), np.full((5, 3), 1e9), np.zeros(10), 30.0)
    assert "far.npz" in _one_line_exit_2(capsys, "place", DEMO_SCENE, far)
    assert "far.npz" in _one_line_exit_2(capsys, "info", far)


def test_place_checks_one_weight_per_frame():
    from paak.errors import InputError
    from paak.pipeline import prepare_clip
    from paak.placement import place
    from paak.scene import load_scene

    prepared = prepare_clip(CLIPS / "walk.npz")
    scene = load_scene(DEMO_SCENE)
    frames = prepared.body.num_frames
    for weights, problem in ((np.ones(frames - 1), "one per frame"), (np.zeros(frames), "all zero"),
                             (np.full(frames, np.nan), "finite")):
        with pytest.raises(InputError, match=problem):
            place(scene, prepared.body, prepared.interactions, weights)


@pytest.mark.slow  # the placement search
def test_demo_writes_its_placement_and_glb(tmp_path) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["placement.json", "populated.glb"]
