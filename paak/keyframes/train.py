"""Training of the keyframe network g to regress K_g (paper sec. 3.3; design 4.3)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from paak.errors import InputError
from paak.keyframes.geometric import geometric_weights
from paak.keyframes.network import (
    ClipFeatures,
    KeyframeNet,
    NetworkConfig,
    clip_features,
    parameter_names,
    save_network,
    window_starts,
)
from paak.resources import resource

SPLIT = resource("keyframes", "split.json")
EPOCHS = 5
LEARNING_RATE = 1e-3


class TorchKeyframeNet(nn.Module):
    """``paak.keyframes.network.KeyframeNet``'s layers in torch, to train them (and to check the numpy network)."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        self.fc1 = nn.Linear(config.inputs, config.vertex_features)
        self.fc2 = nn.Linear(config.vertices * config.vertex_features, config.embedding)
        self.fc3 = nn.Linear(config.window * config.embedding, config.hidden)
        self.fc4 = nn.Linear(config.hidden, config.window)

    @classmethod
    def of(cls, net: KeyframeNet) -> TorchKeyframeNet:
        """The torch layers holding a numpy network's weights."""
        module = cls(net.config)
        module.load_state_dict({name: torch.from_numpy(value) for name, value in net.parameters.items()})
        return module

    def numpy(self) -> KeyframeNet:
        """The numpy network with these weights."""
        state = self.state_dict()
        return KeyframeNet(self.config, {name: state[name].detach().numpy().copy() for name in parameter_names()})

    def embed(self, inputs: torch.Tensor) -> torch.Tensor:
        """Per-frame embeddings e [n, embedding] of inputs [n, M, features]."""
        per_vertex = torch.relu(self.fc1(inputs))
        return torch.relu(self.fc2(per_vertex.flatten(start_dim=1)))

    def head(self, windows: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Weights [W, window] of embedding windows [W, window, embedding]; masked frames are zeroed first."""
        hidden = torch.relu(self.fc3((windows * mask[..., None]).flatten(start_dim=1)))
        return self.fc4(hidden)

    def predict_from_embeddings(self, embeddings: torch.Tensor) -> torch.Tensor:
        """Weights [T]: the head over overlapping windows, averaged where they overlap."""
        window = self.config.window
        starts = window_starts(len(embeddings), window, self.config.stride)
        padded, masks = [], []
        for start in starts:
            chunk = embeddings[start : start + window]
            padded.append(nn.functional.pad(chunk, (0, 0, 0, window - len(chunk))))
            masks.append((torch.arange(window) < len(chunk)).to(embeddings.dtype))
        outputs = self.head(torch.stack(padded), torch.stack(masks))
        total = torch.zeros(len(embeddings), dtype=embeddings.dtype)
        counts = torch.zeros(len(embeddings), dtype=embeddings.dtype)
        for start, output in zip(starts, outputs, strict=True):
            count = min(window, len(embeddings) - start)
            total = total.index_add(0, torch.arange(start, start + count), output[:count])
            counts[start : start + count] += 1.0
        return total / counts

    def clip_embeddings(self, features: ClipFeatures) -> torch.Tensor:
        """Embeddings [T, embedding] of a whole clip, a window of frames at a time."""
        step = self.config.window
        return torch.cat([self.embed(torch.from_numpy(features.frame_inputs(s, s + step)))
                          for s in range(0, len(features), step)])

    def forward(self, features: ClipFeatures) -> torch.Tensor:
        """K_g_hat [T] of one clip."""
        return self.predict_from_embeddings(self.clip_embeddings(features))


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


def clip_loss(net: TorchKeyframeNet, example: Example) -> torch.Tensor:
    """Mean squared error of g against K_g over the clip's frames."""
    return torch.mean((net(example.features) - torch.as_tensor(example.K_g, dtype=torch.float32)) ** 2)


def mean_loss(net: TorchKeyframeNet, examples: list[Example]) -> float:
    """The loss averaged over clips."""
    if not examples:
        return float("nan")
    with torch.no_grad():
        return float(np.mean([clip_loss(net, example).item() for example in examples]))


def pearson(net: KeyframeNet, examples: list[Example]) -> float:
    """Pearson correlation between g's output and K_g over all frames of the clips."""
    if not examples:
        return float("nan")
    predicted = np.concatenate([net(example.features) for example in examples])
    target = np.concatenate([example.K_g for example in examples])
    return float(np.corrcoef(predicted, target)[0, 1])


def fit(
    net: TorchKeyframeNet,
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
    """Train g on every *.npz clip in ``corpus_dir`` and write the weights to ``out_path`` (an ``.npz``)."""
    started = time.perf_counter()
    paths = sorted(Path(corpus_dir).glob("*.npz"))
    if not paths:
        raise InputError(corpus_dir, "no .npz clips in the corpus directory")
    torch.manual_seed(seed)
    examples = load_examples(paths, loading)
    held = held_out_names([example.name for example in examples], seed=seed)
    train = [example for example in examples if example.name not in held]
    held_out = [example for example in examples if example.name in held]
    net = TorchKeyframeNet(NetworkConfig(vertices=examples[0].features.vertices.shape[1]))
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
        held_out_pearson=pearson(net.numpy(), held_out),
        seconds=time.perf_counter() - started,
    )
    save_network(net.config, net.numpy().parameters, out_path, {"report": report.as_dict(), "held_out": sorted(held)})
    return report
