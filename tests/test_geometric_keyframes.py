"""K_g of design 4.2 checked against the formula on hand-made inputs."""

import json

import numpy as np
import pytest

from paak.classes import CLASS_INDEX, FLOOR, VOID
from paak.errors import InputError
from paak.keyframes import dominant_class, geometric_weights
from paak.keyframes.weights import read_keyframes

SOFA, CHAIR, TABLE = CLASS_INDEX["sofa"], CLASS_INDEX["chair"], CLASS_INDEX["table"]


def test_dominant_class_ignores_void_and_floor():
    labels = np.array([[FLOOR] * 8 + [VOID] * 8, [SOFA, SOFA, TABLE] + [FLOOR] * 13])
    assert dominant_class(labels) == SOFA


def test_dominant_class_of_floor_only_clip_is_void():
    assert dominant_class(np.full((3, 5), FLOOR)) == VOID


def test_k_g_matches_the_formula():
    labels = np.array([
        [SOFA, SOFA, SOFA, FLOOR],
        [SOFA, CHAIR, FLOOR, FLOOR],
        [CHAIR, VOID, VOID, VOID],
        [SOFA, SOFA, VOID, VOID],
    ])
    pelvis = np.array([[0, 0, 1], [0.3, 0.4, 1], [0.3, 0.4, 1], [0.3, 0.4, 0.9]], float)
    weights = geometric_weights(labels, pelvis)
    assert weights.dominant_class == SOFA
    np.testing.assert_array_equal(weights.W_s, [3, 1, 0, 2])
    np.testing.assert_allclose(weights.W_m, [0.5, 0.0, 0.1, 0.1])  # last frame repeats the one before
    expected = 1.0 * np.array([3, 1, 0, 2]) / 3 + 0.2 * np.array([0.5, 0, 0.1, 0.1]) / 0.5
    np.testing.assert_allclose(weights.K_g, expected)


def test_k_g_lambdas_are_applied():
    labels = np.array([[SOFA], [VOID]])
    pelvis = np.array([[0, 0, 0], [1, 0, 0]], float)
    weights = geometric_weights(labels, pelvis, lambda_s=2.0, lambda_m=0.5)
    np.testing.assert_allclose(weights.K_g, [2.0 + 0.5, 0.5])


def test_a_term_whose_max_is_zero_contributes_zero():
    static = np.zeros((3, 3))
    weights = geometric_weights(np.full((3, 2), FLOOR), static)
    np.testing.assert_array_equal(weights.K_g, [0, 0, 0])
    moving = geometric_weights(np.full((2, 2), FLOOR), np.array([[0, 0, 0], [0, 2, 0]], float))
    np.testing.assert_allclose(moving.K_g, [0.2, 0.2])


def test_single_frame_clip_has_zero_motion():
    weights = geometric_weights(np.array([[SOFA, SOFA]]), np.zeros((1, 3)))
    np.testing.assert_allclose(weights.K_g, [1.0])


def test_keyframes_file_weights_and_pins(tmp_path):
    base = np.array([0.5, 0.5, 0.5])
    full = tmp_path / "full.json"
    full.write_text(json.dumps({"weights": [1, 0, 2]}))
    np.testing.assert_array_equal(read_keyframes(full, base), [1, 0, 2])
    pins = tmp_path / "pins.json"
    pins.write_text(json.dumps({"pins": {"2": 3.0}}))
    np.testing.assert_array_equal(read_keyframes(pins, base), [0.5, 0.5, 3.0])


@pytest.mark.parametrize("content, problem", [
    ("not json", "not a readable JSON"),
    ('{"weights": [1, 2]}', "list of 3 numbers"),
    ('{"pins": {"7": 1}}', "outside the clip"),
    ('{"pins": {"x": 1}}', "not a frame number"),
    ('{"weights": [0, 0, 0]}', "sum to zero"),
    ('{"weights": [1, -1, 0]}', "not negative"),
    ('{"other": 1}', "expected an object"),
])
def test_bad_keyframes_files_are_rejected_naming_the_file(tmp_path, content, problem):
    path = tmp_path / "k.json"
    path.write_text(content)
    with pytest.raises(InputError, match=problem) as error:
        read_keyframes(path, np.ones(3))
    assert str(path) in str(error.value)
