"""The process that owns Open3D's offscreen renderer: it keeps the scene and bodies and renders view requests.

Open3D's ``render_to_image`` holds Python's GIL for the whole frame (0.2-0.5 s on this CPU), so a renderer
in the GUI process would freeze the interface however it is threaded; in its own process it cannot.
Messages in: ``("scene", SceneArrays | None)``, ``("body", key, BodyArrays | None)`` (a body the actors use,
or None to forget it), ``("render", Frame)``, ``("stop",)``; each render is answered with the RGB image
[H, W, 3] uint8, or a message if it failed. A ``Frame`` names each actor's body by its key.
"""

from __future__ import annotations

import os
from multiprocessing.connection import Connection

import numpy as np

from app.geometry import Frame, cut_away
from app.pipes import messages
from paak.transforms import transform_points

BACKGROUND = (0.93, 0.94, 0.96, 1.0)
SUN = (0.35, 0.6, -1.0)


class _Content:
    """The geometry in one Open3D scene, rebuilt only where a request changed it."""

    def __init__(self, size: tuple[int, int]) -> None:
        from open3d.visualization import rendering

        self.size = size
        self.renderer = rendering.OffscreenRenderer(*size)
        self.keys: dict[str, object] = {}
        self.walls: list[tuple[str, np.ndarray]] = []
        self.actors = 0  # actor geometries in the Open3D scene: actor0, actor1, ...
        self.lit = rendering.MaterialRecord()
        self.lit.shader = "defaultLit"
        self.points = rendering.MaterialRecord()
        self.points.shader = "defaultUnlit"
        self.points.point_size = 7.0
        self.lines = rendering.MaterialRecord()
        self.lines.shader = "unlitLine"
        self.lines.line_width = 3.0
        self.renderer.scene.set_background(list(BACKGROUND))
        self.renderer.scene.set_lighting(rendering.Open3DScene.LightingProfile.SOFT_SHADOWS, np.array(SUN))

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
            key = (actor.body, versions.get(actor.body), actor.frame, actor.transform.tobytes(), actor.colour)
            if self._changed(f"actor{index}", key) and body is not None:
                view.add_geometry(f"actor{index}", drawing.body_mesh(body, actor.frame, actor.transform, actor.colour),
                                  self.lit)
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


def serve(connection: Connection) -> None:
    """The render process's loop (its entry point)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")  # before Open3D is imported
    content, scene, bodies, versions = None, None, {}, {"scene": 0}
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
            if content is None:  # one size per process: the render thread starts another for a new size
                content = _Content(request.size)
            try:
                connection.send(content.render(scene, bodies, versions, request))
            except Exception as error:
                connection.send(f"cannot draw the view ({type(error).__name__}: {error})")
