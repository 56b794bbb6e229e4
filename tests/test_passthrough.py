"""Pass-through (``paak.passthrough``): bones across a surface, and bones inside a wall (issue 24)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from rooms import Room

from paak.io.scenes import load_scene_mesh
from paak.passthrough import _meets, pass_through_frames, segments_cross_triangles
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


def _triangle_and_crossing(data: st.DataObject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A triangle (corners [3, 3]) anywhere from millimetres to tens of metres, at any tilt, a point on it given by
    barycentric weights a hundredth or more from every edge, and a direction [3] at least 10 degrees off its plane."""
    scale = data.draw(st.sampled_from([0.001, 0.05, 1.0, 40.0]))
    at = np.array(data.draw(st.lists(st.floats(-50, 50), min_size=3, max_size=3)))
    corners = at + scale * np.array(data.draw(st.lists(st.floats(-1, 1), min_size=9, max_size=9))).reshape(3, 3)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    edges = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)
    assume(np.linalg.norm(normal) > 0.05 * edges.max() ** 2 > 0)  # no sliver: its inside is a hundredth from its edges
    u, v = data.draw(st.floats(0.01, 0.98)), data.draw(st.floats(0.01, 0.98))
    if u + v > 0.99:
        u, v = u / (u + v) * 0.99, v / (u + v) * 0.99
    point = corners[0] + u * (corners[1] - corners[0]) + v * (corners[2] - corners[0])
    direction = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
    unit_normal = normal / np.linalg.norm(normal)
    assume(abs(direction @ unit_normal) > np.sin(np.radians(10)) * np.linalg.norm(direction) > 0.01)
    return corners, point, direction * scale


@given(st.data())
def test_a_segment_meets_a_triangle_exactly_when_it_reaches_its_plane_inside_it(data) -> None:
    """Exact answers by construction: a segment through a point inside a triangle meets it wherever along the
    segment that point lies; stopped short of the plane, it does not; moved off the triangle within its plane
    (past an edge by a tenth of the triangle), it does not. At millimetre to 40 m sizes, any tilt, far from the
    origin."""
    corners, point, direction = _triangle_and_crossing(data)
    where = data.draw(st.floats(0.02, 0.98))  # the crossing's place along the segment
    start, end = point - where * direction, point + (1 - where) * direction
    crossing = segments_cross_triangles(start[None], end[None], corners[None])
    assert crossing[0]
    short = segments_cross_triangles(start[None], (point - 0.01 * where * direction)[None], corners[None])
    assert not short[0]
    # Off the triangle: past the edge opposite corner 0, along the outward direction in the plane.
    edge_middle = (corners[1] + corners[2]) / 2
    outward = edge_middle - corners[0]
    off = edge_middle + 0.1 * outward - point
    missed = segments_cross_triangles((start + off)[None], (end + off)[None], corners[None])
    assert not missed[0]


def test_the_boxes_and_blocks_leave_out_no_pair_that_meets() -> None:
    """Many segments and triangles at once (more than one block of triangles): the answers are those of testing
    every pair, without the boxes that spare most of the pairs."""
    rng = np.random.default_rng(3)
    corners = rng.uniform(-1, 1, (3000, 1, 3)) + 0.2 * rng.standard_normal((3000, 3, 3))
    starts = rng.uniform(-1, 1, (300, 3))
    ends = starts + 0.3 * rng.standard_normal((300, 3))
    together = segments_cross_triangles(starts, ends, corners)
    every_pair = _meets(np.repeat(starts, len(corners), axis=0), np.repeat(ends, len(corners), axis=0),
                        np.tile(corners, (300, 1, 1))).reshape(300, len(corners)).any(axis=1)
    assert together.tolist() == every_pair.tolist()
    assert 0 < together.sum() < 300
