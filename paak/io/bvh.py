"""BVH motion capture in: a small parser and forward kinematics, the skeleton's motion as the file has it.

Why an own parser: BVH is a small whitespace-separated text format (a joint tree, then one line of channel
values per frame). The PyPI readers (``bvh``, ``bvhio``, ``pymo``) walk the frames in Python or pull in
pandas, and none names the problem of a bad file in one line; here the MOTION block is one numpy conversion
and forward kinematics is vectorised over frames, with a Python loop over the joints only.

This floor reads the file only: joints, offsets, channels and motion in the file's own axes and units. Fitting
that motion to the body (a SMPL-X parameter clip of the mannequin) is the body floor's, ``paak.body.retarget``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paak.errors import InputError
from paak.io.clips import MIN_FRAMES

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
MOTION_HEADER = re.compile(r"\s*Frames:\s*(\S+)\s+Frame\s+Time:\s*(\S+)")
FPS_SNAP = 1e-4  # relative


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file: joints parent first with their OFFSET and CHANNELS, and the MOTION values."""

    names: tuple[str, ...]
    parents: np.ndarray  # [J] int, -1 for the root
    offsets: np.ndarray  # [J, 3] file units
    channels: tuple[tuple[str, ...], ...]  # per joint, in file order
    frame_time: float  # seconds
    motion: np.ndarray  # [F, C] channel values in file order, rotations in degrees

    @property
    def fps(self) -> float:
        """Frames per second; a whole number when Frame Time is one rounded (.0083333 is 120 fps)."""
        rate = 1.0 / self.frame_time
        return float(round(rate)) if abs(rate - round(rate)) < FPS_SNAP * rate else rate

    def rotation_columns(self) -> np.ndarray:
        """Indices of the motion columns that hold rotations."""
        flat = [channel for channels in self.channels for channel in channels]
        return np.array([index for index, channel in enumerate(flat) if channel in ROTATION_CHANNELS], np.int64)


def read_bvh(path: str | os.PathLike[str]) -> Bvh:
    """Parse a BVH file; InputError naming the problem in one line when it cannot be used."""
    if not Path(path).is_file():
        raise InputError(path, "file not found")
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise InputError(path, f"cannot read the file ({error.strerror})") from None
    head, marker, tail = text.partition("MOTION")
    tokens = head.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise InputError(path, "not a BVH file: it does not start with HIERARCHY")
    if not marker:
        raise InputError(path, "no MOTION section after the HIERARCHY")
    names, parents, offsets, channels = _parse_hierarchy(path, tokens[1:])
    frame_time, motion = _parse_motion(path, tail, sum(len(c) for c in channels))
    return Bvh(tuple(names), np.array(parents, np.int64), np.array(offsets, np.float64).reshape(-1, 3),
               tuple(channels), frame_time, motion)


