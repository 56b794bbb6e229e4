"""Posed bodies: a clip turned into per-frame vertices, joints, parts, a fixed sample and a skeleton."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib.metadata import version
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paak.body import smplx
from paak.body.parts import label_parts
from paak.body.sampling import farthest_point_sample
from paak.body.skinning import skin, weight_matrix
from paak.io.clips import Clip
from paak.joints import NUM_BODY_JOINTS
from paak.resources import resource

# mannequin-x and SciPy (0.4-0.6 s to import) are imported when a body is first posed: the application imports
# this module (BodySequence) with its window and poses clips later, in a worker.
if TYPE_CHECKING:
    from mannequin import Mannequin

MANNEQUIN_VERSION = version("mannequin-x")
MANNEQUIN_REST = resource("body", "mannequin_rest.npz")  # the mean shape's vertex sample and parts (``_shipped_rest``)
SKIN_INFLUENCES = 4


@dataclass(frozen=True)
class Skeleton:
    """What a skinned export needs: vertices[t] = sum_k w_k * world[t, j_k] @ inverse_bind[j_k] @ bind."""

    joint_names: tuple[str, ...]
    parents: np.ndarray
    world_transforms: np.ndarray
    inverse_bind: np.ndarray
    bind_vertices: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray

    def skinned_vertices(self) -> np.ndarray:
        """Vertices [T, N, 3] by linear blend skinning of the bind mesh."""
        weights = weight_matrix(self.skin_joints, self.skin_weights, len(self.joint_names))
        return skin(self.world_transforms, self.inverse_bind, self.bind_vertices, weights)


@dataclass(frozen=True)
class BodySequence:
    """A posed body per frame in clip coordinates (z up, metres)."""

    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    parts: np.ndarray
    sample: np.ndarray
    fps: float
    source_frames: np.ndarray
    skeleton: Skeleton | None = None

    @property
    def sampled_vertices(self) -> np.ndarray:
        """Vertices of the fixed downsampled set [T, M, 3]."""
        return self.vertices[:, self.sample]

    @property
    def num_frames(self) -> int:
        """Number of frames."""
        return len(self.vertices)


@dataclass(frozen=True)
class MannequinSkin:
    """What mannequin-x keeps private and export and our batch skinning need: its skin and bind pose."""

    skin_joints: np.ndarray  # [N, 4] int64 joint of each influence
    skin_weights: np.ndarray  # [N, 4] float32, each row sums to 1
    bind_vertices: np.ndarray  # [N, 3] float32 rest-pose vertices (SMPL-X rest frame, y up, metres)
    bind_positions: np.ndarray  # [J, 3] float64 rest-pose joint positions
    hand_mean: np.ndarray  # [90] float32 the relaxed hand pose AMASS values are relative to


def mannequin_skin(model: Mannequin) -> MannequinSkin:
    """The one place that reads mannequin-x internals (it has no public API for its skin); a test checks that
    skinning with them reproduces the library's own ``Mannequin.vertices``, so a release that changes them
    fails loudly there rather than posing bodies wrongly."""
    from mannequin import _io as mannequin_io

    try:
        identity = model._identity
        return MannequinSkin(
            skin_joints=np.asarray(model._skin_joint_indices).astype(np.int64),
            skin_weights=np.asarray(model._skin_weights, np.float32),
            bind_vertices=np.asarray(identity["skin_vertices"], np.float32),
            bind_positions=np.asarray(identity["skin_bind_positions"], np.float64),
            hand_mean=mannequin_io.load_calibration().hand_mean.astype(np.float32),
        )
    except (AttributeError, KeyError) as error:
        raise RuntimeError(f"mannequin-x {MANNEQUIN_VERSION} no longer exposes its skin as PAAK expects "
                           f"({type(error).__name__}: {error}); pin the version in pyproject.toml") from error


class MannequinBody:
    """The mannequin-x wooden body for one SMPL-X shape, posed from AMASS parameters in batches."""

    def __init__(self, betas: np.ndarray | None = None) -> None:
        from mannequin import Mannequin

        self.model = Mannequin("wooden", shape=_shape(betas), flat_hand_mean=True)
        skin = mannequin_skin(self.model)
        self.hand_mean = skin.hand_mean
        self.skin_joints = skin.skin_joints
        self.skin_weights = skin.skin_weights
        self.bind_vertices = skin.bind_vertices
        bind_positions = skin.bind_positions
        self.inverse_bind = np.tile(np.eye(4), (len(bind_positions), 1, 1))
        self.inverse_bind[:, :3, 3] = -bind_positions
        self.weights = weight_matrix(self.skin_joints, self.skin_weights, len(bind_positions))

    @property
    def faces(self) -> np.ndarray:
        """Triangle indices [F, 3]."""
        return np.asarray(self.model.faces, np.int64)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of all skeleton joints (SMPL-X names, body joints first)."""
        return self.model.joint_names

    def transforms(self, poses: np.ndarray, trans: np.ndarray) -> np.ndarray:
        """World joint transforms [T, J, 4, 4] for AMASS poses [T, 165] and translations [T, 3]."""
        poses = np.asarray(poses, np.float64)
        return self.model.forward_skeleton(
            body_pose=poses[:, 3:66].reshape(-1, 21, 3),
            head_pose=np.zeros((len(poses), 3, 3)),
            hand_pose=poses[:, 75:165].reshape(-1, 30, 3),
            pelvis_rotation=poses[:, :3],
            global_translation=np.asarray(trans, np.float64),
        )

    def vertices(self, transforms: np.ndarray, subset: np.ndarray | None = None) -> np.ndarray:
        """Skinned vertices [T, N, 3] (or only ``subset`` of them) for world joint transforms."""
        if subset is None:
            return skin(transforms, self.inverse_bind, self.bind_vertices, self.weights)
        return skin(transforms, self.inverse_bind, self.bind_vertices[subset], self.weights[subset])

    def rest_joints(self) -> np.ndarray:
        """Body joint positions [22, 3] in the rest pose."""
        zeros = np.zeros((1, 165))
        return self.transforms(zeros, np.zeros((1, 3)))[0, :NUM_BODY_JOINTS, :3, 3]

    @cached_property
    def rest_sha256(self) -> str:
        """The SHA-256 of the rest pose (vertices as float32, body joints as float64): which body shipped data fit."""
        digest = hashlib.sha256(np.ascontiguousarray(self.bind_vertices, np.float32).tobytes())
        digest.update(np.ascontiguousarray(self.rest_joints(), np.float64).tobytes())
        return digest.hexdigest()

    @cached_property
    def parts(self) -> np.ndarray:
        """Part index [N] of each vertex, labelled on the rest pose once per shape (a touch-up poses the body again);
        the mean shape's are shipped."""
        shipped = _shipped_rest_of(self)
        parts = shipped["parts"] if shipped is not None else label_parts(self.bind_vertices, self.rest_joints())
        parts.flags.writeable = False  # shared by every clip of this shape
        return parts

    def skeleton(self, transforms: np.ndarray) -> Skeleton:
        """The export skeleton for these world transforms."""
        return Skeleton(
            joint_names=self.joint_names,
            parents=np.asarray(self.model.parents, np.int64),
            world_transforms=transforms.astype(np.float32),
            inverse_bind=self.inverse_bind.astype(np.float32),
            bind_vertices=self.bind_vertices,
            skin_joints=self.skin_joints,
            skin_weights=self.skin_weights,
        )


