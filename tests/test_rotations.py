"""Rotation vectors to and from matrices (``paak.rotations``) against scipy's ``Rotation``, at every angle from zero
(the series) to a half turn (the quaternion's last branch)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from paak.rotations import SMALL_ANGLE, matrices_from_rotvecs, rotvecs_from_matrices

ANGLES = st.one_of(st.just(0.0), st.floats(1e-12, 10 * SMALL_ANGLE), st.floats(0.0, np.pi),
                   st.floats(np.pi - 1e-6, np.pi), st.floats(np.pi, 4 * np.pi))
AXES = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).filter(lambda axis: np.linalg.norm(axis) > 1e-3)


@st.composite
def rotvec_batches(draw: st.DrawFn) -> np.ndarray:
    """[K, 3] rotation vectors: drawn angles about drawn axes."""
    pairs = draw(st.lists(st.tuples(ANGLES, AXES), min_size=1, max_size=20))
    return np.array([angle * np.asarray(axis) / np.linalg.norm(axis) for angle, axis in pairs])


@given(rotvec_batches())
def test_matrices_of_rotation_vectors_are_scipys(rotvecs: np.ndarray) -> None:
    matrices = matrices_from_rotvecs(rotvecs)
    np.testing.assert_allclose(matrices, Rotation.from_rotvec(rotvecs).as_matrix(), rtol=0, atol=4e-16)
    np.testing.assert_allclose(matrices @ np.swapaxes(matrices, -1, -2), np.broadcast_to(np.eye(3), matrices.shape),
                               rtol=0, atol=2e-15)


@given(rotvec_batches(), rotvec_batches())
def test_rotation_vectors_of_matrices_are_scipys_and_turn_back_into_them(first: np.ndarray,
                                                                         second: np.ndarray) -> None:
    # The drawn rotations and products of them, as the touch-up's IK makes them: orthonormal to rounding.
    count = min(len(first), len(second))
    matrices = np.concatenate([Rotation.from_rotvec(first).as_matrix(), Rotation.from_rotvec(first[:count]).as_matrix()
                               @ Rotation.from_rotvec(second[:count]).as_matrix()])
    rotvecs = rotvecs_from_matrices(matrices)
    angles = np.linalg.norm(rotvecs, axis=-1)
    assert (angles <= np.pi + 1e-12).all()
    # At a half turn the axis and its opposite are the same rotation: compare where the sign is settled.
    settled = angles < np.pi - 1e-6
    np.testing.assert_allclose(rotvecs[settled], Rotation.from_matrix(matrices).as_rotvec()[settled], rtol=0,
                               atol=4e-15)
    np.testing.assert_allclose(matrices_from_rotvecs(rotvecs), matrices, rtol=0, atol=2e-14)


def test_any_leading_shape_is_kept() -> None:
    rotvecs = np.random.default_rng(0).normal(size=(4, 22, 3))
    matrices = matrices_from_rotvecs(rotvecs)
    assert matrices.shape == (4, 22, 3, 3)
    assert rotvecs_from_matrices(matrices).shape == (4, 22, 3)
    np.testing.assert_allclose(matrices_from_rotvecs(rotvecs_from_matrices(matrices)), matrices, atol=1e-14)