def _parse_hierarchy(
    path: str | os.PathLike[str], tokens: list[str]
) -> tuple[list[str], list[int], list[list[float]], list[tuple[str, ...]]]:
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    open_blocks: list[int] = []  # the joint of each open brace; -1 for an End Site
    opening: int | None = None
    at = 0
    while at < len(tokens):
        token = tokens[at]
        if token in ("ROOT", "JOINT") and at + 1 < len(tokens):
            if (token == "ROOT") != (not open_blocks) or (open_blocks and open_blocks[-1] < 0):
                raise InputError(path, f"{token} {tokens[at + 1]} is out of place in the HIERARCHY")
            names.append(tokens[at + 1])
            parents.append(open_blocks[-1] if open_blocks else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            opening, at = len(names) - 1, at + 2
        elif token == "End" and tokens[at + 1: at + 2] == ["Site"]:
            opening, at = -1, at + 2
        elif token == "{" and opening is not None:
            open_blocks.append(opening)
            opening, at = None, at + 1
        elif token == "}" and open_blocks:
            open_blocks.pop()
            at += 1
        elif token == "OFFSET" and open_blocks:
            values = _numbers(path, tokens[at + 1: at + 4], "OFFSET", 3)
            if open_blocks[-1] >= 0:
                offsets[open_blocks[-1]] = values
            at += 4
        elif token == "CHANNELS" and open_blocks and open_blocks[-1] >= 0:
            count = int(_numbers(path, tokens[at + 1: at + 2], "CHANNELS count", 1)[0])
            joint = open_blocks[-1]
            channels[joint] = _channels(path, names[joint], tokens[at + 2: at + 2 + count], count)
            at += 2 + count
        else:
            raise InputError(path, f"unexpected {token!r} in the HIERARCHY")
    if open_blocks or opening is not None:
        raise InputError(path, "the HIERARCHY ends inside a joint (unbalanced braces)")
    if not names:
        raise InputError(path, "the HIERARCHY has no ROOT joint")
    return names, parents, offsets, channels


def _numbers(path: str | os.PathLike[str], tokens: list[str], what: str, count: int) -> list[float]:
    try:
        values = [float(token) for token in tokens]
    except ValueError:
        values = []
    if len(values) != count or not np.isfinite(values).all():
        raise InputError(path, f"{what} needs {count} number(s), got {' '.join(tokens) or 'none'}")
    return values


def _channels(path: str | os.PathLike[str], joint: str, names: list[str], count: int) -> tuple[str, ...]:
    unknown = [name for name in names if name not in POSITION_CHANNELS + ROTATION_CHANNELS]
    if len(names) != count or unknown:
        raise InputError(path, f"joint {joint}: unknown channel {unknown[0]!r}" if unknown
                         else f"joint {joint}: CHANNELS {count} lists {len(names)} channels")
    order = "".join(name[0] for name in names if name in ROTATION_CHANNELS)
    if len(set(order)) != len(order) or len(set(names)) != len(names):
        raise InputError(path, f"joint {joint}: unknown rotation order {order!r} (each axis once: XYZ, ZYX, ...)")
    return tuple(names)


def _parse_motion(path: str | os.PathLike[str], text: str, channels: int) -> tuple[float, np.ndarray]:
    header = MOTION_HEADER.match(text)
    if header is None:
        raise InputError(path, "MOTION must start with 'Frames: N' and 'Frame Time: seconds'")
    try:
        frames, frame_time = int(header[1]), float(header[2])
    except ValueError:
        raise InputError(path, f"bad MOTION header 'Frames: {header[1]} Frame Time: {header[2]}'") from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise InputError(path, f"Frame Time must be a positive number of seconds, got {header[2]}")
    if frames < MIN_FRAMES:
        raise InputError(path, f"the clip has {frames} frame(s); a clip needs at least {MIN_FRAMES}")
    body = text[header.end():]
    try:
        values = np.array(body.split(), np.float64)
    except ValueError:
        raise InputError(path, "MOTION holds a value that is not a number") from None
    if values.size != frames * channels:
        raise InputError(path, _count_problem(body, frames, channels))
    motion = values.reshape(frames, channels)
    bad = ~np.isfinite(motion).all(axis=1)
    if bad.any():
        raise InputError(path, f"MOTION holds NaN or infinite values (first at frame {int(np.argmax(bad))})")
    return frame_time, motion


def _count_problem(body: str, frames: int, channels: int) -> str:
    """Why the MOTION values do not fill Frames x channels: a short line, or a truncated or overlong block."""
    counts = np.array([len(line.split()) for line in body.splitlines() if line.strip()])
    wrong = np.flatnonzero(counts != channels)
    if len(counts) == frames and len(wrong):
        return (f"frame {wrong[0]} has {counts[wrong[0]]} values but the HIERARCHY declares {channels} channels "
                "(channel count mismatch)")
    held = int(counts.sum()) // max(channels, 1)
    if held < frames:
        return f"truncated MOTION: Frames says {frames} but the file holds {held} full frames"
    return f"MOTION holds more values than Frames {frames} x {channels} channels"


def forward_kinematics(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Global joint rotations [F, J, 3, 3] and positions [F, J, 3] in the file's axes and units."""
    frames, count = len(bvh.motion), len(bvh.names)
    rotations = np.empty((frames, count, 3, 3))
    positions = np.empty((frames, count, 3))
    starts = np.cumsum([0, *(len(channels) for channels in bvh.channels)])
    for joint, (channels, parent) in enumerate(zip(bvh.channels, bvh.parents, strict=True)):
        values = bvh.motion[:, starts[joint]: starts[joint + 1]]
        local = _local_rotations(channels, values)
        offset = bvh.offsets[joint] + _translations(channels, values)
        if parent < 0:
            rotations[:, joint], positions[:, joint] = local, offset
        else:
            rotations[:, joint] = rotations[:, parent] @ local
            positions[:, joint] = positions[:, parent] + np.einsum("fij,fj->fi", rotations[:, parent], offset)
    return rotations, positions


def _local_rotations(channels: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    """[F, 3, 3]: BVH rotation channels are intrinsic, applied in the order listed."""
    used = [index for index, name in enumerate(channels) if name in ROTATION_CHANNELS]
    if not used:
        return np.broadcast_to(np.eye(3), (len(values), 3, 3))
    order = "".join(channels[index][0] for index in used)
    return Rotation.from_euler(order, values[:, used], degrees=True).as_matrix().reshape(-1, 3, 3)


def _translations(channels: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    """[F, 3] position channels, added to the joint's OFFSET."""
    moved = np.zeros((len(values), 3))
    for index, name in enumerate(channels):
        if name in POSITION_CHANNELS:
            moved[:, POSITION_CHANNELS.index(name)] = values[:, index]
    return moved


def rest_pose(bvh: Bvh) -> Bvh:
    """The OFFSET skeleton: one frame with every channel zero."""
    return Bvh(bvh.names, bvh.parents, bvh.offsets, bvh.channels, bvh.frame_time, np.zeros((1, bvh.motion.shape[1])))


def drop_rest_frame(bvh: Bvh) -> tuple[Bvh, int]:
    """Drop a leading frame with every rotation zero, the rest pose some exporters put before the motion; the
    motion and the number of frames dropped (0 or 1)."""
    rotations = bvh.motion[:, bvh.rotation_columns()]
    if len(bvh.motion) <= MIN_FRAMES or np.abs(rotations[0]).max(initial=0) > 1e-6 or not np.abs(rotations).any():
        return bvh, 0
    return Bvh(bvh.names, bvh.parents, bvh.offsets, bvh.channels, bvh.frame_time, bvh.motion[1:]), 1
