"""The keyframe network g (paper eq. 6, fig. 3): per-frame body features -> one weight per frame, in numpy.

Inference and the BADGE gradients run here on the shipped weights (a plain ``.npz``) without torch, which a
placement never imports; ``paak.keyframes.train`` trains the same layers in torch and writes them in this format.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from paak.body import BodySequence
from paak.classes import NUM_CLASSES
from paak.errors import InputError
from paak.interaction import Interactions
from paak.io.atomic import atomic_path
from paak.joints import JOINT
from paak.resources import resource

DEFAULT_MODEL = resource("keyframes", "keyframe_net.npz")
LAYERS = ("fc1", "fc2", "fc3", "fc4")


def parameter_names() -> list[str]:
    """``fc1.weight``, ``fc1.bias``, ...: torch's ``state_dict`` names of the layers."""
    return [f"{layer}.{kind}" for layer in LAYERS for kind in ("weight", "bias")]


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

    def shapes(self) -> dict[str, tuple[int, int]]:
        """(outputs, inputs) of each linear layer."""
        return {"fc1": (self.vertex_features, self.inputs),
                "fc2": (self.embedding, self.vertices * self.vertex_features),
                "fc3": (self.hidden, self.window * self.embedding),
                "fc4": (self.window, self.hidden)}


