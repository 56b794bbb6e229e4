"""The interaction estimate (design 4.1) on clear poses of the demo clips."""

import dataclasses

import numpy as np
import pytest

from paak.body.parts import PART_NAMES
from paak.classes import CLASS_INDEX, FLOOR, VOID
from paak.interaction import LIE_DISTRIBUTION, POSTURE_INDEX, SEAT_DISTRIBUTION, estimate_interactions
from paak.pipeline import RESOURCES, prepare_clip


@pytest.fixture(scope="module")
def clips():
    return {name: prepare_clip(RESOURCES / "clips" / f"{name}.npz")
            for name in ("sit_down", "lie_back", "walk", "reach_table")}


def part_mask(prepared, *prefixes):
    parts = prepared.body.parts[prepared.body.sample]
    return np.isin(parts, [i for i, name in enumerate(PART_NAMES) if name.startswith(prefixes)])


def contacts(prepared, frame):
    return prepared.interactions.contact[frame] > 0.5


def test_standing_puts_the_soles_on_the_floor(clips):
    prepared = clips["sit_down"]
    assert prepared.interactions.posture[0] == POSTURE_INDEX["standing"]
    touching = contacts(prepared, 0)
    assert touching.any() and not (touching & ~part_mask(prepared, "foot")).any()
    assert (prepared.interactions.class_labels[0][touching] == FLOOR).all()
    soles = prepared.body.sampled_vertices[0][touching]
    assert soles[:, 2].max() - prepared.interactions.floor_height < 0.04


def test_sitting_puts_buttocks_and_backs_of_thighs_on_a_seat(clips):
    prepared = clips["sit_down"]
    last = len(prepared.body.vertices) - 1
    assert prepared.interactions.posture[last] == POSTURE_INDEX["sitting"]
    seat = contacts(prepared, last) & part_mask(prepared, "pelvis", "thigh")
    assert seat.sum() >= 15
    # From the buttocks (at or behind the hips) along the backs of the thighs (towards the knees).
    joints = prepared.body.joints[last]
    hips, knees = joints[[1, 2]].mean(axis=0), joints[[4, 5]].mean(axis=0)
    along = (prepared.body.sampled_vertices[last][seat] - hips) @ (knees - hips) / np.linalg.norm(knees - hips)
    assert along.min() < 0.0 and along.max() > 0.2
    labels = prepared.interactions.class_labels[last][seat]
    assert np.isin(labels, [CLASS_INDEX[c] for c in SEAT_DISTRIBUTION]).all()
    distribution = prepared.interactions.class_probs[last][seat][0]
    assert distribution[CLASS_INDEX["sofa"]] > 0 and distribution[CLASS_INDEX["chair"]] > 0
    # The contact is on the underside: below the pelvis joint, near the lowest seated vertex.
    heights = prepared.body.sampled_vertices[last][seat][:, 2]
    assert heights.max() < prepared.body.joints[last, 0, 2]


def test_lying_on_the_back_puts_back_buttocks_and_legs_on_a_bed(clips):
    prepared = clips["lie_back"]
    last = len(prepared.body.vertices) - 1
    assert prepared.interactions.posture[last] == POSTURE_INDEX["lying"]
    touching = contacts(prepared, last)
    for part in ("torso", "pelvis", "thigh", "shin"):
        assert (touching & part_mask(prepared, part)).sum() >= 3, part
    labels = prepared.interactions.class_labels[last][touching]
    assert np.isin(labels, [CLASS_INDEX[c] for c in LIE_DISTRIBUTION]).all()
    assert (labels == CLASS_INDEX["bed"]).all()
    assert not (touching & part_mask(prepared, "foot", "hand")).any()  # heels and hands off the bed here


def test_palms_resting_forward_at_table_height_touch_a_table(clips):
    prepared = clips["reach_table"]
    reaching = np.nonzero(prepared.interactions.posture == POSTURE_INDEX["reaching"])[0]
    assert len(reaching) >= 10
    frame = reaching[len(reaching) // 2]
    palms = contacts(prepared, frame) & part_mask(prepared, "hand")
    assert (palms & part_mask(prepared, "hand_l")).sum() >= 3 and (palms & part_mask(prepared, "hand_r")).sum() >= 3
    assert (prepared.interactions.class_labels[frame][palms] == CLASS_INDEX["table"]).all()
    assert not (contacts(prepared, 0) & part_mask(prepared, "hand")).any()  # arms down: no table


def test_walking_frames_are_walking_with_one_foot_down(clips):
    prepared = clips["walk"]
    walking = prepared.interactions.posture == POSTURE_INDEX["walking"]
    assert walking.mean() > 0.6
    left = (prepared.interactions.contact > 0.5)[:, part_mask(prepared, "foot_l")].any(axis=1)
    right = (prepared.interactions.contact > 0.5)[:, part_mask(prepared, "foot_r")].any(axis=1)
    assert (left | right)[walking].mean() > 0.95  # walking always has a foot on the floor
    assert (left ^ right)[walking].mean() > 0.3  # and often only one


def test_airborne_frames_have_no_contact(clips):
    prepared = clips["walk"]
    body = prepared.body
    lift = np.zeros(len(body.vertices), np.float32)
    lift[30:40] = 0.3
    jumping = dataclasses.replace(body, vertices=body.vertices + lift[:, None, None] * [0, 0, 1],
                                  joints=body.joints + lift[:, None, None] * [0, 0, 1])
    interactions = estimate_interactions(jumping)
    assert (interactions.posture[31:39] == POSTURE_INDEX["airborne"]).all()
    assert (interactions.contact[31:39] == 0).all()
    assert (interactions.class_labels[31:39] == VOID).all()
    assert (interactions.contact[5] > 0.5).any()


def test_estimate_is_deterministic_and_shaped(clips):
    prepared = clips["sit_down"]
    again = estimate_interactions(prepared.body)
    np.testing.assert_array_equal(again.contact, prepared.interactions.contact)
    frames, samples = prepared.body.sampled_vertices.shape[:2]
    assert again.class_probs.shape == (frames, samples, 41)
    sums = again.class_probs.sum(axis=-1)
    np.testing.assert_allclose(sums[again.contact > 0], 1.0, rtol=1e-5)