def pose_clip(clip: Clip, body_model: str | os.PathLike[str] | None = None) -> BodySequence:
    """Pose a clip: SMPL-X parameters with the mannequin (or SMPL-X files at ``body_model``), or a mesh."""
    if clip.kind == "mesh":
        return _mesh_sequence(clip)
    if body_model is None:
        return _mannequin_sequence(clip)
    return _smplx_sequence(clip, smplx.load_smplx_model(body_model, clip.gender))


@lru_cache(maxsize=4)
def _shaped_mannequin(betas: bytes) -> MannequinBody:
    """The mannequin of one shape (``betas``: float32 bytes), made once per process: its skin and weights take
    0.15-0.3 s to build, and a command poses a clip (and samples the mean shape) more than once."""
    body = MannequinBody(np.frombuffer(betas, np.float32))
    for shared in (body.bind_vertices, body.inverse_bind, body.skin_joints, body.skin_weights, body.hand_mean):
        shared.flags.writeable = False  # one body serves every caller
    return body


def mannequin_body(betas: np.ndarray | None = None) -> MannequinBody:
    """The mannequin for these shape parameters (default: the mean shape), shared within the process."""
    return _shaped_mannequin(np.ascontiguousarray(_shape(betas)).tobytes())


def _shape(betas: np.ndarray | None) -> np.ndarray:
    """The mannequin's 10 shape parameters from a clip's betas (None: the mean shape)."""
    return np.zeros(10, np.float32) if betas is None else np.asarray(betas, np.float32)[:10]


