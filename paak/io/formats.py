"""The one registry of input file formats: suffix -> kind (scene or clip), description and reader.

The command line, the application's file dialogs, drag and drop and help texts, and the scene reader's
own suffix check all read it. It imports no reader until one is asked for, so it stays light to import.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from paak.errors import InputError

if TYPE_CHECKING:
    from paak.io.clips import Clip
    from paak.io.scenes import SceneMesh

Kind = Literal["scene", "clip"]
KIND_TITLES: dict[Kind, str] = {"scene": "Scenes", "clip": "Clips"}
PathLikeStr = str | PathLike[str]


def _read_scene(path: PathLikeStr, scale: float | None = None, labels: dict[str, str] | None = None,
                up: str | None = None) -> SceneMesh:
    """paak.io.scenes.load_scene_mesh, imported when first used."""
    from paak.io.scenes import load_scene_mesh

    return load_scene_mesh(Path(path), scale=scale, labels=labels, up=up)


def _read_clip(path: PathLikeStr, **options: Any) -> Clip:
    """paak.io.clips.load_clip, imported when first used."""
    from paak.io.clips import load_clip

    return load_clip(path, **options)


@dataclass(frozen=True)
class FileFormat:
    """One readable file type."""

    suffix: str  # lower case, with the dot
    kind: Kind
    description: str  # short, for file dialogs (no parentheses: Qt reads the last pair as the patterns)
    reader: Callable[..., Any]  # path (and the reader's options) -> SceneMesh or Clip


FORMATS: tuple[FileFormat, ...] = (
    FileFormat(".glb", "scene", "glTF binary", _read_scene),
    FileFormat(".gltf", "scene", "glTF", _read_scene),
    FileFormat(".ply", "scene", "PLY mesh", _read_scene),
    FileFormat(".obj", "scene", "Wavefront OBJ", _read_scene),
    FileFormat(".npz", "clip", "SMPL-X parameters or mesh sequence", _read_clip),
    FileFormat(".bvh", "clip", "BVH motion capture", _read_clip),
)
_BY_SUFFIX = {f.suffix: f for f in FORMATS}


def format_of(path: PathLikeStr) -> FileFormat | None:
    """The registered format of a path's suffix (case-insensitive), or None."""
    return _BY_SUFFIX.get(Path(path).suffix.lower())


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


def reader(path: PathLikeStr, kind: Kind | None = None) -> Callable[..., Any]:
    """The reader for a path (of ``kind`` if given); InputError naming the readable suffixes otherwise."""
    found = format_of(path)
    if found is None or (kind is not None and found.kind != kind):
        suffix = Path(path).suffix.lower() or "(none)"
        kinds: tuple[Kind, ...] = (kind,) if kind is not None else tuple(KIND_TITLES)
        known = "; ".join(f"{KIND_TITLES[k].lower()}: {suffix_list(k)}" for k in kinds)
        raise InputError(path, f"unsupported {kind or 'file'} type {suffix!r}; {known}")
    return found.reader


def file_filter(kind: Kind) -> str:
    """A file-dialog filter (Qt syntax): all formats of the kind, each one (if several), then all files."""
    patterns = " ".join(f"*{s}" for s in suffixes(kind))
    each = [f"{f.description} (*{f.suffix})" for f in FORMATS if f.kind == kind]
    return ";;".join([f"{KIND_TITLES[kind]} ({patterns})", *(each if len(each) > 1 else []), "All files (*)"])
