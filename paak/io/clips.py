"""Clip readers: AMASS-style SMPL-X parameter .npz and mesh-sequence .npz, resampled to a common rate.

A BVH file is a skeleton's motion, not a clip of the body: ``paak.io.bvh`` reads it and ``paak.body.retarget`` fits it
to the mannequin; ``paak.readers.read_clip`` reads a clip of either kind.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak.errors import InputError
from paak.io.atomic import write_npz
from paak.joints import NUM_BODY_JOINTS
from paak.resample import lerp_frames, resample_times, slerp_frames

POSE_DIM = 165
SMPLH_DIM = 156
BODY_DIM = 66
NUM_BETAS = 10
DEFAULT_FPS = 30.0
F32 = np.float32
MIN_FRAMES = 2
MAX_EXTENT_M = 1e4  # a coordinate beyond 10 km is not a body in metres (centimetres read as metres, garbage)
FRAME_RATE_KEYS = ("mocap_frame_rate", "mocap_framerate")

ZIP_MAGIC = b"PK\x03\x04"  # every .npz archive is a zip file


@dataclass(frozen=True)
class Clip:
    """A motion clip as loaded: SMPL-X parameters (``kind == "smplx"``) or a mesh sequence (``"mesh"``)."""

    path: str
    kind: str
    fps: float
    source_fps: float
    source_frames: np.ndarray
    poses: np.ndarray | None = None
    trans: np.ndarray | None = None
    betas: np.ndarray | None = None
    gender: str = "neutral"
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    joints: np.ndarray | None = None
    parts: np.ndarray | None = None
    warnings: tuple[str, ...] = ()  # what the reader changed or guessed, one line each (``paak info`` shows them)

    @property
    def num_frames(self) -> int:
        """Number of frames after resampling."""
        return len(self.source_frames)

    def parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(poses [T, 165], trans [T, 3], betas [10]) of a SMPL-X parameter clip."""
        if self.poses is None or self.trans is None or self.betas is None:
            raise ValueError(f"{self.path} is a mesh sequence, not SMPL-X parameters")
        return self.poses, self.trans, self.betas

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices [T, N, 3], faces [F, 3], joints [T, 22, 3]) of a mesh-sequence clip."""
        if self.vertices is None or self.faces is None or self.joints is None:
            raise ValueError(f"{self.path} holds SMPL-X parameters, not a mesh sequence")
        return self.vertices, self.faces, self.joints


def load_clip(path: str | os.PathLike[str], fps: float = DEFAULT_FPS) -> Clip:
    """Read a SMPL-X parameter or mesh-sequence .npz and resample it to ``fps``."""
    data = _read_npz(path)
    if "poses" in data:
        return _smplx_clip(path, data, fps)
    if "vertices" in data:
        return _mesh_clip(path, data, fps)
    raise InputError(path, "missing key 'poses' (SMPL-X parameters) or 'vertices' (mesh sequence)")


def save_clip_npz(
    path: str | Path,
    poses: np.ndarray,
    trans: np.ndarray,
    betas: np.ndarray,
    fps: float,
    gender: str = "neutral",
    extra: dict[str, np.ndarray] | None = None,
) -> None:
    """Write an AMASS-layout SMPL-X .npz atomically (a temporary file renamed into place); ``extra`` arrays
    are stored beside the AMASS keys (readers ignore keys they do not know)."""
    arrays: dict[str, np.ndarray] = {
        "poses": np.asarray(poses, np.float32),
        "trans": np.asarray(trans, np.float32),
        "betas": np.asarray(betas, np.float32),
        "mocap_frame_rate": np.asarray(fps, np.float64),
        "gender": np.array(gender),
        **(extra or {}),
    }
    write_npz(path, compressed=True, **arrays)


def save_mesh_clip_npz(
    path: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    joints: np.ndarray,
    fps: float,
    parts: np.ndarray | None = None,
) -> None:
    """Write a mesh-sequence .npz atomically."""
    arrays: dict[str, np.ndarray] = {
        "vertices": np.asarray(vertices, np.float32),
        "faces": np.asarray(faces, np.int32),
        "joints": np.asarray(joints, np.float32),
        "fps": np.asarray(fps, np.float64),
    }
    if parts is not None:
        arrays["parts"] = np.asarray(parts, np.int8)
    write_npz(path, compressed=True, **arrays)


def _read_npz(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    if not Path(path).is_file():
        raise InputError(path, "file not found")
    with open(path, "rb") as file:
        if file.read(4) != ZIP_MAGIC:
            raise InputError(path, "not a clip: not an .npz archive of arrays (a zip file)")
    try:
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise InputError(path, "not an .npz archive (it holds a single array)")
        with archive:
            return {key: archive[key] for key in archive.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as error:
        if isinstance(error, InputError):
            raise
        raise InputError(path, f"not a clip: a damaged .npz archive ({type(error).__name__}: {error})") from None


def _smplx_clip(path: str | os.PathLike[str], data: dict[str, np.ndarray], fps: float) -> Clip:
    poses = _numeric(path, data, "poses", ndim=2)
    if poses.shape[1] < BODY_DIM:
        raise InputError(path, f"'poses' has shape {poses.shape}, expected [T, 165], [T, 156] or [T, >=66]")
    poses = _pad_poses(poses[:, :POSE_DIM])
    frames = _frame_count(path, poses)
    trans = _numeric(path, data, "trans", ndim=2)
    if trans.shape != (frames, 3):
        raise InputError(path, f"'trans' has shape {trans.shape}, expected {(frames, 3)}")
    betas = _numeric(path, data, "betas").reshape(-1)[:NUM_BETAS]
    betas = np.pad(betas, (0, NUM_BETAS - len(betas)))
    source_fps = _frame_rate(path, data, FRAME_RATE_KEYS)
    for key, values in (("poses", poses), ("trans", trans), ("betas", betas[None])):
        _check_finite(path, key, values)
    _check_extent(path, "trans", trans)
    times, source_frames = resample_times(frames, source_fps, fps)
    return Clip(
        path=str(path),
        kind="smplx",
        fps=float(fps),
        source_fps=source_fps,
        source_frames=source_frames,
        poses=slerp_frames(poses.reshape(frames, -1, 3), times).reshape(-1, POSE_DIM).astype(F32),
        trans=lerp_frames(trans, times).astype(np.float32),
        betas=betas.astype(np.float32),
        gender=_gender(data),
    )


def _mesh_clip(path: str | os.PathLike[str], data: dict[str, np.ndarray], fps: float) -> Clip:
    vertices = _numeric(path, data, "vertices", ndim=3)
    if vertices.shape[2] != 3:
        raise InputError(path, f"'vertices' has shape {vertices.shape}, expected [T, N, 3]")
    frames = _frame_count(path, vertices)
    count = vertices.shape[1]
    faces = _numeric(path, data, "faces", ndim=2)
    if faces.shape[1] != 3 or len(faces) == 0:
        raise InputError(path, f"'faces' has shape {faces.shape}, expected [F, 3] with F > 0")
    if not np.issubdtype(faces.dtype, np.integer):
        raise InputError(path, f"'faces' must hold integers, got {faces.dtype}")
    if faces.min() < 0 or faces.max() >= count:
        bounds = f"[{faces.min()}, {faces.max()}]"
        raise InputError(path, f"'faces' indices must lie in [0, {count - 1}], got {bounds}")
    joints = _numeric(path, data, "joints", ndim=3)
    if joints.shape != (frames, NUM_BODY_JOINTS, 3):
        raise InputError(path, f"'joints' has shape {joints.shape}, expected {(frames, NUM_BODY_JOINTS, 3)}")
    source_fps = _frame_rate(path, data, ("fps",))
    for key, values in (("vertices", vertices), ("joints", joints)):
        _check_finite(path, key, values)
        _check_extent(path, key, values)
    times, source_frames = resample_times(frames, source_fps, fps)
    return Clip(
        path=str(path),
        kind="mesh",
        fps=float(fps),
        source_fps=source_fps,
        source_frames=source_frames,
        vertices=lerp_frames(vertices, times).astype(np.float32),
        faces=faces.astype(np.int64),
        joints=lerp_frames(joints, times).astype(np.float32),
        parts=_parts(path, data, count),
    )


def _numeric(
    path: str | os.PathLike[str], data: dict[str, np.ndarray], key: str, ndim: int | None = None
) -> np.ndarray:
    if key not in data:
        raise InputError(path, f"missing key '{key}'")
    values = data[key]
    if not (np.issubdtype(values.dtype, np.number) or values.dtype == bool):
        raise InputError(path, f"'{key}' must be numeric, got dtype {values.dtype}")
    if ndim is not None and values.ndim != ndim:
        raise InputError(path, f"'{key}' has shape {values.shape}, expected {ndim} dimensions")
    return values


def _pad_poses(poses: np.ndarray) -> np.ndarray:
    # SMPL-H stores hands right after the body (no jaw/eyes); SMPL-X puts jaw and eyes in between.
    if poses.shape[1] == SMPLH_DIM:
        poses = np.concatenate((poses[:, :BODY_DIM], np.zeros((len(poses), 9)), poses[:, BODY_DIM:]), axis=1)
    return np.pad(poses.astype(np.float64), ((0, 0), (0, POSE_DIM - poses.shape[1])))


def _frame_count(path: str | os.PathLike[str], values: np.ndarray) -> int:
    if len(values) < MIN_FRAMES:
        raise InputError(path, f"the clip has {len(values)} frame(s); a clip needs at least {MIN_FRAMES} "
                               "(motion, keyframes and contact all need more than one pose)")
    return len(values)


def _check_extent(path: str | os.PathLike[str], key: str, values: np.ndarray) -> None:
    far = np.abs(values.reshape(len(values), -1)).max(axis=1) > MAX_EXTENT_M
    if far.any():
        first = int(np.argmax(far))
        raise InputError(path, f"'{key}' reaches {np.abs(values[first]).max():.3g} m at frame {first}; a clip "
                               f"is expected in metres within {MAX_EXTENT_M:g} m of its origin")


def _frame_rate(path: str | os.PathLike[str], data: dict[str, np.ndarray], keys: tuple[str, ...]) -> float:
    key = next((key for key in keys if key in data), None)
    if key is None:
        raise InputError(path, f"missing frame rate (key {' or '.join(repr(k) for k in keys)})")
    values = data[key]
    if values.size != 1 or not np.issubdtype(values.dtype, np.number):
        raise InputError(path, f"'{key}' must be one number, got {values!r}")
    rate = float(values.reshape(()))
    if not np.isfinite(rate) or rate <= 0:
        raise InputError(path, f"'{key}' must be a positive frame rate, got {rate}")
    return rate


def _check_finite(path: str | os.PathLike[str], key: str, values: np.ndarray) -> None:
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
    if bad.any():
        raise InputError(path, f"'{key}' holds NaN or infinite values (first at frame {int(np.argmax(bad))})")


def _parts(path: str | os.PathLike[str], data: dict[str, np.ndarray], count: int) -> np.ndarray | None:
    if "parts" not in data:
        return None
    parts = _numeric(path, data, "parts").reshape(-1)
    if parts.shape != (count,):
        raise InputError(path, f"'parts' has shape {data['parts'].shape}, expected {(count,)}")
    return parts.astype(np.int8)


def _gender(data: dict[str, np.ndarray]) -> str:
    if "gender" not in data:
        return "neutral"
    value = data["gender"]
    text = value.item() if value.size == 1 else "neutral"
    return (text.decode() if isinstance(text, bytes) else str(text)).strip().lower() or "neutral"
