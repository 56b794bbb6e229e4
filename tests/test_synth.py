"""The procedural motions and the committed demo clips: feet on the floor, seats, smoothness."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from paak import synth
from paak.body import PART_INDEX, MannequinBody, pose_clip
from paak.io.clips import load_clip

CLIPS = Path(__file__).resolve().parents[1] / "paak" / "resources" / "clips"
SEAT, BED, TABLE = 0.44, 0.45, 0.74


@pytest.fixture(scope="module")
def regions() -> synth.Regions:
    return synth.Regions(MannequinBody())


@pytest.fixture(scope="module")
def bodies():
    return {
        name: pose_clip(load_clip(CLIPS / f"{name}.npz"))
        for name in ("sit_down", "lie_back", "walk", "reach_table")
    }


def _sole_heights(body, regions: synth.Regions) -> np.ndarray:
    return np.stack([body.vertices[:, regions.soles[side], 2].min(axis=1) for side in "lr"], axis=1)


@pytest.mark.parametrize("name", ["sit_down", "walk", "reach_table"])
def test_feet_on_the_floor(bodies, regions, name: str) -> None:
    body = bodies[name]
    soles = _sole_heights(body, regions)
    assert np.abs(soles.min(axis=1)).max() < 0.02
    assert body.vertices[:, :, 2].min() > -0.01
    if name != "walk":
        assert soles.max() < 0.02  # both feet stay planted


def test_walk_stance_foot_does_not_slide(bodies, regions) -> None:
    body = bodies["walk"]
    soles = _sole_heights(body, regions)
    slides = []
    for side, index in enumerate("lr"):
        points = body.vertices[:, regions.soles[index]]
        stance = (soles[:, side] < 0.003) & (soles[:, side] <= soles[:, 1 - side] + 1e-4)
        for t in np.flatnonzero(stance[:-1] & stance[1:]):
            contact = np.argmin(points[t + 1, :, 2])
            slides.append(np.linalg.norm(points[t + 1, contact, :2] - points[t, contact, :2]))
    assert len(slides) > 20 and max(slides) < 0.01
    travelled = np.linalg.norm(body.joints[-1, 0, :2] - body.joints[0, 0, :2])
    assert 1.5 < travelled < 4.0


def test_sit_down_lands_on_the_seat(bodies, regions) -> None:
    body = bodies["sit_down"]
    pelvis = body.joints[:, 0, 2]
    assert pelvis[-1] < pelvis[0] - 0.2 and np.all(np.diff(pelvis) < 1e-3)
    assert abs(body.vertices[-1, regions.buttocks, 2].min() - SEAT) < 0.03
    thigh = body.joints[-1, 4] - body.joints[-1, 1]
    assert abs(thigh[2]) / np.linalg.norm(thigh) < 0.35  # roughly horizontal


def test_lie_back_ends_supine_on_the_bed(bodies, regions) -> None:
    body = bodies["lie_back"]
    torso = body.joints[-1, 12] - body.joints[-1, 0]
    assert abs(torso[2]) / np.linalg.norm(torso) < 0.3
    back = body.vertices[-1, regions.lying]
    assert abs(back[:, 2].min() - BED) < 0.02
    torso_parts = np.isin(body.parts, [PART_INDEX["torso"], PART_INDEX["pelvis"]])
    assert body.vertices[-1, torso_parts, 2].max() < BED + 0.4
    legs = np.isin(body.parts, [PART_INDEX["thigh_l"], PART_INDEX["shin_l"], PART_INDEX["thigh_r"]])
    assert body.vertices[-1, legs, 2].min() > BED - 0.03
    assert abs(body.vertices[0, regions.buttocks, 2].min() - BED) < 0.03


def test_reach_rests_palms_on_the_table(bodies) -> None:
    body = bodies["reach_table"]
    hands = np.isin(body.parts, [PART_INDEX["hand_l"], PART_INDEX["hand_r"]])
    lowest = body.vertices[:, hands, 2].min(axis=1)
    held = np.abs(lowest - TABLE) < 0.01
    assert held.sum() >= 15 and lowest[0] < TABLE - 0.01


@pytest.mark.parametrize("name", ["sit_down", "lie_back", "walk", "reach_table"])
def test_motion_is_smooth(bodies, name: str) -> None:
    body = bodies[name]
    acceleration = np.linalg.norm(np.diff(body.joints, 2, axis=0), axis=-1) * body.fps**2
    assert acceleration.max() < (80.0 if name == "walk" else 30.0)


def test_generator_is_deterministic_and_parametric() -> None:
    params = synth.MotionParams(seat_height=0.47, heading=1.0, start=(2.0, -1.0), jitter=0.1, seed=3)
    first, second = synth.sit_down(params), synth.sit_down(params)
    assert np.array_equal(first.poses, second.poses) and np.array_equal(first.trans, second.trans)
    body = MannequinBody()
    joints = body.transforms(first.poses, first.trans)[:, :22, :3, 3]
    assert np.allclose(joints[0, 0, :2], (2.0, -1.0), atol=1e-4)
    knee_forward = joints[-1, 4, :2] - joints[-1, 1, :2]
    assert np.dot(knee_forward / np.linalg.norm(knee_forward), (np.cos(1.0), np.sin(1.0))) > 0.9
    other = synth.sit_down(synth.MotionParams(seed=4, jitter=0.1))
    assert len(other.poses) != len(first.poses) or not np.allclose(other.poses, first.poses)


def test_demo_clips_match_the_generator(tmp_path: Path) -> None:
    motion = synth.reach(synth.MotionParams(table_height=TABLE))
    motion.save(tmp_path / "reach.npz")
    committed = np.load(CLIPS / "reach_table.npz")
    assert np.allclose(np.load(tmp_path / "reach.npz")["poses"], committed["poses"], atol=1e-5)
    assert float(committed["mocap_frame_rate"]) == 30.0 and 60 <= len(committed["poses"]) <= 150
