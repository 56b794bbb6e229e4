"""The metrics' placed body: its sdf is the scene's at the placed points, in float32 and in pieces of frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paak.metrics import SDF_POINTS, placed_sdf
from paak.pipeline import DEMO_SCENE
from paak.placement import placement_matrix
from paak.scene import load_scene
from paak.transforms import transform_points

VERTICES = SDF_POINTS // 8  # eight frames a piece: a clip of up to 30 frames is measured in up to four pieces


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEMO_SCENE)


@settings(max_examples=12)
@given(frames=st.integers(1, 30), yaw=st.floats(-180, 180), x=st.floats(-1, 8), y=st.floats(-1, 8),
       z=st.floats(-0.5, 1.5), seed=st.integers(0, 2**16))
def test_placed_sdf_is_the_scenes_sdf_at_the_placed_points_whatever_the_pieces(scene, frames: int, yaw: float,
                                                                             x: float, y: float, z: float,
                                                                             seed: int) -> None:
    # Clip-frame points around the body's reach, some of them placed outside the grid (where the sdf grows).
    vertices = np.random.default_rng(seed).uniform([-3, -3, -0.5], [3, 3, 2.5], (frames, VERTICES, 3))
    transform = placement_matrix(np.array([x, y, z]), np.radians(yaw))
    placed, sdf = placed_sdf(scene, vertices.astype(np.float32), transform)
    assert placed.dtype == sdf.dtype == np.float32
    np.testing.assert_allclose(placed, transform_points(vertices, transform), atol=1e-5)
    # float32 arithmetic: within 0.05 mm of the float64 lookup (the metrics' thresholds are centimetres)
    np.testing.assert_allclose(sdf, scene.sdf_at(placed).reshape(frames, VERTICES), atol=5e-5)
    # Each frame measured alone (a piece of its own) gives the same numbers bit for bit.
    alone = [placed_sdf(scene, vertices[frame : frame + 1].astype(np.float32), transform) for frame in range(frames)]
    np.testing.assert_array_equal(placed, np.concatenate([points for points, _ in alone]))
    np.testing.assert_array_equal(sdf, np.concatenate([values for _, values in alone]))