@dataclass(frozen=True)
class ClipFeatures:
    """A clip's network input in compact form; ``frame_inputs`` expands frames to the input array."""

    vertices: np.ndarray  # [T, M, 3] float32, metres, first pelvis at the origin, first frame facing +x
    contact: np.ndarray  # [T, M] float32
    labels: np.ndarray  # [T, M] uint8 class index (void where no contact)

    def __len__(self) -> int:
        return len(self.vertices)

    def frame_inputs(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Input [n, M, 4 + NUM_CLASSES] float32 of frames ``start:stop``."""
        frames = slice(start, stop)
        one_hot = np.eye(NUM_CLASSES, dtype=np.float32)[self.labels[frames]]
        return np.concatenate((self.vertices[frames], self.contact[frames][..., None], one_hot), axis=-1)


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


def _relu(values: np.ndarray) -> np.ndarray:
    return np.maximum(values, np.float32(0.0))


class KeyframeNet:
    """FC1 per vertex, FC2 over a frame's vertices (embedding e[t]), FC3 and FC4 over a 60-frame window.

    ``parameters`` maps ``fc1.weight`` [out, in], ``fc1.bias`` [out], ... to float32 arrays (torch's ``Linear``
    layout: y = x W^T + b), computed in float32 as torch does."""

    def __init__(self, config: NetworkConfig, parameters: dict[str, np.ndarray]) -> None:
        self.config = config
        self.parameters = {name: np.ascontiguousarray(value, np.float32) for name, value in parameters.items()}
        for layer, shape in config.shapes().items():
            if self.parameters[f"{layer}.weight"].shape != shape or self.parameters[f"{layer}.bias"].shape != shape[:1]:
                raise ValueError(f"{layer} has the wrong shape for {config}")

    def _linear(self, layer: str, inputs: np.ndarray) -> np.ndarray:
        # einsum, not @: BLAS's product adds in another order on another count of threads, and weights that
        # differ in the eighth digit are enough to change where the search ends (the same seed must give the
        # same placement on every machine).
        return np.einsum("...i,oi->...o", inputs, self.parameters[f"{layer}.weight"]) + self.parameters[f"{layer}.bias"]

    def embed(self, inputs: np.ndarray) -> np.ndarray:
        """Per-frame embeddings e [n, embedding] of inputs [n, M, features]."""
        per_vertex = _relu(self._linear("fc1", inputs))
        return _relu(self._linear("fc2", per_vertex.reshape(len(inputs), -1)))

    def hidden(self, windows: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """FC3's output before its ReLU [W, hidden] for embedding windows [W, window, embedding], masked."""
        return self._linear("fc3", (windows * mask[..., None]).reshape(len(windows), -1))

    def head(self, windows: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Weights [W, window] of embedding windows [W, window, embedding]; masked frames are zeroed first."""
        return self._linear("fc4", _relu(self.hidden(windows, mask)))

    def windows(self, embeddings: np.ndarray) -> Iterator[tuple[int, int, np.ndarray, np.ndarray]]:
        """(start, frames, padded window [window, embedding], mask [window]) over a clip's embeddings."""
        window = self.config.window
        for start in window_starts(len(embeddings), window, self.config.stride):
            chunk = embeddings[start : start + window]
            count = len(chunk)
            padded = np.pad(chunk, ((0, window - count), (0, 0)))
            mask = np.zeros(window, embeddings.dtype)
            mask[:count] = 1.0
            yield start, count, padded, mask

    def predict_from_embeddings(self, embeddings: np.ndarray) -> np.ndarray:
        """Weights [T]: the head over overlapping windows, averaged where they overlap."""
        total = np.zeros(len(embeddings), embeddings.dtype)
        counts = np.zeros(len(embeddings), embeddings.dtype)
        starts, sizes, padded, masks = zip(*self.windows(embeddings), strict=True)
        outputs = self.head(np.stack(padded), np.stack(masks))
        for start, count, output in zip(starts, sizes, outputs, strict=True):
            total[start : start + count] += output[:count]
            counts[start : start + count] += 1.0
        return total / counts

    def diagonal_slopes(self, padded: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """d out[j] / d e[j] [window, embedding] of one window: each output frame's derivative by its own
        frame's embedding. out = W4 relu(W3 (mask e) + b3) + b4 is linear in e but for the ReLU's on/off, so
        d out[j] / d e[j, f] = mask[j] sum_h W4[j, h] [z_h > 0] W3[h, j, f] (torch's ReLU has slope 0 at 0)."""
        active = (self.hidden(padded[None], mask[None])[0] > 0).astype(np.float32)  # [hidden]
        fc3 = self.parameters["fc3.weight"].reshape(self.config.hidden, self.config.window, self.config.embedding)
        return np.einsum("jh,h,hjf->jf", self.parameters["fc4.weight"], active, fc3) * mask[:, None]

    def clip_embeddings(self, features: ClipFeatures) -> np.ndarray:
        """Embeddings [T, embedding] of a whole clip, built a window of frames at a time to bound memory."""
        if features.vertices.shape[1] != self.config.vertices:
            raise InputError(
                None,
                f"the keyframe network expects {self.config.vertices} sampled vertices, "
                f"the clip has {features.vertices.shape[1]}",
            )
        step = self.config.window
        return np.concatenate([self.embed(features.frame_inputs(s, s + step)) for s in range(0, len(features), step)])

    def __call__(self, features: ClipFeatures) -> np.ndarray:
        """K_g_hat [T] float32 of one clip."""
        return self.predict_from_embeddings(self.clip_embeddings(features))


def save_network(config: NetworkConfig, parameters: dict[str, np.ndarray], path: str | Path, meta: dict) -> None:
    """Write the configuration, weights (float32) and training metadata to ``path`` (an ``.npz``), atomically."""
    arrays: dict[str, Any] = {name: np.asarray(parameters[name], np.float32) for name in parameter_names()}
    arrays.update(config=np.array(json.dumps(asdict(config))), meta=np.array(json.dumps(meta)))
    with atomic_path(path, ".npz") as temporary, open(temporary, "wb") as out:
        np.savez(out, **arrays)


def load_network(path: str | Path | None = None) -> KeyframeNet:
    """The network stored at ``path``; by default the shipped weights (loaded once)."""
    return _load(str(Path(path) if path is not None else DEFAULT_MODEL))


@functools.lru_cache(maxsize=4)
def _load(path: str) -> KeyframeNet:
    try:
        with np.load(path, allow_pickle=False) as data:
            config = NetworkConfig(**json.loads(str(data["config"])))
            parameters = {name: data[name] for name in parameter_names()}
        return KeyframeNet(config, parameters)
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"not a keyframe network file ({error})") from None
