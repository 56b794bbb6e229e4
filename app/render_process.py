"""The process that owns Open3D's offscreen renderer: it keeps the scene and bodies and renders view requests.

Open3D's ``render_to_image`` holds Python's GIL for the whole frame (0.2-0.5 s on this CPU), so a renderer
in the GUI process would freeze the interface however it is threaded; in its own process it cannot.
Messages in: ``("scene", SceneArrays | None)``, ``("body", key, BodyArrays | None)`` (a body the actors use,
or None to forget it), ``("render", Frame)``, ``("stop",)``; each render is answered with the RGB image
[H, W, 3] uint8, or a message if it failed. A ``Frame`` names each actor's body by its key.

A preview request (``Frame.preview``: the camera moving, the timeline playing, live seeds) is drawn by a second
renderer at a whole fraction of the size (``preview_size``), without shadows or post-processing: about a tenth
of a full frame's cost on the CPU rasteriser (``benchmarks/bench_render.py``).
Without post-processing Filament writes linear light, so a raw preview is darker and more saturated than the
full frame: it is encoded to sRGB here, and its background given the full frame's (measured once per process,
from the first full frame drawn again as a preview).
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing.process
import os
from multiprocessing.connection import Connection

import numpy as np

from app.geometry import Frame, cut_away
from app.pipes import messages, start_child
from paak.open3d_import import import_open3d
from paak.transforms import transform_points

BACKGROUND = (0.93, 0.94, 0.96, 1.0)
SUN = (0.35, 0.6, -1.0)
GHOST_ALPHA = 0.35  # opacity of a rigid placement drawn beside its touched-up body
# A preview has about this many pixels at most: a third of the side of bench_app's 1106 x 636 view, 43 ms a frame
# in bench_render.py against 96 at half the side and 39 at a quarter (Filament's fixed cost per frame is most of
# what is left).
PREVIEW_PIXELS = 80_000


def preview_size(size: tuple[int, int]) -> tuple[int, int]:
    """The preview renderer's image size for a full frame of ``size``: a whole fraction of it, at least half."""
    divisor = max(2, math.ceil(math.sqrt(size[0] * size[1] / PREVIEW_PIXELS)))
    return max(size[0] // divisor, 32), max(size[1] // divisor, 24)


def _matches(image: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """[H, W] whether each pixel of an image [H, W, 3] is ``colour`` (within a step of rounding)."""
    return (np.abs(image.astype(np.int16) - colour) <= 1).all(axis=2)


def _linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB values in [0, 1] as linear light."""
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _srgb(linear: np.ndarray) -> np.ndarray:
    """Linear light in [0, 1] as sRGB values."""
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


# Without post-processing Filament writes linear light into the image's bytes: a preview is encoded to sRGB here
# (a pair of frames with and without post-processing, the same camera and lights, then differ by 1.8 levels of
# 255 on average, 59 before).
SRGB_BYTES = np.round(255 * _srgb(np.arange(256) / 255)).astype(np.uint8)
RAW_BACKGROUND = np.round(255 * _linear(np.array(BACKGROUND[:3]))).astype(np.uint8)  # in a preview's bytes


def full_background(full: np.ndarray, preview: np.ndarray) -> np.ndarray | None:
    """The background's colour [3] in a full frame [H, W, 3] (post-processing shades it too), from the same
    request drawn as a preview (the full frame box-averaged to its size); None if none of it shows."""
    height, width = preview.shape[:2]
    step_y, step_x = full.shape[0] // height, full.shape[1] // width
    small = full[:height * step_y, :width * step_x].reshape(height, step_y, width, step_x, 3).mean(axis=(1, 3))
    background = _matches(preview, RAW_BACKGROUND)
    return np.round(np.median(small[background], axis=0)).astype(np.uint8) if background.any() else None


def in_full_colours(preview: np.ndarray, background: np.ndarray) -> np.ndarray:
    """A preview image [H, W, 3] in a full frame's colours: sRGB-encoded, its background ``background`` [3]."""
    toned = SRGB_BYTES[preview]
    toned[_matches(preview, RAW_BACKGROUND)] = background
    return toned


class _Content:
    """The geometry in one Open3D scene, rebuilt only where a request changed it."""

    def __init__(self, size: tuple[int, int], preview: bool = False) -> None:
        from open3d.visualization import rendering

        self.size = size
        self.renderer = rendering.OffscreenRenderer(*size)
        self.keys: dict[str, object] = {}
        self.walls: list[tuple[str, np.ndarray]] = []
        self.actors = 0  # actor geometries in the Open3D scene: actor0, actor1, ...
        self.lit = rendering.MaterialRecord()
        self.lit.shader = "defaultLit"
        self.ghost = rendering.MaterialRecord()  # a rigid placement drawn beside its touched-up body
        self.ghost.shader = "defaultLitTransparency"
        self.ghost.base_color = [1.0, 1.0, 1.0, GHOST_ALPHA]
        self.points = rendering.MaterialRecord()
        self.points.shader = "defaultUnlit"
        self.points.point_size = 7.0
        self.lines = rendering.MaterialRecord()
        self.lines.shader = "unlitLine"
        self.lines.line_width = 3.0
        self.renderer.scene.set_background(list(BACKGROUND))
        self.renderer.scene.set_lighting(rendering.Open3DScene.LightingProfile.SOFT_SHADOWS, np.array(SUN))
        if preview:  # the same lights (the NO_SHADOWS profile has dimmer ones), without their shadows
            self.renderer.scene.view.set_shadowing(False, rendering.View.ShadowType.PCF)
            self.renderer.scene.view.set_post_processing(False)

    def _changed(self, name: str, key: tuple) -> bool:
        if self.keys.get(name) == key:
            return False
        self.keys[name] = key
        if self.renderer.scene.has_geometry(name):
            self.renderer.scene.remove_geometry(name)
        return True

    def render(self, scene, bodies: dict, versions: dict, request: Frame) -> np.ndarray:
        """Bring the geometry up to the request and draw it (``versions``: of the scene and of each body key)."""
        from app import drawing

        view = self.renderer.scene
        options = request.options
        if self._changed("scene", (versions["scene"], options.colour_by_class)):
            for name, _ in self.walls:
                view.remove_geometry(name)
            self.walls = []
            if scene is not None:
                rest, walls = drawing.scene_parts(scene, options.colour_by_class)
                view.add_geometry("scene", rest, self.lit)
                for index, (box, mesh) in enumerate(walls):
                    view.add_geometry(f"wall{index}", mesh, self.lit)
                    self.walls.append((f"wall{index}", box))
        for index in range(len(request.actors), self.actors):  # actors no longer in the request
            self._changed(f"actor{index}", None)
        self.actors = len(request.actors)
        for index, actor in enumerate(request.actors):
            body = bodies.get(actor.body)
            key = (actor.body, versions.get(actor.body), actor.frame, actor.transform.tobytes(), actor.colour,
                   actor.ghost)
            if self._changed(f"actor{index}", key) and body is not None:
                view.add_geometry(f"actor{index}", drawing.body_mesh(body, actor.frame, actor.transform, actor.colour),
                                  self.ghost if actor.ghost else self.lit)
        selected = request.actors[request.selected] if 0 <= request.selected < len(request.actors) else None
        body = None if selected is None else bodies.get(selected.body)
        placed = None if selected is None else (selected.body, versions.get(selected.body), selected.frame,
                                                selected.transform.tobytes())
        if self._changed("contacts", (placed, options.show_contacts)) and options.show_contacts and body is not None:
            cloud = drawing.contact_points(body, selected.frame, selected.transform)
            if cloud is not None:
                view.add_geometry("contacts", cloud, self.points)
        markers = (placed and placed[:2], tuple(t.tobytes() for t in request.candidates), request.chosen,
                   options.show_candidates)
        if self._changed("markers", markers) and options.show_candidates and request.candidates and body is not None:
            view.add_geometry("markers", drawing.candidate_markers(body.anchor, list(request.candidates),
                                                                    request.chosen), self.lit)
        for name, boxes, colour in (("picked", () if request.picked is None else (request.picked,),
                                     drawing.PICKED_COLOUR), ("excluded", request.excluded, drawing.EXCLUDED_COLOUR)):
            if self._changed(name, tuple(box.tobytes() for box in boxes)) and boxes:
                view.add_geometry(name, drawing.box_outline(list(boxes), colour), self.lines)
        camera = request.camera
        centre = None
        if body is not None:  # the selected actor, maybe at a live seed far from the camera's target
            centre = transform_points(body.vertices[selected.frame].mean(axis=0), selected.transform)
        hidden = cut_away([box for _, box in self.walls], camera, centre)
        for (name, _), cut in zip(self.walls, hidden, strict=True):
            view.show_geometry(name, not (options.cutaway_walls and cut))
        self.renderer.setup_camera(camera.fov, np.asarray(camera.target, np.float32), camera.eye.astype(np.float32),
                                   np.array([0, 0, 1], np.float32))
        return np.ascontiguousarray(np.asarray(self.renderer.render_to_image()))


def _content(contents: dict[bool, _Content], request: Frame, preview: bool) -> _Content:
    """The full or preview renderer for a request's size, made at its first frame."""
    if preview not in contents:
        contents[preview] = _Content(preview_size(request.size) if preview else request.size, preview)
    return contents[preview]


_started_early: list[tuple[multiprocessing.process.BaseProcess, Connection]] = []


def start_early() -> None:
    """Start the view's render process now, before the GUI process's own imports (Open3D and the core: seconds), so
    that its interpreter and Open3D start beside them; the view's render thread takes it (``take_or_start``)."""
    _started_early.append(start_child(serve, "paak-render"))


def take_or_start() -> tuple[multiprocessing.process.BaseProcess, Connection]:
    """The render process started early if there is one (each is taken once), else a new one."""
    return _started_early.pop() if _started_early else start_child(serve, "paak-render")


def serve(connection: Connection) -> None:
    """The render process's loop (its entry point)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")  # before Open3D is imported
    import_open3d()  # about 1 s: now, while the GUI starts, not at the first frame
    # One renderer per kind of frame (full, preview), each made at its first request; one full size per process:
    # the render thread starts another process for a new size.
    contents: dict[bool, _Content] = {}
    scene, bodies, versions = None, {}, {"scene": 0}
    background = None  # a full frame's background colour, measured at the first full frame that shows it
    for message in messages(connection):
        kind = message[0]
        if kind == "scene":
            scene, versions["scene"] = message[1], versions["scene"] + 1
        elif kind == "body":
            key, arrays = message[1], message[2]
            if arrays is None:
                bodies.pop(key, None)
            else:
                bodies[key], versions[key] = arrays, versions.get(key, 0) + 1
        elif kind == "render":
            request: Frame = message[1]
            try:
                pixels = _content(contents, request, request.preview).render(scene, bodies, versions, request)
                if request.preview:
                    pixels = in_full_colours(pixels, SRGB_BYTES[RAW_BACKGROUND] if background is None else background)
            except Exception as error:
                connection.send(f"cannot draw the view ({type(error).__name__}: {error})")
                continue
            connection.send(pixels)
            if background is None and not request.preview:  # after the frame: it is not delayed
                with contextlib.suppress(Exception):  # a preview that cannot be drawn says so at its own request
                    background = full_background(pixels, _content(contents, request, True).render(
                        scene, bodies, versions, request))
    # Open3D aborts the process destroying the second of two renderers (a VertexBuffer it no longer finds), at
    # exit as at any other time: the process ends here without destroying them.
    os._exit(0)
