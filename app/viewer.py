"""The embedded 3D view: the Qt widget, its camera, and the render thread talking to the render process.

The widget turns the model and its camera into an immutable ``RenderState`` and hands it to the render
thread, which sends only the latest state to the one process owning Open3D's renderer (older requests
are dropped, so dragging never queues up work) and turns the image it gets back into a QImage.
While the view moves (a camera drag, the wheel, the camera keys, a body dragged, the timeline playing, the live
seeds of a search) frames are previews (``Frame.preview``: smaller, no shadows or post-processing, scaled up
to the widget); a full frame follows once the hand rests for ``REST_MS``, playback stops or the search ends.
"""

from __future__ import annotations

import multiprocessing.process
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from enum import Enum
from multiprocessing.connection import Connection

import numpy as np
from PySide6.QtCore import QPoint, QPointF, QRect, QSize, Qt, QThread, QTimer, Signal
from PySide6.QtGui import QColor, QImage, QKeyEvent, QMouseEvent, QPainter, QWheelEvent
from PySide6.QtWidgets import QWidget

from app import geometry
from app.camera import OrbitCamera
from app.geometry import ActorFrame, Frame, SceneArrays, ViewOptions, cut_away, wall_boxes
from app.model import StudioModel
from app.pipes import send_large, start_child, stop_child
from app.render_process import serve, take_or_start
from app.touchup import GHOST_COLOUR
from paak.body import BodySequence
from paak.interaction import Interactions
from paak.io.scene_mesh import SceneMesh
from paak.session import Actor
from paak.transforms import transform_points

ORBIT_DEG_PER_PX = 0.4
# Live seeds redraw at most this often (the first at once), leaving the CPU to the search: each preview frame
# takes a core from the search for a moment (measured when the search ran on torch's threads). 12 alternating Runs in
# one window on a busy machine (benchmarks/bench_app.py --live-every 400,1000): every 400 ms, 7-11 frames a Run
# and a median Run of 3.91 s; every 1000 ms, 3-4 frames and 3.41 s.
LIVE_REDRAW_MS = 1000
REST_MS = 200  # the view is at rest this long after the last camera move: then a full frame
CLICK_PX = 4  # a press and release closer than this is a click (pick), not a drag
TURN_DEG_PER_NOTCH = 5.0  # Ctrl+wheel turns the placed body this much per wheel notch
EXCLUDED_HEIGHT = 0.5  # metres: how high the outline of an excluded area is drawn
WHEEL_GESTURE_S = 0.5  # Ctrl+wheel notches closer together than this are one undo step
RESTARTS = 3  # render processes in a row that may die before drawing a frame; after them the view gives up


class Drag(Enum):
    """What a mouse drag in the view does, by its button and modifiers."""

    ORBIT = "orbit"  # left
    PAN = "pan"  # right, middle, or Shift+left
    MOVE = "move"  # Ctrl+left: the selected actor's placed body along the floor
    EXCLUDE = "exclude"  # Ctrl+Shift+left: a rectangle on the floor kept clear


@dataclass
class _Gesture:
    start: QPointF
    last: QPointF
    kind: Drag
    button: Qt.MouseButton
    moved: bool = False
    floor: np.ndarray | None = None  # the floor point under the pointer where MOVE and EXCLUDE started


@dataclass(frozen=True, eq=False)
class RenderState:
    """Everything one frame depends on: the request, the scene and the actors' bodies (by key, compared by
    identity; the request's ``ActorFrame.body`` names them)."""

    request: Frame
    scene: SceneMesh | None = None
    bodies: dict[int, tuple[BodySequence, Interactions]] = field(default_factory=dict)
    serial: int = 0


