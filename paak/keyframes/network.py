"""The keyframe network g (paper eq. 6, fig. 3): per-frame body features -> one weight per frame."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from paak.body import BodySequence
from paak.classes import NUM_CLASSES
from paak.errors import InputError
from paak.interaction import Interactions
from paak.joints import JOINT
from paak.resources import resource

DEFAULT_MODEL = resource("keyframes", "keyframe_net.pt")


@dataclass(frozen=True)
class NetworkConfig:
    """Layer sizes; ``vertices`` is the downsampled body's vertex count the network was built for."""

    vertices: int = 1000
    vertex_features: int = 8
    embedding: int = 32
    hidden: int = 64
    window: int = 60
    stride: int = 30

    @property
    def inputs(self) -> int:
        """Per-vertex input features: position (3), contact probability (1), class one-hot."""
        return 4 + NUM_CLASSES


@dataclass(frozen=True)
class ClipFeatures:
    """A clip's network input in compact form; ``frame_inputs`` expands frames to the input tensor."""

    vertices: np.ndarray  # [T, M, 3] float32, metres, first pelvis at the origin, first frame facing +x
    contact: np.ndarray  # [T, M] float32
    labels: np.ndarray  # [T, M] uint8 class index (void where no contact)

    def __len__(self) -> int:
        return len(self.vertices)

    def frame_inputs(self, start: int = 0, stop: int | None = None) -> torch.Tensor:
        """Input tensor [n, M, 4 + NUM_CLASSES] of frames ``start:stop``."""
        frames = slice(start, stop)
        one_hot = nn.functional.one_hot(torch.from_numpy(self.labels[frames].astype(np.int64)), NUM_CLASSES)
        return torch.cat(
            (
                torch.from_numpy(self.vertices[frames]),
                torch.from_numpy(self.contact[frames])[..., None],
                one_hot.float(),
            ),
            dim=-1,
        )


def heading_frame(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origin (the first pelvis) and the z rotation [3, 3] that turns the first frame to face +x."""
    left = joints[0, JOINT["left_hip"]] - joints[0, JOINT["right_hip"]]
    forward = np.cross(left, [0.0, 0.0, 1.0])
    angle = np.arctan2(forward[1], forward[0])
    c, s = np.cos(-angle), np.sin(-angle)
    return joints[0, JOINT["pelvis"]], np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def clip_features(body: BodySequence, interactions: Interactions) -> ClipFeatures:
    """The network input of a posed clip and its interaction estimate."""
    origin, rotation = heading_frame(body.joints)
    vertices = (body.sampled_vertices - origin) @ rotation.T
    return ClipFeatures(
        vertices=vertices.astype(np.float32),
        contact=interactions.contact.astype(np.float32),
        labels=interactions.class_labels.astype(np.uint8),
    )


def window_starts(frames: int, window: int, stride: int) -> list[int]:
    """First frames of the overlapping windows covering a clip; the last one ends on the last frame."""
    if frames <= window:
        return [0]
    starts = list(range(0, frames - window + 1, stride))
    if starts[-1] != frames - window:
        starts.append(frames - window)
    return starts


class KeyframeNet(nn.Module):
    """FC1 per vertex, FC2 over a frame's vertices (embedding e[t]), FC3 and FC4 over a 60-frame window."""

    def __init__(self, config: NetworkConfig = NetworkConfig()) -> None:
        super().__init__()
        self.config = config
        self.fc1 = nn.Linear(config.inputs, config.vertex_features)
        self.fc2 = nn.Linear(config.vertices * config.vertex_features, config.embedding)
        self.fc3 = nn.Linear(config.window * config.embedding, config.hidden)
        self.fc4 = nn.Linear(config.hidden, config.window)

    def embed(self, inputs: torch.Tensor) -> torch.Tensor:
        """Per-frame embeddings e [n, embedding] of inputs [n, M, features]."""
        per_vertex = torch.relu(self.fc1(inputs))
        return torch.relu(self.fc2(per_vertex.flatten(start_dim=1)))

    def head(self, windows: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Weights [W, window] of embedding windows [W, window, embedding]; masked frames are zeroed first."""
        hidden = torch.relu(self.fc3((windows * mask[..., None]).flatten(start_dim=1)))
        return self.fc4(hidden)

    def windows(self, embeddings: torch.Tensor) -> Iterator[tuple[int, int, torch.Tensor, torch.Tensor]]:
        """(start, frames, padded window [window, embedding], mask [window]) over a clip's embeddings."""
        window = self.config.window
        for start in window_starts(len(embeddings), window, self.config.stride):
            chunk = embeddings[start : start + window]
            count = len(chunk)
            padded = nn.functional.pad(chunk, (0, 0, 0, window - count))
            mask = torch.zeros(window, dtype=embeddings.dtype)
            mask[:count] = 1.0
            yield start, count, padded, mask

    def predict_from_embeddings(self, embeddings: torch.Tensor) -> torch.Tensor:
        """Weights [T]: the head over overlapping windows, averaged where they overlap."""
        total = torch.zeros(len(embeddings), dtype=embeddings.dtype)
        counts = torch.zeros(len(embeddings), dtype=embeddings.dtype)
        starts, sizes, padded, masks = zip(*self.windows(embeddings), strict=True)
        outputs = self.head(torch.stack(padded), torch.stack(masks))
        for start, count, output in zip(starts, sizes, outputs, strict=True):
            total = total.index_add(0, torch.arange(start, start + count), output[:count])
            counts[start : start + count] += 1.0
        return total / counts

    def clip_embeddings(self, features: ClipFeatures) -> torch.Tensor:
        """Embeddings [T, embedding] of a whole clip, built a window of frames at a time to bound memory."""
        if features.vertices.shape[1] != self.config.vertices:
            raise InputError(
                None,
                f"the keyframe network expects {self.config.vertices} sampled vertices, "
                f"the clip has {features.vertices.shape[1]}",
            )
        step = self.config.window
        return torch.cat([self.embed(features.frame_inputs(s, s + step)) for s in range(0, len(features), step)])

    def forward(self, features: ClipFeatures) -> torch.Tensor:
        """K_g_hat [T] of one clip."""
        return self.predict_from_embeddings(self.clip_embeddings(features))


def save_network(net: KeyframeNet, path: str | Path, meta: dict) -> None:
    """Write the configuration, weights and training metadata to ``path``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    state = {"config": asdict(net.config), "state_dict": net.state_dict(), "meta": meta}
    torch.save(state, path)


def load_network(path: str | Path | None = None) -> KeyframeNet:
    """The network stored at ``path``; by default the shipped weights (loaded once)."""
    return _load(str(Path(path) if path is not None else DEFAULT_MODEL))


@functools.lru_cache(maxsize=4)
def _load(path: str) -> KeyframeNet:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        net = KeyframeNet(NetworkConfig(**state["config"]))
        net.load_state_dict(state["state_dict"])
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, RuntimeError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"not a keyframe network file ({error})") from None
    net.eval()
    net.requires_grad_(False)
    return net

