"""Pass-through (``paak.passthrough``): bones across a surface, and bones inside a wall (issue 24)."""

from __future__ import annotations

import numpy as np
import pytest
from rooms import Room

from paak.io.scenes import load_scene_mesh
from paak.passthrough import pass_through_frames
from paak.pipeline import RESOURCES, prepare_clip


@pytest.fixture(scope="module")
def walk_joints() -> np.ndarray:
    """The demo walk's joints [T, 22, 3] turned to walk along y, centred on the origin (it walks 2.9 m)."""
    joints = prepare_clip(RESOURCES / "clips" / "walk.npz").body.joints[..., [1, 0, 2]]
    joints[..., :2] -= (joints[..., :2].min(axis=(0, 1)) + joints[..., :2].max(axis=(0, 1))) / 2
    return joints


@pytest.fixture(scope="module")
def thick_wall_room(tmp_path_factory: pytest.TempPathFactory):
    """A floor and a wall block 1.2 m thick (a corner where walls meet, a chimney breast), 2.5 m high."""
    room = Room(0.0, (-4.0, -4.0, 4.0, 4.0))
    room.add_box("floor", np.array([0.0, 0.0, -0.05]), np.array([8.0, 8.0, 0.1]))
    room.add_box("wall", np.array([0.0, 0.0, 1.25]), np.array([1.2, 6.0, 2.5]))
    path = tmp_path_factory.mktemp("wall") / "room.obj"
    room.write_obj(path, 1.0, False)
    return load_scene_mesh(path)


def test_a_body_inside_a_wall_passes_through_it_in_every_frame(walk_joints, thick_wall_room) -> None:
    """A body walking along inside the wall crosses none of its faces, yet is through it: every frame counts.
    Before issue 24 none did."""
    assert pass_through_frames(thick_wall_room, walk_joints).all()


def test_a_body_clear_of_the_wall_does_not_pass_through(walk_joints, thick_wall_room) -> None:
    clear = walk_joints + [2.0 - walk_joints[..., 0].min(), 0.0, 0.0]  # beside the wall, 1.4 m from its face
    assert not pass_through_frames(thick_wall_room, clear).any()