class RenderThread(QThread):
    """Feeds the render process the latest state, sending the scene and bodies only when they change."""

    rendered = Signal(QImage, object, float)  # image, the RenderState drawn, seconds spent
    failed = Signal(str)
    restarted = Signal(str)  # the render process died (killed, crashed) and a new one took over: what happened

    def __init__(self) -> None:
        super().__init__()
        self._wake = threading.Condition()
        self._pending: RenderState | None = None
        self._stopping = False
        self.process: multiprocessing.process.BaseProcess | None = None  # the render process now serving

    def request(self, state: RenderState) -> None:
        """Render ``state`` as soon as the renderer is free, replacing any request not yet started."""
        with self._wake:
            self._pending = state
            self._wake.notify()

    def stop(self) -> None:
        """Finish the frame in progress, end the render process and the thread."""
        with self._wake:
            self._stopping = True
            self._wake.notify()
        self.wait()

    def run(self) -> None:
        process, ours = self._serving(take_or_start())
        size, sent_scene, sent_bodies = None, None, {}
        deaths = 0  # render processes in a row that died before drawing a frame
        try:
            while True:
                with self._wake:
                    while self._pending is None and not self._stopping:
                        self._wake.wait()
                    if self._stopping:
                        break
                    state, self._pending = self._pending, None
                started = time.perf_counter()
                if size is not None and state.request.size != size:
                    # An Open3D renderer's size is fixed, and one it has let go of keeps its memory (about
                    # 75 MB at this size): a new size gets a new process rather than a new renderer.
                    stop_child(process, ours)
                    process, ours = self._serving(start_child(serve, "paak-render"))
                    sent_scene, sent_bodies = None, {}
                size = state.request.size
                try:
                    pixels = self._draw(ours, state, sent_bodies, sent_scene)
                except (EOFError, OSError) as error:  # the process died: killed, out of memory, a crash
                    stop_child(process, ours)
                    deaths += 1
                    ended = f"exit code {process.exitcode}" if (process.exitcode or 0) >= 0 else \
                        f"killed by signal {-(process.exitcode or 0)}"
                    print(f"paak-studio: the render process stopped ({error!r}, {ended})", file=sys.stderr)
                    if deaths > RESTARTS:
                        self.failed.emit(f"the 3D view's render process stopped ({ended}), {RESTARTS} times in a "
                                         "row: the view is not drawn any more; save your work and restart")
                        return
                    process, ours = self._serving(start_child(serve, "paak-render"))
                    sent_scene, sent_bodies = None, {}
                    with self._wake:  # the frame it did not draw, unless a newer one is waiting
                        self._pending = self._pending or state
                    self.restarted.emit(f"The 3D view's render process stopped ({ended}): a new one took over")
                    continue
                sent_scene = state.scene
                if isinstance(pixels, str):  # the renderer failed on this frame; it keeps serving
                    self.failed.emit(pixels)
                    continue
                deaths = 0
                height, width = pixels.shape[:2]
                image = QImage(pixels.data, width, height, 3 * width, QImage.Format.Format_RGB888).copy()
                self.rendered.emit(image, state, time.perf_counter() - started)
        finally:
            stop_child(process, ours)

    def _serving(self, child: tuple[multiprocessing.process.BaseProcess, Connection]
                 ) -> tuple[multiprocessing.process.BaseProcess, Connection]:
        """The render process now serving (``process`` says which)."""
        self.process = child[0]
        return child

    @staticmethod
    def _draw(ours: Connection, state: RenderState, sent_bodies: dict, sent_scene: SceneMesh | None
              ) -> np.ndarray | str:
        """Send the render process what changed since the last frame and the request; its image (or why not).
        ``sent_bodies`` is updated as bodies go."""
        if state.scene is not sent_scene:
            send_large(ours, ("scene", None if state.scene is None else geometry.SceneArrays.of(state.scene)))
        for key in [key for key in sent_bodies if key not in state.bodies]:
            ours.send(("body", key, None))
            del sent_bodies[key]
        for key, (body, interactions) in state.bodies.items():
            if sent_bodies.get(key) is not body:
                send_large(ours, ("body", key, geometry.BodyArrays.of(body, interactions)))
                sent_bodies[key] = body  # held, so that its key (an id) is not reused while sent
        ours.send(("render", state.request))
        return ours.recv()


