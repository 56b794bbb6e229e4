"""Training of the keyframe network g to regress K_g (paper sec. 3.3; design 4.3)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from paak.errors import InputError
from paak.keyframes.geometric import geometric_weights
from paak.keyframes.network import ClipFeatures, KeyframeNet, NetworkConfig, clip_features, save_network
from paak.resources import resource

SPLIT = resource("keyframes", "split.json")
EPOCHS = 5
LEARNING_RATE = 1e-3


@dataclass(frozen=True)
class Example:
    """One clip's cached network input and target."""

    name: str
    features: ClipFeatures
    K_g: np.ndarray


@dataclass(frozen=True)
class TrainingReport:
    """What a training run did and how well the network fits, before and after."""

    epochs: int
    lr: float
    train_clips: int
    held_out_clips: int
    train_loss_before: float
    train_loss_after: float
    held_out_loss_before: float
    held_out_loss_after: float
    held_out_pearson: float
    seconds: float

    def as_dict(self) -> dict:
        return asdict(self)


def load_examples(paths: list[Path], progress: Callable[[int, int, str], None] | None = None) -> list[Example]:
    """Features and K_g of every clip file (prepare_clip + geometric_weights), computed once."""
    from paak.pipeline import prepare_clip

    examples = []
    for index, path in enumerate(paths):
        prepared = prepare_clip(path)
        K_g = geometric_weights(prepared.interactions.class_labels, prepared.body.joints[:, 0]).K_g
        examples.append(Example(path.stem, clip_features(prepared.body, prepared.interactions), K_g))
        if progress is not None:
            progress(index + 1, len(paths), path.stem)
    return examples


def held_out_names(names: list[str], split_path: Path = SPLIT, seed: int = 0) -> set[str]:
    """The shipped split's held-out clips when the corpus is the generated one, else a seeded 20 %."""
    if split_path.exists():
        listed = set(json.loads(split_path.read_text())["held_out"])
        if listed & set(names):
            return listed & set(names)
    if len(names) < 2:
        return set()
    rng = np.random.default_rng(seed)
    return set(rng.choice(sorted(names), size=max(1, len(names) // 5), replace=False).tolist())


def clip_loss(net: KeyframeNet, example: Example) -> torch.Tensor:
    """Mean squared error of g against K_g over the clip's frames."""
    return torch.mean((net(example.features) - torch.as_tensor(example.K_g, dtype=torch.float32)) ** 2)


def mean_loss(net: KeyframeNet, examples: list[Example]) -> float:
    """The loss averaged over clips."""
    if not examples:
        return float("nan")
    with torch.no_grad():
        return float(np.mean([clip_loss(net, example).item() for example in examples]))


def pearson(net: KeyframeNet, examples: list[Example]) -> float:
    """Pearson correlation between g's output and K_g over all frames of the clips."""
    if not examples:
        return float("nan")
    with torch.no_grad():
        predicted = np.concatenate([net(example.features).numpy() for example in examples])
    target = np.concatenate([example.K_g for example in examples])
    return float(np.corrcoef(predicted, target)[0, 1])


def fit(
    net: KeyframeNet,
    train: list[Example],
    epochs: int,
    lr: float,
    seed: int = 0,
    progress: Callable[[int, int, float], None] | None = None,
) -> None:
    """Adam with batch size 1 (one clip a step, all its windows), clips shuffled every epoch."""
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    total, step = epochs * len(train), 0
    for _ in range(epochs):
        for index in rng.permutation(len(train)):
            optimiser.zero_grad()
            loss = clip_loss(net, train[index])
            loss.backward()
            optimiser.step()
            step += 1
            if progress is not None:
                progress(step, total, loss.item())


def train_network(
    corpus_dir: str | Path,
    out_path: str | Path,
    epochs: int = EPOCHS,
    lr: float = LEARNING_RATE,
    progress: Callable[[int, int, float], None] | None = None,
    seed: int = 0,
    loading: Callable[[int, int, str], None] | None = None,
) -> TrainingReport:
    """Train g on every *.npz clip in ``corpus_dir`` and write the weights to ``out_path``."""
    started = time.perf_counter()
    paths = sorted(Path(corpus_dir).glob("*.npz"))
    if not paths:
        raise InputError(corpus_dir, "no .npz clips in the corpus directory")
    torch.manual_seed(seed)
    examples = load_examples(paths, loading)
    held = held_out_names([example.name for example in examples], seed=seed)
    train = [example for example in examples if example.name not in held]
    held_out = [example for example in examples if example.name in held]
    net = KeyframeNet(NetworkConfig(vertices=examples[0].features.vertices.shape[1]))
    before = mean_loss(net, train), mean_loss(net, held_out)
    net.train()
    fit(net, train, epochs, lr, seed, progress)
    net.eval()
    report = TrainingReport(
        epochs=epochs,
        lr=lr,
        train_clips=len(train),
        held_out_clips=len(held_out),
        train_loss_before=before[0],
        train_loss_after=mean_loss(net, train),
        held_out_loss_before=before[1],
        held_out_loss_after=mean_loss(net, held_out),
        held_out_pearson=pearson(net, held_out),
        seconds=time.perf_counter() - started,
    )
    save_network(net, out_path, {"report": report.as_dict(), "held_out": sorted(held)})
    return report
