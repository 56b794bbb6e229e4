"""Other actors as obstacles: the frames a body holds its pose, and the inter-actor metric over the timeline."""

import numpy as np

from paak.placement.obstacles import BodySpheres, Obstacle, held_poses, inter_actor_metrics, obstacle_field


def _still(x: float, frames: int) -> BodySpheres:
    """One sphere of radius 0.1 m standing at (x, 0, 1) for ``frames`` frames."""
    centres = np.tile(np.array([[[x, 0.0, 1.0]]], np.float32), (frames, 1, 1))
    return BodySpheres(centres, np.array([0.1], np.float32), centres[:, 0])


def _moving(x0: float, step: float, frames: int) -> BodySpheres:
    """One sphere of radius 0.1 m moving along x by ``step`` per frame."""
    centres = np.zeros((frames, 1, 3), np.float32)
    centres[:, 0, 0] = x0 + step * np.arange(frames)
    centres[:, 0, 2] = 1.0
    return BodySpheres(centres, np.array([0.1], np.float32), centres[:, 0])


def test_held_poses_cover_the_timeline_before_and_after_the_clip() -> None:
    others = [Obstacle(_still(0.0, 10), 0)]
    scene_frames, clip_frames = held_poses(4, 3, others)
    assert scene_frames.tolist() == [0, 1, 2, 7, 8, 9]
    assert clip_frames.tolist() == [0, 0, 0, 3, 3, 3]
    assert held_poses(4, 0, [])[0].size == 0
    assert held_poses(12, 0, others)[0].size == 0  # the clip outlasts every obstacle: nothing is held


def test_a_held_last_pose_that_another_body_walks_into_is_an_intersection() -> None:
    # The first body walks from x = 2 towards x = 0 over 20 frames; the second plays 3 frames at x = 0.5 and
    # then stands there: the walker reaches it long after the second clip has ended.
    walker, stander = _moving(2.0, -0.1, 20), _still(0.5, 3)
    inter = inter_actor_metrics([walker, stander], [0, 0])
    assert inter["penetration_m"] > 0.15 and inter["closest_m"] < -0.15
    assert 0 < inter["touching_frames"] < 1
    clear = inter_actor_metrics([walker, _still(5.0, 3)], [0, 0])
    assert clear["penetration_m"] == 0 and clear["touching_frames"] == 0


def test_obstacle_field_is_the_distance_to_the_spheres() -> None:
    spheres = _moving(0.0, 0.05, 3)
    field = obstacle_field(spheres.centres, spheres.radii, cell=0.05)
    index = np.array([[4, 6, 8], [10, 6, 8], [6, 9, 3]])
    points = field.origin + index * field.cell
    for frame in range(3):
        exact = np.linalg.norm(points - spheres.centres[frame, 0], axis=1) - 0.1
        looked_up = field.distance[frame][tuple(index.T)]
        assert np.allclose(looked_up, np.minimum(exact, 0.3), atol=1e-5)