def _mannequin_sequence(clip: Clip) -> BodySequence:
    poses, trans, betas = clip.parameters()
    body = mannequin_body(betas)
    transforms = body.transforms(poses, trans)
    return BodySequence(
        vertices=body.vertices(transforms),
        faces=body.faces,
        joints=transforms[:, :NUM_BODY_JOINTS, :3, 3].astype(np.float32),
        parts=body.parts,
        sample=_mannequin_sample(),
        fps=clip.fps,
        source_frames=clip.source_frames,
        skeleton=body.skeleton(transforms),
    )


@lru_cache(maxsize=1)
def _mannequin_sample() -> np.ndarray:
    # Sampled once on the mean-shape rest mesh so every mannequin clip shares the same vertex set. The sample is
    # shipped (the sampling is 0.1-0.15 s of every command that poses a clip) and used while the body is the one it
    # was sampled on; another body (a new mannequin-x) is sampled here.
    body = mannequin_body()
    shipped = _shipped_rest_of(body)
    return shipped["sample"] if shipped is not None else farthest_point_sample(body.bind_vertices)


@lru_cache(maxsize=1)
def _shipped_rest() -> dict[str, np.ndarray]:
    """The mean-shape mannequin's vertex sample and part labels as shipped, with the ``rest_sha256`` of its rest pose
    (labelling the parts is 0.05 s of every command that poses a clip)."""
    with np.load(MANNEQUIN_REST) as shipped:
        return {key: shipped[key] for key in shipped.files}


def _shipped_rest_of(body: MannequinBody) -> dict[str, np.ndarray] | None:
    """The shipped rest data if they were made on this body's rest pose, else None."""
    shipped = _shipped_rest()
    return shipped if str(shipped["rest_sha256"]) == body.rest_sha256 else None


def write_mannequin_rest(path: Path = MANNEQUIN_REST) -> None:
    """Sample and label the mean-shape mannequin and write them as shipped (``scripts/make_mannequin_rest.py``)."""
    from paak.io.atomic import write_npz

    body = mannequin_body()
    write_npz(path, sample=farthest_point_sample(body.bind_vertices),
              parts=label_parts(body.bind_vertices, body.rest_joints()), rest_sha256=np.array(body.rest_sha256))


def _smplx_sequence(clip: Clip, model: smplx.SmplxModel) -> BodySequence:
    poses, trans, betas = clip.parameters()
    vertices, world, rest_vertices = smplx.forward(model, poses.astype(np.float64), trans.astype(np.float64), betas)
    _, rest_joints = smplx.shaped(model, betas)
    strongest = np.argsort(model.weights, axis=1)[:, -SKIN_INFLUENCES:]
    weights = np.take_along_axis(model.weights, strongest, axis=1)
    inverse_bind = np.tile(np.eye(4), (smplx.NUM_JOINTS, 1, 1))
    inverse_bind[:, :3, 3] = -rest_joints
    skeleton = Skeleton(
        joint_names=tuple(f"joint_{index}" for index in range(smplx.NUM_JOINTS)),
        parents=model.parents,
        world_transforms=world.astype(np.float32),
        inverse_bind=inverse_bind.astype(np.float32),
        bind_vertices=rest_vertices.astype(np.float32),
        skin_joints=strongest.astype(np.int64),
        skin_weights=(weights / weights.sum(axis=1, keepdims=True)).astype(np.float32),
    )
    return BodySequence(
        vertices=vertices.astype(np.float32),
        faces=model.faces,
        joints=world[:, :NUM_BODY_JOINTS, :3, 3].astype(np.float32),
        parts=label_parts(rest_vertices, rest_joints[:NUM_BODY_JOINTS]),
        sample=farthest_point_sample(model.v_template),
        fps=clip.fps,
        source_frames=clip.source_frames,
        skeleton=skeleton,
    )


def _mesh_sequence(clip: Clip) -> BodySequence:
    vertices, faces, joints = clip.mesh()
    parts = clip.parts if clip.parts is not None else label_parts(vertices[0], joints[0])
    return BodySequence(
        vertices=vertices,
        faces=faces,
        joints=joints,
        parts=parts,
        sample=farthest_point_sample(vertices[0]),
        fps=clip.fps,
        source_frames=clip.source_frames,
        skeleton=None,
    )
