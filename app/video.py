"""Review videos of the 3D view: a turntable around the camera's target, or the timeline played, as an animated
GIF or PNG.

Pillow writes them (well kept, wheels for every platform, no codec binary to ship): a GIF plays in every browser,
mail client and chat, an animated PNG keeps the colours exact. MP4 would need an ffmpeg build beside the
application (imageio-ffmpeg bundles a binary of about 60 MB) for a few seconds of review footage.
The frames are drawn by a render process of the export's own, so the view keeps drawing meanwhile.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from app import geometry
from app.geometry import Frame
from app.pipes import send_large, start_child, stop_child
from app.render_process import serve
from paak.errors import InputError
from paak.io.atomic import atomic_path

SUFFIXES = (".gif", ".png")
TURNTABLE_FRAMES = 48  # 7.5 degrees apart: 4 s at 12 frames per second
TURNTABLE_FPS = 12.0


def turntable(request: Frame, frames: int = TURNTABLE_FRAMES) -> list[Frame]:
    """The view's request with the camera turned once around its target in ``frames`` steps."""
    return [replace(request, camera=request.camera.orbited(360.0 * index / frames, 0.0)) for index in range(frames)]


def render(requests: list[Frame], scene: geometry.SceneArrays | None, bodies: dict[int, geometry.BodyArrays],
           report: Callable[[tuple[float, str]], None], cancelled: Callable[[], bool]) -> list[np.ndarray] | None:
    """The images [H, W, 3] of the requests, drawn in a render process started for them (None: cancelled)."""
    process, connection = start_child(serve, "paak-video")
    try:
        send_large(connection, ("scene", scene))
        for key, body in bodies.items():
            send_large(connection, ("body", key, body))
        images = []
        for index, request in enumerate(requests):
            if cancelled():
                return None
            connection.send(("render", request))
            image = connection.recv()
            if isinstance(image, str):
                raise RuntimeError(image)
            images.append(image)
            report(((index + 1) / len(requests), f"drawing frame {index + 1} / {len(requests)}"))
        return images
    finally:
        stop_child(process, connection)


def write_animation(path: str | Path, images: list[np.ndarray], fps: float) -> None:
    """An animated GIF or PNG (by the suffix) of the images, looping, written atomically."""
    from PIL import Image

    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(path, f"a video is written as {' or '.join(SUFFIXES)}, not {suffix or 'no suffix'}")
    pictures = [Image.fromarray(image) for image in images]
    with atomic_path(path) as temporary:
        pictures[0].save(temporary, format="GIF" if suffix == ".gif" else "PNG", save_all=True,
                         append_images=pictures[1:], duration=round(1000 / fps), loop=0)
