"""The reader of each registered input format (``paak.io.formats``): a scene file to its ``SceneMesh``, a clip file
to its ``Clip``.

It joins two floors: a BVH file is read by ``paak.io.bvh`` (the skeleton's motion) and fitted to the body by
``paak.body.retarget``; the registry, below every reader, names the formats only. The scene reader and the
retarget (the mannequin) are imported when first asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from paak.io.clips import DEFAULT_FPS, Clip, load_clip
from paak.io.formats import Kind, PathLikeStr, readable_format

if TYPE_CHECKING:
    from paak.io.scene_mesh import SceneMesh


def read_scene(path: PathLikeStr, scale: float | None = None, labels: dict[str, str] | None = None,
               up: str | None = None) -> SceneMesh:
    """A scene file's mesh (``paak.io.scenes.load_scene_mesh``)."""
    from paak.io.scenes import load_scene_mesh

    return load_scene_mesh(Path(path), scale=scale, labels=labels, up=up)


def read_clip(path: PathLikeStr, fps: float = DEFAULT_FPS) -> Clip:
    """A clip file as a clip of the body at ``fps``: an .npz as it is (``paak.io.clips.load_clip``), a BVH file
    retargeted onto the mean-shape mannequin (``paak.body.retarget.load_bvh``)."""
    if Path(path).suffix.lower() == ".bvh":
        from paak.body.retarget import load_bvh

        return load_bvh(path, fps)
    return load_clip(path, fps)


READERS: dict[Kind, Callable[..., Any]] = {"scene": read_scene, "clip": read_clip}


def reader(path: PathLikeStr, kind: Kind | None = None) -> Callable[..., Any]:
    """The reader for a path (of ``kind`` if given); InputError naming the readable suffixes otherwise."""
    return READERS[readable_format(path, kind).kind]