class ViewWidget(QWidget):
    """Shows the rendered scene; left drag orbits, right/middle or shift drag pans, wheel zooms, F fits."""

    frameShown = Signal(int)  # serial of the state just painted
    renderRestarted = Signal(str)  # the render process died and a new one took over: what happened
    contextRequested = Signal(QPoint)  # a right click (not a drag) at this global position, after picking there

    def __init__(self, model: StudioModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.camera = OrbitCamera()
        self.options = ViewOptions()
        self.image: QImage | None = None
        self.shown: RenderState | None = None  # the state of the image shown
        self.shown_serial = 0
        self.last_render_s = 0.0
        self._serial = 0
        self._drag: _Gesture | None = None
        self._gestures = 0  # numbers a mouse gesture's nudges so that they merge into one undo step
        self._wheel_turned = (0.0, 0)  # when the last Ctrl+wheel notch turned the body, its gesture
        self._walls: list[tuple[int, np.ndarray]] = []  # the scene's wall objects and boxes, for picking
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumSize(160, 120)
        self._resize = QTimer(self, singleShot=True, interval=150, timeout=self.request)
        self._moving = QTimer(self, singleShot=True, interval=REST_MS, timeout=self.request)  # running: previews
        self._send = QTimer(self, singleShot=True, interval=0, timeout=self._send_state)  # see ``request``
        self.playing = False  # the timeline plays: previews
        self.render_thread = RenderThread()
        self.render_thread.rendered.connect(self._on_rendered)
        self.render_thread.failed.connect(self._on_failed)
        self.render_thread.restarted.connect(self.renderRestarted)
        self._failure = ""
        self.render_thread.start()
        self._live = QTimer(self, singleShot=True, interval=LIVE_REDRAW_MS, timeout=self._live_due)
        self._live_waiting = False  # a live seed came while the last one's interval ran
        for signal in (model.sceneChanged, model.actorsChanged, model.actorChanged, model.selectionChanged,
                       model.frameChanged, model.placementChanged):
            signal.connect(self.request)
        model.liveChanged.connect(self._live_changed)
        model.touch_ups.changed.connect(self.request)
        model.touch_ups.compareChanged.connect(self.request)
        model.sceneChanged.connect(self.fit_scene)
        model.sceneChanged.connect(self._keep_walls)
        for signal in (model.pickedChanged, model.exclusionsChanged):
            signal.connect(self.request)
            signal.connect(self.update)
        # A body moved by hand keeps the camera where it is (the hand would chase a moving view).
        model.candidateChosen.connect(lambda actor: actor is model.actor and self.frame_body())
        model.placementEnded.connect(self._placement_ended)

    def sizeHint(self) -> QSize:
        return QSize(960, 600)

    def shutdown(self) -> None:
        """Stop the render thread (before the application quits)."""
        self.render_thread.stop()

    def render_size(self) -> tuple[int, int]:
        """The renderer's image size: the widget's device pixels, even."""
        ratio = self.devicePixelRatioF()
        return max(int(self.width() * ratio) // 2 * 2, 64), max(int(self.height() * ratio) // 2 * 2, 48)

    def state(self, frame: int | None = None, preview: bool = False) -> RenderState:
        """The state the view would render now (or at another scene frame): every prepared actor at its clip
        frame for the scene frame (a full frame, or a preview)."""
        model = self.model
        frame = model.frame if frame is None else frame
        drawn = [actor for actor in model.session.actors if actor.prepared is not None]
        shown = {actor: model.display_clip(actor) for actor in drawn}  # touched up where asked for
        ghosts = [(actor, model.touch_ups.ghost(actor)) for actor in drawn]
        ghosts = [(actor, ghost) for actor, ghost in ghosts if ghost is not None]
        # The ghosts (rigid placements beside touched-up bodies) after the actors: ``selected`` indexes the actors.
        actors = tuple(ActorFrame(id(shown[actor].body), actor.clip_frame(frame), model.display_transform(actor),
                                  actor.colour) for actor in drawn) + tuple(
            ActorFrame(id(ghost.body), actor.clip_frame(frame), model.display_transform(actor), GHOST_COLOUR, True)
            for actor, ghost in ghosts)
        selected = model.actor
        request = Frame(size=self.render_size(), camera=self.camera, options=self.options, actors=actors,
                        selected=drawn.index(selected) if selected in drawn else -1,
                        candidates=tuple(c.transform for c in selected.candidates) if selected is not None else (),
                        chosen=selected.chosen if selected is not None else -1, preview=preview)
        bodies = {id(clip.body): (clip.body, clip.interactions) for clip in [*shown.values(),
                                                                              *(ghost for _, ghost in ghosts)]}
        scene = model.session.scene
        request = replace(request, picked=self._picked_box(), excluded=tuple(
            self._excluded_box(box) for box in [*model.session.exclude, *self._drawn_area(self._drag)]))
        return RenderState(request=request, scene=scene.mesh if scene is not None else None, bodies=bodies,
                           serial=self._serial)

    def _picked_box(self) -> np.ndarray | None:
        """[2, 3] bounds of the picked object."""
        if self.model.picked is None or self.model.scene is None:
            return None
        mesh = self.model.scene.mesh
        corners = mesh.vertices[mesh.object_faces(self.model.picked).reshape(-1)]
        return np.array([corners.min(axis=0), corners.max(axis=0)])

    def _floor_z(self) -> float:
        """The height of the room's floor (the most common floor height)."""
        scene = self.model.scene
        heights = np.array([0.0]) if scene is None else scene.floor_height[np.isfinite(scene.floor_height)]
        return float(np.median(heights)) if heights.size else 0.0

    def _excluded_box(self, area: tuple[float, float, float, float]) -> np.ndarray:
        floor = self._floor_z()
        return np.array([[area[0], area[1], floor], [area[2], area[3], floor + EXCLUDED_HEIGHT]])

    def _drawn_area(self, drag: _Gesture | None) -> list[tuple[float, float, float, float]]:
        """The floor rectangle a Ctrl+Shift drag has drawn so far (none for another drag)."""
        if drag is None or drag.kind is not Drag.EXCLUDE or drag.floor is None or not drag.moved:
            return []
        here = self.floor_point(drag.last, drag.floor[2])
        if here is None:
            return []
        low, high = np.minimum(drag.floor[:2], here[:2]), np.maximum(drag.floor[:2], here[:2])
        return [(float(low[0]), float(low[1]), float(high[0]), float(high[1]))]

    def _keep_walls(self) -> None:
        scene = self.model.scene
        self._walls = [] if scene is None else wall_boxes(SceneArrays.of(scene.mesh))

    def image_rect(self) -> QRect:
        """Where the image is painted in the widget (its aspect kept, centred)."""
        width, height = self.shown.request.size if self.shown is not None else self.render_size()
        size = QSize(width, height).scaled(self.size(), Qt.AspectRatioMode.KeepAspectRatio)
        target = QRect(QPoint(0, 0), size)
        target.moveCenter(self.rect().center())
        return target

    def ray_at(self, position: QPointF) -> tuple[np.ndarray, np.ndarray]:
        """The eye and the unit direction of the sight line through a point of the widget."""
        rect = self.image_rect()
        x = (position.x() - rect.x()) / max(rect.width(), 1) * 2 - 1
        y = 1 - (position.y() - rect.y()) / max(rect.height(), 1) * 2
        return self.camera.ray(x, y, rect.width() / max(rect.height(), 1))

    def floor_point(self, position: QPointF, height: float) -> np.ndarray | None:
        """Where the sight line through a point of the widget meets the level ``height`` (None: above the
        horizon)."""
        eye, direction = self.ray_at(position)
        distance = (height - eye[2]) / direction[2] if abs(direction[2]) > 1e-9 else -1.0
        return eye + distance * direction if distance > 0 else None

    def pick_at(self, position: QPointF) -> int | None:
        """Pick the furniture under a point of the widget (the walls cut away seen through); the object."""
        centre = None
        actor = self.model.actor
        if actor is not None and actor.prepared is not None:
            body = actor.prepared.body.vertices[actor.clip_frame(self.model.frame)].mean(axis=0)
            centre = transform_points(body, self.model.display_transform(actor))
        hidden = cut_away([box for _, box in self._walls], self.camera, centre) if self.options.cutaway_walls \
            else [False] * len(self._walls)
        seen_through = frozenset(obj for (obj, _), cut in zip(self._walls, hidden, strict=True) if cut)
        return self.model.pick(*self.ray_at(position), seen_through)

    @property
    def previewing(self) -> bool:
        """Whether the next frames are previews: the view moving, the timeline playing or a search running."""
        return self._moving.isActive() or self.playing or self.model.placing

    def _live_changed(self) -> None:
        """A new live seed: drawn now if none was in the last LIVE_REDRAW_MS, else once that interval ends."""
        if self._live.isActive():
            self._live_waiting = True
            return
        self.request()
        self._live.start()

    def _live_due(self) -> None:
        """The interval after a live frame ended: the seed that waited for it, if one did."""
        if self._live_waiting:
            self._live_waiting = False
            self.request()
            self._live.start()

    def request(self) -> int:
        """Ask for a new frame of the current state (once the widget is shown); returns its serial.

        The state is taken when the event loop next turns, so that the signals of one change make one frame of
        its end: a new scene's frame has the camera fitted to it, where the render thread could otherwise start
        on the first request of the burst (the old camera) and draw the room twice."""
        self._serial += 1
        self._send.start()
        return self._serial

    def _send_state(self) -> None:
        if self.isVisible():
            self.render_thread.request(self.state(preview=self.previewing))

    def set_playing(self, playing: bool) -> None:
        """The timeline started (frames are previews) or stopped (a full frame)."""
        self.playing = playing
        if not playing:
            self.request()

    def _moved(self) -> None:
        """The hand moved the view: previews until it rests."""
        self._moving.start()

    def showEvent(self, event) -> None:
        super().showEvent(event)
        self._resize.start()

    def set_camera(self, camera: OrbitCamera) -> None:
        """Move the camera and redraw."""
        self.camera = camera
        self.request()

    def set_options(self, **changes: bool) -> None:
        """Change view options (see ViewOptions) and redraw."""
        self.options = replace(self.options, **changes)
        self.request()

    def fit_scene(self) -> None:
        """Frame the whole scene from a raised three-quarter view."""
        if self.model.scene is None:
            return
        vertices = self.model.scene.mesh.vertices
        camera = replace(self.camera, azimuth=-60.0, elevation=45.0)
        self.set_camera(camera.fitted(vertices.min(axis=0), vertices.max(axis=0), self.width() / max(self.height(), 1)))

    def frame_body(self) -> None:
        """Look at the selected actor's placed body over the clip from in front of it, slightly above."""
        if self.model.actor is not None:
            self.frame_actors([self.model.actor])

    def frame_actors(self, actors: list[Actor]) -> bool:
        """Look at these actors' bodies over their clips from in front of the first, slightly above; whether
        there was a body to look at."""
        actors = [actor for actor in actors if actor.prepared is not None]
        if not actors:
            return False
        points = np.concatenate([transform_points(actor.prepared.body.joints.reshape(-1, 3),
                                                  self.model.display_transform(actor)) for actor in actors])
        transform = self.model.display_transform(actors[0])
        heading = np.degrees(np.arctan2(transform[1, 0], transform[0, 0]))
        camera = replace(self.camera, azimuth=heading + 35.0, elevation=38.0)
        lower, upper = points.min(axis=0) - 0.2, points.max(axis=0) + 0.2
        self.set_camera(camera.fitted(lower, upper, self.width() / max(self.height(), 1)).zoomed(0.9))
        return True

    def _placement_ended(self, succeeded: bool) -> None:
        """A full frame once a search ends (its live seeds were previews), of what it placed if it succeeded."""
        if not (succeeded and self.frame_actors(self.model.last_placed)):
            self.request()

    def _on_failed(self, message: str) -> None:
        if message != self._failure:  # once per kind of failure, not once per frame
            self._failure = message
            self.model.error.emit("3D view", message)

    def _on_rendered(self, image: QImage, state: RenderState, seconds: float) -> None:
        self.image, self.shown, self.shown_serial, self.last_render_s = image, state, state.serial, seconds
        self.update()
        self.frameShown.emit(state.serial)

    def paintEvent(self, event) -> None:
        painter = QPainter(self)
        painter.fillRect(self.rect(), Qt.GlobalColor.lightGray)
        if self.image is not None:
            target = self.image_rect()
            smooth = self.image.size() != target.size()  # a preview scaled up: smoothly, not in blocks
            painter.drawImage(target, self.image.scaled(target.size(), Qt.AspectRatioMode.IgnoreAspectRatio,
                                                        Qt.TransformationMode.SmoothTransformation if smooth
                                                        else Qt.TransformationMode.FastTransformation))
        box = self._picked_box()
        if box is not None:  # its name over it, and what to do with it
            rect = self.image_rect()
            x, y = self.camera.project(np.array([*(box[0, :2] + box[1, :2]) / 2, box[1, 2]]),
                                       rect.width() / max(rect.height(), 1))
            at = QPointF(rect.x() + (x + 1) / 2 * rect.width(), rect.y() + (1 - y) / 2 * rect.height() - 8)
            text = f"{self.model.picked_name()}: right-click to place here or exclude it"
            bounds = painter.fontMetrics().boundingRect(text).adjusted(-4, -2, 4, 2)
            bounds.moveCenter(at.toPoint())
            bounds.moveLeft(max(0, min(bounds.left(), self.width() - bounds.width())))
            bounds.moveTop(max(0, bounds.top()))
            painter.fillRect(bounds, QColor(255, 255, 224, 230))
            painter.drawText(bounds, Qt.AlignmentFlag.AlignCenter, text)
        painter.end()

    def resizeEvent(self, event) -> None:
        self._resize.start()
        super().resizeEvent(event)

    def mousePressEvent(self, event: QMouseEvent) -> None:
        modifiers, button = event.modifiers(), event.button()
        control = bool(modifiers & Qt.KeyboardModifier.ControlModifier)
        shift = bool(modifiers & Qt.KeyboardModifier.ShiftModifier)
        kind = Drag.ORBIT
        if button in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            kind = Drag.PAN
        elif control and shift:
            kind = Drag.EXCLUDE
        elif control:
            kind = Drag.MOVE
        elif shift:
            kind = Drag.PAN
        self._drag = _Gesture(event.position(), event.position(), kind, button)
        actor = self.model.actor
        if kind is Drag.MOVE and actor is not None and actor.placed:
            self._gestures += 1  # the body's floor, where the pointer grabs it
            self._drag.floor = self.floor_point(event.position(),
                                                actor.transform[2, 3] + actor.ready.interactions.floor_height)
        elif kind is Drag.EXCLUDE:
            self._drag.floor = self.floor_point(event.position(), self._floor_z())
        self.setFocus()

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        drag = self._drag
        if drag is None:
            return
        delta = event.position() - drag.last
        drag.moved = drag.moved or (event.position() - drag.start).manhattanLength() >= CLICK_PX
        if not drag.moved:
            return
        self._moved()
        last, drag.last = drag.last, event.position()
        if drag.kind is Drag.PAN:
            height = max(self.height(), 1)
            self.set_camera(self.camera.panned(delta.x() / height, -delta.y() / height))
        elif drag.kind is Drag.ORBIT:
            self.set_camera(self.camera.orbited(-delta.x() * ORBIT_DEG_PER_PX, delta.y() * ORBIT_DEG_PER_PX))
        elif drag.kind is Drag.MOVE and drag.floor is not None:
            before, after = self.floor_point(last, drag.floor[2]), self.floor_point(event.position(), drag.floor[2])
            if before is not None and after is not None:
                self.model.nudge(*(after[:2] - before[:2]), gesture=self._gestures)
        elif drag.kind is Drag.EXCLUDE:
            self.request()

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        drag, self._drag = self._drag, None
        if drag is None:
            return
        if not drag.moved:
            if drag.button in (Qt.MouseButton.LeftButton, Qt.MouseButton.RightButton):
                self.pick_at(event.position())
            if drag.button == Qt.MouseButton.RightButton:
                self.contextRequested.emit(event.globalPosition().toPoint())
        elif drag.kind is Drag.EXCLUDE:
            drag.last = event.position()
            areas = self._drawn_area(drag)
            if areas:
                self.model.exclude_area(areas[0])
            self.request()

    def mouseDoubleClickEvent(self, event: QMouseEvent) -> None:
        self.fit_scene()

    def wheelEvent(self, event: QWheelEvent) -> None:
        notches = event.angleDelta().y() / 120
        self._moved()
        if event.modifiers() & Qt.KeyboardModifier.ControlModifier:
            last, gesture = self._wheel_turned
            if time.monotonic() - last > WHEEL_GESTURE_S:
                self._gestures += 1
                gesture = self._gestures
            self._wheel_turned = (time.monotonic(), gesture)
            self.model.nudge(turn_deg=TURN_DEG_PER_NOTCH * notches, gesture=gesture)
        else:
            self.set_camera(self.camera.zoomed(0.9 ** notches))

    def keyPressEvent(self, event: QKeyEvent) -> None:
        key, shift = event.key(), bool(event.modifiers() & Qt.KeyboardModifier.ShiftModifier)
        steps = {Qt.Key.Key_Left: (-1, 0), Qt.Key.Key_Right: (1, 0), Qt.Key.Key_Up: (0, 1), Qt.Key.Key_Down: (0, -1)}
        if key in (*steps, Qt.Key.Key_Plus, Qt.Key.Key_Equal, Qt.Key.Key_Minus):
            self._moved()
        if key in steps:
            dx, dy = steps[key]
            self.set_camera(self.camera.panned(dx * 0.05, dy * 0.05) if shift else self.camera.orbited(dx * 10, dy * 5))
        elif key in (Qt.Key.Key_Plus, Qt.Key.Key_Equal):
            self.set_camera(self.camera.zoomed(0.85))
        elif key == Qt.Key.Key_Minus:
            self.set_camera(self.camera.zoomed(1 / 0.85))
        else:  # F and B are the window's shortcuts (View menu)
            super().keyPressEvent(event)
