"""A compact numpy SMPL-X: shape blend, pose blend, 55-joint forward kinematics and skinning."""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak.errors import InputError

NUM_JOINTS = 55
REQUIRED_KEYS = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f")


@dataclass(frozen=True)
class SmplxModel:
    """SMPL-X model arrays: template [N,3], shapedirs [N,3,S], posedirs [N,3,P], regressor, weights."""

    path: str
    v_template: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray
    J_regressor: np.ndarray
    weights: np.ndarray
    parents: np.ndarray
    faces: np.ndarray


def load_smplx_model(path: str | os.PathLike[str], gender: str = "neutral") -> SmplxModel:
    """Read SMPL-X model arrays from a .npz/.pkl file or a directory holding ``SMPLX_<GENDER>.npz|pkl``."""
    file = _model_file(Path(path), gender)
    try:
        if file.suffix == ".pkl":
            with open(file, "rb") as stream:
                data = dict(pickle.load(stream, encoding="latin1"))
        else:
            with np.load(file, allow_pickle=False) as archive:
                data = {key: archive[key] for key in archive.files}
    except Exception as error:
        raise InputError(
            file, f"not a readable SMPL-X model file ({type(error).__name__}: {error})"
        ) from None
    missing = [key for key in REQUIRED_KEYS if key not in data]
    if missing:
        raise InputError(file, f"missing SMPL-X model key '{missing[0]}'")
    arrays = {key: _dense(data[key]) for key in REQUIRED_KEYS}
    vertices = arrays["v_template"].astype(np.float64)
    if arrays["J_regressor"].shape != (NUM_JOINTS, len(vertices)):
        raise InputError(
            file, f"'J_regressor' has shape {arrays['J_regressor'].shape}, expected {(55, len(vertices))}"
        )
    parents = arrays["kintree_table"][0].astype(np.int64)
    parents[0] = -1
    return SmplxModel(
        path=str(file),
        v_template=vertices,
        shapedirs=arrays["shapedirs"].astype(np.float64),
        posedirs=arrays["posedirs"].reshape(len(vertices) * 3, -1).astype(np.float64),
        J_regressor=arrays["J_regressor"].astype(np.float64),
        weights=arrays["weights"].astype(np.float64),
        parents=parents,
        faces=arrays["f"].astype(np.int64),
    )


def shaped(model: SmplxModel, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shaped rest vertices [N, 3] and rest joints [55, 3] for shape coefficients ``betas``."""
    count = min(len(betas), model.shapedirs.shape[2])
    vertices = model.v_template + model.shapedirs[:, :, :count] @ betas[:count]
    return vertices, model.J_regressor @ vertices


def forward(
    model: SmplxModel, poses: np.ndarray, trans: np.ndarray, betas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posed vertices [T, N, 3], world joint transforms [T, 55, 4, 4] and shaped rest vertices [N, 3]."""
    from scipy.spatial.transform import Rotation  # 0.2-0.4 s to import: when a clip is posed, not with paak.body

    frames = len(poses)
    rest_vertices, rest_joints = shaped(model, betas)
    rotations = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(frames, NUM_JOINTS, 3, 3)
    pose_feature = (rotations[:, 1:] - np.eye(3)).reshape(frames, -1)
    posed = rest_vertices + (pose_feature @ model.posedirs.T).reshape(frames, -1, 3)
    world = kinematics(rotations, rest_joints, model.parents)
    world[:, :, :3, 3] += trans[:, None]
    relative = world.copy()
    relative[:, :, :3, 3] -= np.einsum("tjab,jb->tja", world[:, :, :3, :3], rest_joints)
    joints = relative.shape[1]
    blend = model.weights @ relative[:, :, :3, :].transpose(1, 0, 2, 3).reshape(joints, frames * 12)
    blend = blend.reshape(-1, frames, 3, 4).transpose(1, 0, 2, 3)
    vertices = np.einsum("tnab,tnb->tna", blend[..., :3], posed) + blend[..., 3]
    return vertices, world, rest_vertices


def kinematics(rotations: np.ndarray, rest_joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """World transforms [T, J, 4, 4] from local rotations [T, J, 3, 3] and rest joint positions [J, 3]."""
    frames, joints = rotations.shape[:2]
    world = np.zeros((frames, joints, 4, 4))
    world[:, :, 3, 3] = 1.0
    for joint in range(joints):
        parent = parents[joint]
        if parent < 0:
            world[:, joint, :3, :3] = rotations[:, joint]
            world[:, joint, :3, 3] = rest_joints[joint]
            continue
        offset = rest_joints[joint] - rest_joints[parent]
        world[:, joint, :3, :3] = world[:, parent, :3, :3] @ rotations[:, joint]
        world[:, joint, :3, 3] = world[:, parent, :3, 3] + world[:, parent, :3, :3] @ offset
    return world


def _model_file(path: Path, gender: str) -> Path:
    if path.is_file():
        return path
    if path.is_dir():
        for folder in (path, path / "smplx"):
            for name in (gender, "neutral"):
                for suffix in (".npz", ".pkl"):
                    candidate = folder / f"SMPLX_{name.upper()}{suffix}"
                    if candidate.is_file():
                        return candidate
        raise InputError(path, f"no SMPLX_{gender.upper()}.npz or .pkl model file in this directory")
    raise InputError(path, "SMPL-X model path not found")


def _dense(value: object) -> np.ndarray:
    if hasattr(value, "toarray"):
        return np.asarray(value.toarray())
    return np.asarray(value)
