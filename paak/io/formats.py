"""The one registry of input file formats: suffix -> kind (scene or clip) and description.

The command line, the application's file dialogs, drag and drop and help texts, and the scene reader's
own suffix check all read it. It is the floor below every reader and imports none: ``paak.readers`` gives
each registered suffix its reader.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Literal

from paak.errors import InputError

Kind = Literal["scene", "clip"]
KIND_TITLES: dict[Kind, str] = {"scene": "Scenes", "clip": "Clips"}
PathLikeStr = str | PathLike[str]


@dataclass(frozen=True)
class FileFormat:
    """One readable file type."""

    suffix: str  # lower case, with the dot
    kind: Kind
    description: str  # short, for file dialogs (no parentheses: Qt reads the last pair as the patterns)


FORMATS: tuple[FileFormat, ...] = (
    FileFormat(".glb", "scene", "glTF binary"),
    FileFormat(".gltf", "scene", "glTF"),
    FileFormat(".ply", "scene", "PLY mesh"),
    FileFormat(".obj", "scene", "Wavefront OBJ"),
    FileFormat(".npz", "clip", "SMPL-X parameters or mesh sequence"),
    FileFormat(".bvh", "clip", "BVH motion capture"),
)
_BY_SUFFIX = {f.suffix: f for f in FORMATS}


def format_of(path: PathLikeStr) -> FileFormat | None:
    """The registered format of a path's suffix (case-insensitive), or None."""
    return _BY_SUFFIX.get(Path(path).suffix.lower())


def readable_format(path: PathLikeStr, kind: Kind | None = None) -> FileFormat:
    """The registered format of a path (of ``kind`` if given); InputError naming the readable suffixes otherwise."""
    found = format_of(path)
    if found is None or (kind is not None and found.kind != kind):
        suffix = Path(path).suffix.lower() or "(none)"
        kinds: tuple[Kind, ...] = (kind,) if kind is not None else tuple(KIND_TITLES)
        known = "; ".join(f"{KIND_TITLES[k].lower()}: {suffix_list(k)}" for k in kinds)
        raise InputError(path, f"unsupported {kind or 'file'} type {suffix!r}; {known}")
    return found


def is_scene(path: PathLikeStr) -> bool:
    """True when the path's suffix is a scene format."""
    found = format_of(path)
    return found is not None and found.kind == "scene"


def is_clip(path: PathLikeStr) -> bool:
    """True when the path's suffix is a clip format."""
    found = format_of(path)
    return found is not None and found.kind == "clip"


def suffixes(kind: Kind) -> tuple[str, ...]:
    """The suffixes of one kind, in registry order."""
    return tuple(f.suffix for f in FORMATS if f.kind == kind)


def scene_suffixes() -> tuple[str, ...]:
    """Scene suffixes: .glb .gltf .ply .obj."""
    return suffixes("scene")


def suffix_list(kind: Kind) -> str:
    """The suffixes of one kind for a help text or message: '.glb .gltf .ply .obj'."""
    return " ".join(suffixes(kind))


def file_filter(kind: Kind) -> str:
    """A file-dialog filter (Qt syntax): all formats of the kind, each one (if several), then all files."""
    patterns = " ".join(f"*{s}" for s in suffixes(kind))
    each = [f"{f.description} (*{f.suffix})" for f in FORMATS if f.kind == kind]
    return ";;".join([f"{KIND_TITLES[kind]} ({patterns})", *(each if len(each) > 1 else []), "All files (*)"])
