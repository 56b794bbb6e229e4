"""Linear blend skinning vectorised over frames with a sparse vertex-joint weight matrix."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sparse


def weight_matrix(skin_joints: np.ndarray, skin_weights: np.ndarray, num_joints: int) -> sparse.csr_matrix:
    """Sparse [N, J] matrix of skinning weights from per-vertex joint indices and weights [N, K]."""
    import scipy.sparse as sparse  # imported when a body is made, not with paak.body (see ``paak.body.model``)

    rows = np.repeat(np.arange(len(skin_joints)), skin_joints.shape[1])
    return sparse.csr_matrix(
        (skin_weights.ravel().astype(np.float32), (rows, skin_joints.ravel())),
        shape=(len(skin_joints), num_joints),
    )


def skin(
    world_transforms: np.ndarray,
    inverse_bind: np.ndarray,
    bind_vertices: np.ndarray,
    weights: sparse.spmatrix,
) -> np.ndarray:
    """Vertices [T, N, 3] = sum_j w_nj * (world[t, j] @ inverse_bind[j]) @ [bind_n, 1]."""
    frames, joints = world_transforms.shape[:2]
    blend = np.einsum("tjab,jbc->tjac", world_transforms[..., :3, :], inverse_bind).astype(np.float32)
    blended = weights @ blend.transpose(1, 0, 2, 3).reshape(joints, frames * 12)
    blended = blended.reshape(len(bind_vertices), frames, 3, 4)
    bind = bind_vertices.astype(np.float32)
    vertices = blended[..., 3].copy()
    for axis in range(3):
        vertices += blended[..., axis] * bind[:, None, axis, None]
    return vertices.transpose(1, 0, 2)
