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
from paak.errors import InputError
from paak.interaction import POSTURE_INDEX
from paak.keyframes import geometric_weights
from paak.keyframes.active import active_weights
from paak.keyframes.diversity import badge_scores, gradient_embeddings
from paak.keyframes.network import ClipFeatures, KeyframeNet, NetworkConfig, load_network, window_starts
from paak.keyframes.train import TorchKeyframeNet, load_examples, pearson, train_network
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
def torch_net() -> TorchKeyframeNet:
    torch.manual_seed(0)
    return TorchKeyframeNet(CONFIG).eval()


@pytest.fixture(scope="module")
def net(torch_net: TorchKeyframeNet) -> KeyframeNet:
    return torch_net.numpy()


@pytest.fixture(scope="module")
def lie_back():
    return prepare_clip(ROOT / "paak" / "resources" / "clips" / "lie_back.npz")


@pytest.mark.parametrize("frames", [30, 60, 150])
def test_one_weight_per_frame(net: KeyframeNet, frames: int) -> None:
    output = net(_features(frames))
    assert output.shape == (frames,) and np.isfinite(output).all()


def test_windows_cover_every_frame_and_end_on_the_last() -> None:
    assert window_starts(30, 60, 30) == [0]
    assert window_starts(60, 60, 30) == [0]
    assert window_starts(150, 60, 30) == [0, 30, 60, 90]
    assert window_starts(100, 60, 30) == [0, 30, 40]


def test_padding_does_not_change_a_short_clip(net: KeyframeNet) -> None:
    embeddings = net.clip_embeddings(_features(30))
    alone = net.predict_from_embeddings(embeddings)
    garbage = np.concatenate((embeddings, 100.0 * np.random.default_rng(0).random((30, CONFIG.embedding))))
    mask = np.concatenate((np.ones(30), np.zeros(30))).astype(np.float32)
    padded = net.head(garbage[None].astype(np.float32), mask[None])[0, :30]
    assert np.allclose(alone, padded, atol=1e-6)


def _close(ours: np.ndarray, torchs: np.ndarray) -> bool:
    """Equal to 1e-6 of the larger's scale (both float32: they add in another order)."""
    return bool(np.abs(ours - torchs).max() <= 1e-6 * max(1.0, np.abs(torchs).max()))


@pytest.mark.parametrize("frames", [40, 75, 151])
def test_the_numpy_network_and_its_badge_embeddings_are_torchs(torch_net: TorchKeyframeNet, frames: int) -> None:
    """g and the BADGE gradient embeddings d l_t / d e[t] in numpy (closed form) equal torch's output and its
    autograd Jacobian's diagonal, on one window, overlapping windows and a padded last one."""
    features = _features(frames, seed=frames)
    K_g = np.random.default_rng(2).uniform(size=frames)
    net = torch_net.numpy()
    with torch.no_grad():
        embeddings = torch_net.clip_embeddings(features)
        output = torch_net(features).numpy()

    def losses(e: torch.Tensor) -> torch.Tensor:
        return (torch_net.predict_from_embeddings(e) - torch.as_tensor(K_g, dtype=torch.float32)) ** 2

    jacobian = torch.autograd.functional.jacobian(losses, embeddings, vectorize=True)  # [T, T, embedding]
    expected = jacobian[torch.arange(frames), torch.arange(frames)].numpy()
    assert _close(net.clip_embeddings(features), embeddings.numpy())
    assert _close(net(features), output)
    ours = gradient_embeddings(net, features, K_g)
    assert _close(ours, expected) and np.abs(expected).max() > 0.01


def test_the_shipped_network_in_numpy_is_torchs(lie_back) -> None:
    """The shipped weights give torch's K_g_hat and BADGE embeddings on a demo clip, without torch."""
    from paak.keyframes.network import clip_features

    net = load_network()
    features = clip_features(lie_back.body, lie_back.interactions)
    module = TorchKeyframeNet.of(net)
    with torch.no_grad():
        expected = module(features).numpy()
    assert _close(net(features), expected)
    K_g = geometric_weights(lie_back.interactions.class_labels, lie_back.body.joints[:, 0]).K_g
    embeddings = module.clip_embeddings(features).detach()

    def losses(e: torch.Tensor) -> torch.Tensor:
        return (module.predict_from_embeddings(e) - torch.as_tensor(K_g, dtype=torch.float32)) ** 2

    jacobian = torch.autograd.functional.jacobian(losses, embeddings, vectorize=True)
    frames = len(features)
    assert _close(gradient_embeddings(net, features, K_g), jacobian[torch.arange(frames), torch.arange(frames)].numpy())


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
    assert sum(p.size for p in net.parameters.values()) * 4 < 2e6
    assert pearson(net, load_examples(paths)) == pytest.approx(check["pearson"], abs=0.05)


def test_train_network_writes_a_loadable_model(tmp_path: Path) -> None:
    for name in ("sit_down", "walk"):
        shutil.copy(ROOT / "paak" / "resources" / "clips" / f"{name}.npz", tmp_path)
    steps = []
    report = train_network(tmp_path, tmp_path / "model.npz", epochs=1, lr=1e-3, progress=lambda *a: steps.append(a))
    assert report.train_clips + report.held_out_clips == 2 and len(steps) == report.train_clips
    assert load_network(tmp_path / "model.npz").config.vertices == 1000


def test_a_file_that_is_not_a_network_is_one_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "model.npz"
    np.savez(bad, weights=np.zeros(3))
    with pytest.raises(InputError, match="not a keyframe network file"):
        load_network(bad)


def test_active_weights_do_not_depend_on_the_threads_blas_has() -> None:
    """The same clip weighs the same on a one-core and a many-core machine (so the same seed places it alike):
    with torch's own thread count the walk's weights differed in the eighth digit; numpy's matrix products run
    on BLAS's threads."""
    from threadpoolctl import threadpool_limits

    clip = prepare_clip(ROOT / "paak" / "resources" / "validation" / "clips" / "walk_short.npz")
    weights = []
    for count in (1, 2):
        with threadpool_limits(count):
            weights.append(weigh(clip, "active").used)
    assert np.array_equal(weights[0], weights[1])
