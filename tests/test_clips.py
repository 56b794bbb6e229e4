"""Clip reading: AMASS-style SMPL-X and mesh-sequence .npz, validation and resampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from paak.errors import InputError
from paak.io.clips import load_clip, save_clip_npz, save_mesh_clip_npz

CLIPS = Path(__file__).resolve().parents[1] / "paak" / "resources" / "clips"


def _amass(path: Path, frames: int = 10, fps: float = 30.0, dim: int = 165, **overrides: object) -> Path:
    rng = np.random.default_rng(0)
    arrays = {
        "poses": rng.normal(0, 0.3, (frames, dim)).astype(np.float32),
        "trans": rng.normal(0, 1, (frames, 3)).astype(np.float32),
        "betas": np.zeros(16, np.float32),
        "mocap_frame_rate": np.float64(fps),
        "gender": np.array("female"),
    }
    arrays.update(overrides)
    np.savez(path, **{key: value for key, value in arrays.items() if value is not None})
    return path


def _mesh(path: Path, frames: int = 4, **overrides: object) -> Path:
    rng = np.random.default_rng(1)
    arrays = {
        "vertices": rng.normal(size=(frames, 50, 3)).astype(np.float32),
        "faces": np.array([[0, 1, 2], [2, 3, 49]]),
        "joints": rng.normal(size=(frames, 22, 3)).astype(np.float32),
        "fps": np.float64(30.0),
    }
    arrays.update(overrides)
    np.savez(path, **{key: value for key, value in arrays.items() if value is not None})
    return path


def test_demo_clip_loads() -> None:
    clip = load_clip(CLIPS / "sit_down.npz")
    assert clip.kind == "smplx" and clip.fps == 30.0
    assert clip.poses.shape == (clip.num_frames, 165) and clip.trans.shape == (clip.num_frames, 3)
    assert clip.betas.shape == (10,) and clip.gender == "neutral"
    assert np.array_equal(clip.source_frames, np.arange(clip.num_frames))


def _rejects(path: Path, *words: str) -> None:
    with pytest.raises(InputError) as error:
        load_clip(path)
    message = str(error.value)
    assert str(path) in message and "\n" not in message
    for word in words:
        assert word in message, message


def test_missing_file(tmp_path: Path) -> None:
    _rejects(tmp_path / "nope.npz", "not found")


def test_text_file(tmp_path: Path) -> None:
    path = tmp_path / "clip.npz"
    path.write_text("poses, trans\n1, 2\n")
    _rejects(path, "npz")


def test_truncated_zip(tmp_path: Path) -> None:
    full = _amass(tmp_path / "full.npz", frames=200)
    path = tmp_path / "cut.npz"
    path.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    _rejects(path, "npz")


def test_single_array_npy(tmp_path: Path) -> None:
    path = tmp_path / "clip.npz"
    with open(path, "wb") as stream:
        np.save(stream, np.zeros(3))
    _rejects(path, "npz")


@pytest.mark.parametrize("key", ["trans", "betas"])
def test_missing_key(tmp_path: Path, key: str) -> None:
    _rejects(_amass(tmp_path / "clip.npz", **{key: None}), f"'{key}'", "missing")


def test_missing_poses_and_vertices(tmp_path: Path) -> None:
    path = tmp_path / "clip.npz"
    np.savez(path, something=np.zeros(3))
    _rejects(path, "'poses'", "'vertices'")


def test_wrong_shapes(tmp_path: Path) -> None:
    _rejects(_amass(tmp_path / "a.npz", trans=np.zeros((9, 3))), "'trans'", "(9, 3)", "(10, 3)")
    _rejects(_amass(tmp_path / "b.npz", poses=np.zeros((10, 30))), "'poses'", "(10, 30)")
    _rejects(_mesh(tmp_path / "c.npz", joints=np.zeros((4, 21, 3))), "'joints'", "(4, 21, 3)", "(4, 22, 3)")


def test_nan_names_key_and_frame(tmp_path: Path) -> None:
    poses = np.zeros((10, 165), np.float32)
    poses[6, 40] = np.nan
    _rejects(_amass(tmp_path / "a.npz", poses=poses), "'poses'", "frame 6")
    vertices = np.zeros((4, 50, 3), np.float32)
    vertices[2, 3, 1] = np.inf
    _rejects(_mesh(tmp_path / "b.npz", vertices=vertices), "'vertices'", "frame 2")


def test_too_few_frames(tmp_path: Path) -> None:
    _rejects(_amass(tmp_path / "a.npz", poses=np.zeros((0, 165)), trans=np.zeros((0, 3))), "0 frame(s)")
    _rejects(_amass(tmp_path / "b.npz", poses=np.zeros((1, 165)), trans=np.zeros((1, 3))), "1 frame(s)",
             "at least 2")


def test_coordinates_far_beyond_a_room(tmp_path: Path) -> None:
    trans = np.zeros((10, 3), np.float32)
    trans[3, 0] = 1e9
    _rejects(_amass(tmp_path / "a.npz", trans=trans), "'trans'", "1e+09 m", "frame 3")
    vertices = np.zeros((4, 50, 3), np.float32)
    vertices[1, 7, 2] = 5e4
    _rejects(_mesh(tmp_path / "b.npz", vertices=vertices), "'vertices'", "frame 1")


@pytest.mark.parametrize("fps", [0.0, -30.0, np.nan])
def test_bad_frame_rate(tmp_path: Path, fps: float) -> None:
    _rejects(_amass(tmp_path / "clip.npz", mocap_frame_rate=np.float64(fps)), "frame rate")


def test_missing_frame_rate(tmp_path: Path) -> None:
    _rejects(_amass(tmp_path / "clip.npz", mocap_frame_rate=None), "frame rate")
    _rejects(_mesh(tmp_path / "mesh.npz", fps=None), "frame rate")


def test_faces_out_of_range(tmp_path: Path) -> None:
    _rejects(_mesh(tmp_path / "clip.npz", faces=np.array([[0, 1, 50]])), "'faces'", "[0, 49]")


def test_alternative_frame_rate_key_and_gender(tmp_path: Path) -> None:
    path = _amass(tmp_path / "clip.npz", mocap_frame_rate=None, mocap_framerate=np.float64(30.0))
    clip = load_clip(path)
    assert clip.source_fps == 30.0 and clip.gender == "female"


def test_downsample_60_to_30(tmp_path: Path) -> None:
    source = np.random.default_rng(2).normal(0, 0.3, (90, 165)).astype(np.float32)
    clip = load_clip(_amass(tmp_path / "clip.npz", frames=90, fps=60.0, poses=source))
    assert clip.num_frames == 45 and clip.source_fps == 60.0
    assert np.array_equal(clip.source_frames, np.arange(0, 90, 2))
    assert np.allclose(clip.poses, source[::2], atol=1e-5)


def test_upsample_24_to_30_slerps(tmp_path: Path) -> None:
    frames = 25
    poses = np.zeros((frames, 165), np.float32)
    poses[:, 0] = np.linspace(0.0, 1.2, frames)  # a rotation about x growing steadily
    trans = np.stack([np.linspace(0, 1, frames)] * 3, axis=1)
    clip = load_clip(_amass(tmp_path / "clip.npz", frames=frames, fps=24.0, poses=poses, trans=trans))
    assert clip.num_frames == 31
    assert np.allclose(clip.poses[:, 0], np.linspace(0.0, 1.2, 31), atol=1e-5)
    assert np.allclose(clip.trans[:, 0], np.linspace(0, 1, 31), atol=1e-6)
    assert clip.source_frames[-1] == frames - 1 and np.all(np.diff(clip.source_frames) >= 0)


def test_smplh_and_body_only_padding(tmp_path: Path) -> None:
    smplh = np.random.default_rng(3).normal(size=(5, 156)).astype(np.float32)
    clip = load_clip(_amass(tmp_path / "h.npz", frames=5, poses=smplh))
    assert clip.poses.shape == (5, 165)
    assert np.allclose(clip.poses[:, :66], smplh[:, :66], atol=1e-5)
    assert np.allclose(clip.poses[:, 66:75], 0.0)
    assert np.allclose(clip.poses[:, 75:], smplh[:, 66:], atol=1e-5)
    body = load_clip(_amass(tmp_path / "b.npz", frames=5, dim=66))
    assert body.poses.shape == (5, 165) and np.allclose(body.poses[:, 66:], 0.0)


def test_short_betas_are_padded(tmp_path: Path) -> None:
    clip = load_clip(_amass(tmp_path / "clip.npz", betas=np.ones(4, np.float32)))
    assert np.array_equal(clip.betas, [1, 1, 1, 1, 0, 0, 0, 0, 0, 0])


def test_mesh_sequence(tmp_path: Path) -> None:
    parts = np.zeros(50, np.int8)
    clip = load_clip(_mesh(tmp_path / "clip.npz", parts=parts))
    assert clip.kind == "mesh" and clip.vertices.shape == (4, 50, 3) and clip.joints.shape == (4, 22, 3)
    assert np.array_equal(clip.parts, parts)


def test_save_round_trip_is_atomic(tmp_path: Path) -> None:
    poses = np.zeros((3, 165), np.float32)
    save_clip_npz(tmp_path / "out" / "clip.npz", poses, np.zeros((3, 3)), np.zeros(10), 30.0)
    assert [path.name for path in (tmp_path / "out").iterdir()] == ["clip.npz"]
    assert load_clip(tmp_path / "out" / "clip.npz").num_frames == 3
    save_mesh_clip_npz(
        tmp_path / "mesh.npz", np.zeros((2, 3, 3)), np.array([[0, 1, 2]]), np.zeros((2, 22, 3)), 30
    )
    assert load_clip(tmp_path / "mesh.npz").kind == "mesh"
