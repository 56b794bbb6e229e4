"""The keyframe network g, BADGE diversity W_d, active weights K_a and the shipped weights."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from paak.classes import NUM_CLASSES
from paak.corpus import recipe_named
from paak.interaction import POSTURE_INDEX
from paak.keyframes import geometric_weights
from paak.keyframes.active import active_weights
from paak.keyframes.diversity import badge_scores, gradient_embeddings
from paak.keyframes.network import ClipFeatures, KeyframeNet, NetworkConfig, load_network, window_starts
from paak.keyframes.train import load_examples, pearson, train_network
from paak.pipeline import prepare_clip, weigh

ROOT = Path(__file__).resolve().parents[1]
SPLIT = ROOT / "paak" / "resources" / "keyframes" / "split.json"
CONFIG = NetworkConfig(vertices=50)


def _features(frames: int, seed: int = 0, vertices: int = 50) -> ClipFeatures:
    rng = np.random.default_rng(seed)
    return ClipFeatures(
        vertices=rng.normal(size=(frames, vertices, 3)).astype(np.float32),
        contact=rng.uniform(size=(frames, vertices)).astype(np.float32),
        labels=rng.integers(0, NUM_CLASSES, size=(frames, vertices)).astype(np.uint8),
    )


@pytest.fixture(scope="module")
def net() -> KeyframeNet:
    torch.manual_seed(0)
    return KeyframeNet(CONFIG).eval()


@pytest.fixture(scope="module")
def lie_back():
    return prepare_clip(ROOT / "paak" / "resources" / "clips" / "lie_back.npz")


@pytest.mark.parametrize("frames", [30, 60, 150])
def test_one_weight_per_frame(net: KeyframeNet, frames: int) -> None:
    with torch.no_grad():
        output = net(_features(frames))
    assert output.shape == (frames,) and torch.isfinite(output).all()


def test_windows_cover_every_frame_and_end_on_the_last() -> None:
    assert window_starts(30, 60, 30) == [0]
    assert window_starts(60, 60, 30) == [0]
    assert window_starts(150, 60, 30) == [0, 30, 60, 90]
    assert window_starts(100, 60, 30) == [0, 30, 40]


def test_padding_does_not_change_a_short_clip(net: KeyframeNet) -> None:
    with torch.no_grad():
        embeddings = net.clip_embeddings(_features(30))
        alone = net.predict_from_embeddings(embeddings)
        garbage = torch.cat((embeddings, 100.0 * torch.rand(30, CONFIG.embedding)))
        mask = torch.cat((torch.ones(30), torch.zeros(30)))
        padded = net.head(garbage[None], mask[None])[0, :30]
    assert torch.allclose(alone, padded, atol=1e-6)


def test_gradient_embedding_is_the_diagonal_of_the_jacobian(net: KeyframeNet) -> None:
    features = _features(75, seed=1)
    K_g = np.random.default_rng(2).uniform(size=75)
    embeddings = net.clip_embeddings(features).detach()

    def losses(e: torch.Tensor) -> torch.Tensor:
        return (net.predict_from_embeddings(e) - torch.as_tensor(K_g, dtype=torch.float32)) ** 2

    jacobian = torch.autograd.functional.jacobian(losses, embeddings, vectorize=True)  # [T, T, embedding]
    expected = jacobian[torch.arange(75), torch.arange(75)].numpy()
    assert np.allclose(gradient_embeddings(net, features, K_g), expected, atol=1e-5)


def test_badge_scores_two_phases_both_score_high() -> None:
    rng = np.random.default_rng(0)
    first, second = np.zeros(8), np.zeros(8)
    first[0], second[1] = 1.0, 0.8
    embeddings = np.concatenate((first + 0.01 * rng.normal(size=(30, 8)), second + 0.01 * rng.normal(size=(30, 8))))
    scores = badge_scores(embeddings)
    assert scores.max() == pytest.approx(1.0) and scores.min() >= 0.0
    assert scores[:30].max() > 0.5 and scores[30:].max() > 0.5  # 1 / (1 + 0.8^2) and 1
    assert np.sort(scores)[-3] < 0.01  # one representative per phase, the repeats add nothing
    assert np.array_equal(scores, badge_scores(embeddings))


def test_lie_back_diversity_finds_sitting_and_lying(lie_back) -> None:
    geometric = geometric_weights(lie_back.interactions.class_labels, lie_back.body.joints[:, 0])
    active = active_weights(lie_back.body, lie_back.interactions, geometric)
    posture = lie_back.interactions.posture
    for phase in ("sitting", "lying"):
        assert active.W_d[posture == POSTURE_INDEX[phase]].max() > 0.3, phase
    assert active.K_a.min() >= 0.0 and active.K_a.max() == pytest.approx(1.0)
    assert active.K_g_hat.shape == active.W_d.shape == active.K_a.shape == (len(posture),)


def test_shipped_weights_reproduce_their_held_out_correlation(tmp_path: Path) -> None:
    check = json.loads(SPLIT.read_text())["check"]
    paths = []
    for name in check["clips"]:
        assert name in json.loads(SPLIT.read_text())["held_out"]
        recipe_named(name).generate().save(tmp_path / f"{name}.npz")
        paths.append(tmp_path / f"{name}.npz")
    net = load_network()
    assert sum(p.numel() for p in net.parameters()) * 4 < 2e6
    assert pearson(net, load_examples(paths)) == pytest.approx(check["pearson"], abs=0.05)


def test_train_network_writes_a_loadable_model(tmp_path: Path) -> None:
    for name in ("sit_down", "walk"):
        shutil.copy(ROOT / "paak" / "resources" / "clips" / f"{name}.npz", tmp_path)
    steps = []
    report = train_network(tmp_path, tmp_path / "model.pt", epochs=1, lr=1e-3, progress=lambda *a: steps.append(a))
    assert report.train_clips + report.held_out_clips == 2 and len(steps) == report.train_clips
    assert load_network(tmp_path / "model.pt").config.vertices == 1000


def test_active_weights_do_not_depend_on_the_threads_torch_has() -> None:
    """The same clip weighs the same on a one-core and a many-core machine (so the same seed places it alike):
    with torch's own thread count the walk's weights differed in the eighth digit."""
    clip = prepare_clip(ROOT / "paak" / "resources" / "validation" / "clips" / "walk_short.npz")
    previous = torch.get_num_threads()
    weights = []
    try:
        for count in (1, 2):
            torch.set_num_threads(count)
            weights.append(weigh(clip, "active").used)
    finally:
        torch.set_num_threads(previous)
    assert np.array_equal(weights[0], weights[1])
