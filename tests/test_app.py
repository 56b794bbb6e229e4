"""The desktop application (design 6, issue 11), headless.

Each test gets the shared window reset to a known state through the model's public API (``set_session``: the
demo scene and one actor on the demo clip, or that actor already placed), so no test depends on another's order
and the scene, clip and child processes are loaded once.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

import numpy as np
import pygltflib
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QEvent, QPoint, QPointF, QSettings, Qt, QTimer
from PySide6.QtWidgets import QApplication

from app import dialogs
from app.camera import OrbitCamera
from app.geometry import sight_blocked, sight_targets
from app.render_process import RAW_BACKGROUND, full_background, in_full_colours, preview_size
from app.window import MainWindow
from app.workers import TaskKind
from paak.classes import CLASS_NAMES
from paak.errors import InputError
from paak.io.scenes import load_scene_mesh
from paak.keyframes import geometric_weights
from paak.keyframes.weights import KeyframeWeights, with_overrides
from paak.metrics import Metrics, doubts
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, RESOURCES, PlacementOutcome, PreparedClip
from paak.placement import Candidate
from paak.scene import Scene
from paak.session import Config, Session, read_project, write_project
from paak.transforms import transform_points

ROOT = Path(__file__).resolve().parents[1]
WALK = RESOURCES / "clips" / "walk.npz"
CMU_WALK = ROOT / "tests" / "data" / "mocap" / "cmu_131_02_start_walk_stop.bvh"
QUICK = {"grid_step": 0.4, "iterations": 10}
LOAD_MS = 120_000
PLACE_MS = 120_000
VALIDATOR = ROOT / "tools/gltf/validate.mjs"
needs_validator = pytest.mark.skipif(shutil.which("node") is None or not (ROOT / "tools/gltf/node_modules").exists(),
                                     reason="node or the glTF validator is missing")


@dataclasses.dataclass(frozen=True)
class Studio:
    """The module's window and the demo inputs it loaded first, for resetting it."""

    window: MainWindow
    scene: Scene
    prepared: PreparedClip
    weights: KeyframeWeights


@pytest.fixture(scope="module")
def studio(qapp, tmp_path_factory):
    """One main window for the module, opened on the demo scene and clip, with throwaway QSettings; tests use it
    through ``window`` or ``placed_window``, which reset it."""
    folder = tmp_path_factory.mktemp("settings")
    settings = QSettings(str(folder / "studio.ini"), QSettings.Format.IniFormat)
    main = MainWindow(settings=settings)
    main.resize(900, 640)
    main.show()
    main.model.set_config(**QUICK)
    main.model.open_scene(DEMO_SCENE)
    main.model.add_clip(DEMO_CLIP)
    _wait(qapp, lambda: main.model.scene is not None and main.model.prepared is not None, LOAD_MS)
    yield Studio(main, main.model.scene, main.model.prepared, main.model.weights)
    main.model.modified = False
    main.shutdown()
    main.deleteLater()


@pytest.fixture(scope="module")
def demo_placement(studio):
    """The demo actor's placement with the quick settings, computed once (in the placement process)."""
    return studio.window.model.placer.place(studio.scene, studio.prepared, studio.weights,
                                            Config(**QUICK).search_settings(), lambda progress: None, lambda: False)


def _not_a_touch_up(kind: str) -> bool:
    """A task's end that a test waits for: a touch-up (on by default) may end in between, after any placement."""
    return kind != TaskKind.TOUCH_UP


def _reset(qtbot, studio: Studio, placement: PlacementOutcome | None = None) -> MainWindow:
    """The window on a fresh session: the demo scene and one actor on the demo clip (placed if given)."""
    main = studio.window
    model = main.model
    model.cancel_placement()
    qtbot.waitUntil(lambda: not model.placing and not any(model.busy(kind) for kind in TaskKind), timeout=PLACE_MS)
    session = Session(scene_path=str(DEMO_SCENE), scene=studio.scene)
    actor = session.add_actor(DEMO_CLIP, studio.prepared, config=Config(**QUICK))
    actor.weights = studio.weights
    if placement is not None:
        Session.install(actor, placement)
    model.restore_config(Config(**QUICK))
    model.set_session(session)
    main.timeline.set_playing(False)
    main.curves.clear_selection()
    if placement is not None:  # its touch-up (on by default) done, so that no task of it ends inside the test
        qtbot.waitUntil(lambda: not actor.touch_up_due and not model.busy(TaskKind.TOUCH_UP), timeout=PLACE_MS)
    return main


@pytest.fixture
def window(qtbot, studio):
    """The module's window reset to the demo scene with one unplaced actor on the demo clip."""
    return _reset(qtbot, studio)


@pytest.fixture
def placed_window(qtbot, studio, demo_placement):
    """The module's window reset to the demo scene with the demo actor placed."""
    return _reset(qtbot, studio, demo_placement)


@dataclasses.dataclass
class Dialogs:
    """The dialogs a test's windows asked for: error messages, and the others (kind, title or action)."""

    errors: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    others: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    errors_expected: bool = False


@pytest.fixture(autouse=True)
def dialogs_shown(monkeypatch):
    """Every dialog recorded instead of shown, in every test: a modal dialog nobody clicks would hang the run.
    An error dialog fails the test at its end unless the test asked for ``errors``; questions are cancelled,
    file choosers return nothing (tests that want otherwise patch them again)."""
    shown = Dialogs()
    monkeypatch.setattr(dialogs, "show_error", lambda parent, title, message: shown.errors.append((title, message)))
    monkeypatch.setattr(dialogs, "show_help", lambda parent, title, html: shown.others.append(("help", title)))
    monkeypatch.setattr(dialogs, "ask_save_changes",
                        lambda parent, action: shown.others.append(("ask", action)) or "cancel")
    for name in ("open_path", "save_path"):
        monkeypatch.setattr(dialogs, name, lambda parent, title, folder, file_filter, name=name:
                            shown.others.append((name, title)) or "")
    yield shown
    assert shown.errors_expected or not shown.errors, f"unexpected error dialogs: {shown.errors}"


@pytest.fixture
def errors(dialogs_shown):
    """The error dialogs a test expects, recorded instead of shown."""
    dialogs_shown.errors_expected = True
    return dialogs_shown.errors


def _wait(qapp, condition, timeout_ms: int) -> None:
    from pytestqt.qtbot import QtBot

    QtBot(qapp).waitUntil(condition, timeout=timeout_ms)


def _frame(qtbot, window) -> np.ndarray:
    """Ask for a new full frame (once the view rests) and return it as an array once shown."""
    qtbot.waitUntil(lambda: not window.view.previewing, timeout=60_000)
    serial = window.view.request()
    qtbot.waitUntil(lambda: window.view.shown_serial >= serial, timeout=60_000)
    return _array(window.view.image)


def _array(image) -> np.ndarray:
    """A QImage's rows of bytes as an array [H, bytes per line]."""
    image = image.convertToFormat(image.Format.Format_RGB888)
    # Copied: the array would otherwise point into the converted QImage, freed when this returns (and its
    # memory reused by the next conversion, so two frames read alike).
    return np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine()).copy()


def _place(qtbot, model, start) -> list:
    """Run ``start`` (run_placement or place_all) to its end; the placementEnded arguments."""
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS) as ended:
        assert start() is not None
    return ended.args


def _names(window) -> list[str]:
    return [window.actors.table.item(row, 0).text() for row in range(window.actors.table.rowCount())]


def _seated_pelvis(actor) -> np.ndarray:
    return transform_points(actor.prepared.body.joints[-1, 0], actor.transform)


# --- opening, the view ------------------------------------------------------------------------------


def test_window_opens_the_demo_with_one_actor(qtbot, tmp_path):
    settings = QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat)
    main = MainWindow(settings=settings)
    try:
        main.show()
        model = main.model
        model.open_scene(DEMO_SCENE)
        model.add_clip(DEMO_CLIP)  # what `paak-studio SCENE CLIP` does
        assert not model.placer.started  # its imports would take a core from the first frames
        qtbot.waitUntil(lambda: model.scene is not None and model.prepared is not None, timeout=LOAD_MS)
        qtbot.waitUntil(lambda: main.view.shown is not None and main.view.shown.scene is not None, timeout=LOAD_MS)
        qtbot.waitUntil(lambda: model.placer.started, timeout=5_000)  # once the room is drawn
        assert Path(model.session.scene_path) == DEMO_SCENE and len(model.session.actors) == 1
        actor = model.actor
        assert actor is model.session.actors[0] and Path(actor.clip_path) == DEMO_CLIP and actor.name == "sit_down"
        assert model.frames == 86 and model.used.shape == (86,) and model.timeline_frames == 86
        assert "living_room.glb" in main.windowTitle() and not model.modified
        assert len(main.curves.used.yData) == 86 and len(main.curves.lines["K_g"].yData) == 86
        assert main.timeline.slider.maximum() == 85
        assert _names(main) == ["sit_down"] and main.actors.table.currentRow() == 0
    finally:
        main.shutdown()
        main.deleteLater()


def test_an_unplaced_actor_stands_on_the_floor_in_the_room(window):
    model = window.model
    assert not model.actor.placed
    transform = model.display_transform()
    feet = transform_points(model.prepared.body.joints[0, [7, 8]], transform)  # the ankles of the first frame
    scene = model.scene
    low, high = scene.mesh.vertices.min(axis=0), scene.mesh.vertices.max(axis=0)
    assert (feet[:, :2] > low[:2]).all() and (feet[:, :2] < high[:2]).all()  # inside the room, not at its origin
    assert np.isfinite(scene.floor_height_at(feet[:, :2])).all()


def test_view_renders_and_changes_when_orbiting(qtbot, window):
    before = _frame(qtbot, window)
    assert before.std() > 10, "blank image"
    window.view.set_camera(window.view.camera.orbited(60, 10))
    after = _frame(qtbot, window)
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 2


def test_a_drag_draws_previews_then_the_full_frame_once_the_hand_rests(qtbot, window):
    view = window.view
    _frame(qtbot, window)
    shown = []
    view.frameShown.connect(lambda serial: shown.append((view.shown.request, view.image.copy())))
    centre = QPoint(view.width() // 2, view.height() // 2)
    _drag(view, centre, centre + QPoint(120, 30), Qt.KeyboardModifier.NoModifier)
    camera = view.camera
    qtbot.waitUntil(lambda: bool(shown) and not shown[-1][0].preview, timeout=60_000)
    previews = [image.size().toTuple() for request, image in shown if request.preview]
    assert previews and set(previews) == {preview_size(view.render_size())}, "no preview while the camera moved"
    rested, image = shown[-1]
    assert rested.camera == camera and image.size().toTuple() == view.render_size()  # the final camera, full size
    at_rest = _pixels(window, _frame(qtbot, window)).astype(int)  # a full frame asked for with the view at rest
    assert np.abs(_pixels(window, _array(image)) - at_rest).mean() < 0.5


def test_a_preview_is_smaller_in_the_full_frames_colours(qtbot, window):
    from app import geometry
    from app.pipes import send_large, start_child, stop_child
    from app.render_process import serve

    state = window.view.state()
    process, connection = start_child(serve, "paak-test-render")
    try:
        send_large(connection, ("scene", geometry.SceneArrays.of(state.scene)))
        for key, (body, interactions) in state.bodies.items():
            send_large(connection, ("body", key, geometry.BodyArrays.of(body, interactions)))
        images = []
        for preview in (False, True):
            connection.send(("render", dataclasses.replace(state.request, preview=preview)))
            images.append(connection.recv())
    finally:
        stop_child(process, connection)
    full, preview = images
    width, height = preview_size(state.request.size)
    assert preview.shape == (height, width, 3) and full.shape == (*state.request.size[::-1], 3)
    step = full.shape[1] // width
    shrunk = full[:height * step, :width * step].reshape(height, step, width, step, 3).mean(axis=(1, 3))
    # Not encoded to sRGB the preview is 15 or more levels off on average (darker, more saturated).
    assert np.abs(preview - shrunk).mean() < 6


def test_a_preview_is_encoded_to_srgb_and_given_the_full_frames_background():
    linear = np.linspace(0, 1, 64)
    preview = np.round(255 * np.stack([linear, linear[::-1], np.full(64, 0.2)], axis=-1)).astype(np.uint8)[None]
    preview = np.concatenate([preview, np.broadcast_to(RAW_BACKGROUND, (1, 64, 3))])  # a row of background
    full_bg = np.array([228, 229, 230], np.uint8)
    full = np.repeat(np.repeat(np.concatenate([np.zeros((1, 64, 3), np.uint8), np.broadcast_to(full_bg, (1, 64, 3))]),
                               2, axis=0), 2, axis=1)
    assert (full_background(full, preview) == full_bg).all()
    toned = in_full_colours(preview, full_bg)
    assert (toned[1] == full_bg).all()
    encoded = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    assert np.abs(toned[0, :, 0] - 255 * encoded).max() <= 2.5  # the sRGB curve (rounded twice)
    assert toned[0, 32, 0] > preview[0, 32, 0] + 40  # mid-tones brighter, as post-processing draws them


def test_camera_pan_zoom_fit():
    camera = OrbitCamera(target=(0, 0, 0), distance=5)
    assert np.isclose(np.linalg.norm(camera.eye), 5)
    assert camera.zoomed(0.5).distance == 2.5
    assert camera.orbited(0, 200).elevation <= 89
    assert not np.allclose(camera.panned(0.1, 0).target, camera.target)
    fitted = camera.fitted(np.zeros(3), np.array([4.0, 4.0, 2.0]))
    assert np.allclose(fitted.target, (2, 2, 1)) and fitted.distance > 3
    eye, direction = camera.ray(0.0, 0.0, 1.5)  # the middle of the image: straight at the target
    assert np.allclose(eye + camera.distance * direction, camera.target)
    point = np.array([0.7, -0.4, 1.1])
    x, y = camera.project(point, 1.5)
    eye, direction = camera.ray(x, y, 1.5)
    assert np.allclose(np.cross(point - eye, direction), 0, atol=1e-9)  # the pixel's ray passes through the point


def test_walls_between_camera_and_body_are_cut_away():
    wall = np.array([[2.0, -1.0, 0.0], [2.2, 1.0, 2.5]])
    assert sight_blocked(wall, np.array([5.0, 0.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    assert not sight_blocked(wall, np.array([-5.0, 0.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    # The body being searched stands behind the wall while the camera looks elsewhere: the wall is still cut.
    camera = OrbitCamera(target=(6.0, 0.0, 1.0), distance=4.0, elevation=0.0, azimuth=0.0)
    eye = camera.eye
    assert not sight_blocked(wall, eye, sight_targets(camera))
    assert sight_blocked(wall, eye, sight_targets(camera, np.array([[0.0, 0.0, 1.0]])))


# --- placement of one actor ---------------------------------------------------------------------------


def test_placement_runs_in_worker_with_live_seeds(qtbot, window):
    model = window.model
    ticks, progress, live = [], [], []
    timer = QTimer(interval=20, timeout=lambda: ticks.append(1))
    model.placementProgress.connect(progress.append)
    model.liveChanged.connect(lambda: model.live is not None and live.append(model.live))
    _frame(qtbot, window)  # none asked for before the search
    live_frames = []  # whether each frame drawn during the search was a preview
    window.view.frameShown.connect(lambda serial: model.placing
                                   and live_frames.append(window.view.shown.request.preview))
    timer.start()
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS) as ended:
        assert model.run_placement() is not None
        assert model.placing and model.placing_actor is model.actor
    timer.stop()
    assert ended.args == [True]
    assert len(ticks) > 10, "the event loop stalled during the search"
    assert progress and {p.phase for p in progress} == {"score", "refine"}
    assert live and live[0].transform.shape == (4, 4)
    assert len(model.candidates) == model.config.seeds and model.chosen == 0 and model.actor.placed
    assert model.metrics is not None and 0 <= model.metrics.non_collision <= 1
    assert window.panel.candidates.count() == len(model.candidates)
    assert window.actors.table.item(0, 3).text().startswith("E ")
    frame = _frame(qtbot, window)
    assert frame.std() > 10
    assert live_frames and all(live_frames), "a live seed was drawn at full cost"


def test_cancel_stops_the_search(qtbot, window):
    model = window.model
    model.actor.candidates, model.actor.chosen = [Candidate(np.array([1.0, 2.0, 0.0]), 0.5, 3.0)], 0
    before = list(model.candidates)
    with qtbot.waitSignal(model.placementEnded, timeout=60_000) as ended:
        window.panel.run_button.click()
        assert window.panel.cancel_button.isEnabled()
        window.panel.cancel_button.click()
    assert ended.args == [False] and not model.placing and model.live is None
    assert model.candidates == before


def test_placement_process_reports_a_failure_and_serves_the_next_run(window):
    model = window.model
    settings = Config(**QUICK).search_settings()
    wrong = with_overrides(model.weights, np.ones(model.frames + 5))  # one weight per frame is required
    with pytest.raises(Exception, match="5|frame|shape|size"):
        model.placer.place(model.scene, model.prepared, wrong, settings, lambda progress: None, lambda: False)
    reports = []
    outcome = model.placer.place(model.scene, model.prepared, model.weights, settings, reports.append, lambda: False)
    assert reports and len(outcome.result.candidates) == settings.seeds
    assert np.allclose(outcome.result.best.transform[3], [0, 0, 0, 1])


def test_nudge_moves_the_placed_body_undoably_and_refine_from_here_settles_it(qtbot, placed_window):
    model, panel = placed_window.model, placed_window.panel
    seated = model.actor.candidates[0]
    with qtbot.waitSignal(model.metricsChanged, timeout=60_000, check_params_cb=lambda: model.metrics is not None):
        assert model.nudge(dx=0.1)  # Alt+Right twice
    moved = model.actor.candidates[model.actor.chosen]
    assert np.allclose(moved.translation[:2] - seated.translation[:2], [0.1, 0.0], atol=1e-9)
    assert not np.isfinite(moved.energy) and "moved by hand" in panel.candidates.item(model.actor.chosen).text()
    assert model.nudge(turn_deg=5.0) and model.undo_stack.undoText() == "Move sit_down"
    model.undo_stack.undo()
    model.undo_stack.undo()
    assert model.actor.candidates[0] is seated  # back where the search put it
    model.undo_stack.redo()
    ended = _place(qtbot, model, model.refine_from_here)
    refined = model.actor.candidates[0]
    assert ended == [True] and model.actor.chosen == 0 and np.isfinite(refined.energy)
    # Slid back towards the seat, though only 10 quick iterations: the 10 cm push undone along x.
    assert abs(refined.translation[0] - seated.translation[0]) < 0.05
    assert np.linalg.norm(refined.translation[:2] - seated.translation[:2]) < 0.1


def test_place_on_a_picked_sofa_keeps_the_body_there(qtbot, window):
    model = window.model
    entries = {action.text(): action for action in window.place_on_menu.actions()}
    assert "sofa (sofa)" in entries and "armchair (chair)" in entries and not any("wall" in t for t in entries)
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS):
        entries["sofa (sofa)"].trigger()
    x_min, y_min, x_max, y_max = model.scene.mesh.object_region(model.scene.mesh.object_names.index("sofa"))
    pelvis = transform_points(model.prepared.body.joints[-1, 0], model.actor.transform)  # seated, last frame
    assert x_min <= pelvis[0] <= x_max and y_min <= pelvis[1] <= y_max


def _at(view, point) -> QPoint:
    """The widget pixel where a world point shows in the view."""
    rect = view.image_rect()
    x, y = view.camera.project(np.asarray(point, float), rect.width() / rect.height())
    return QPoint(round(rect.x() + (x + 1) / 2 * rect.width()), round(rect.y() + (1 - y) / 2 * rect.height()))


def _pixels(window, frame: np.ndarray) -> np.ndarray:
    """A frame from ``_frame`` as [H, W, 3] RGB."""
    width = window.view.image.width()
    return frame[:, :3 * width].reshape(frame.shape[0], width, 3)


def _yellow(pixels: np.ndarray) -> np.ndarray:
    """Where a frame [H, W, 3] shows the picked furniture's outline colour."""
    return (pixels[..., 0] > 200) & (pixels[..., 1] > 160) & (pixels[..., 2] < 60)


def _mouse(view, kind, at: QPoint, button=Qt.MouseButton.LeftButton, modifiers=Qt.KeyboardModifier.NoModifier):
    """A mouse event sent straight to the view (a press, move or release at a widget pixel)."""
    from PySide6.QtGui import QMouseEvent

    position = QPointF(at)
    buttons = Qt.MouseButton.NoButton if kind == QEvent.Type.MouseButtonRelease else button
    QApplication.sendEvent(view, QMouseEvent(kind, position, QPointF(view.mapToGlobal(at)), button, buttons,
                                             modifiers))


def _drag(view, start: QPoint, end: QPoint, modifiers, steps: int = 6) -> None:
    _mouse(view, QEvent.Type.MouseButtonPress, start, modifiers=modifiers)
    for step in range(1, steps + 1):
        _mouse(view, QEvent.Type.MouseMove, start + (end - start) * step / steps, modifiers=modifiers)
    _mouse(view, QEvent.Type.MouseButtonRelease, end, modifiers=modifiers)


def _top_of(mesh, name: str) -> np.ndarray:
    """The middle of an object's top, in the world."""
    corners = mesh.vertices[mesh.object_faces(mesh.object_names.index(name)).reshape(-1)]
    return np.array([*(corners.min(axis=0)[:2] + corners.max(axis=0)[:2]) / 2, corners[:, 2].max() - 0.02])


def _look_down_at(qtbot, window, point) -> None:
    """The camera high above a point, looking at it, and a frame of that shown (the walls cut away)."""
    window.view.set_camera(OrbitCamera(target=tuple(point), distance=4.0, azimuth=-90.0, elevation=70.0))
    _frame(qtbot, window)


def test_a_click_picks_furniture_and_place_here_puts_the_body_on_it(qtbot, window):
    model, view = window.model, window.view
    mesh = model.scene.mesh
    sofa = mesh.object_names.index("sofa")
    _look_down_at(qtbot, window, _top_of(mesh, "sofa"))
    before = _frame(qtbot, window)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=_at(view, _top_of(mesh, "sofa")))
    assert model.picked == sofa and model.picked_name() == "sofa (sofa)"
    assert "Picked sofa (sofa)" in window.statusBar().currentMessage()
    outlined = _pixels(window, _frame(qtbot, window))
    assert _yellow(outlined).sum() > 50 and not _yellow(_pixels(window, before)).any()  # the picked sofa outlined
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=_at(view, [1.05, 2.2, 0.0]))
    assert model.picked is None  # the floor is not furniture
    _mouse(view, QEvent.Type.MouseButtonPress, _at(view, _top_of(mesh, "sofa")), Qt.MouseButton.RightButton)
    _mouse(view, QEvent.Type.MouseButtonRelease, _at(view, _top_of(mesh, "sofa")), Qt.MouseButton.RightButton)
    qtbot.waitUntil(window.context_menu.isVisible)
    assert model.picked == sofa and window.place_here_action in window.context_menu.actions()
    assert window.place_here_action.isEnabled()
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS) as ended:
        window.place_here_action.trigger()
    window.context_menu.hide()
    x_min, y_min, x_max, y_max = mesh.object_region(sofa)
    pelvis = _seated_pelvis(model.actor)
    assert ended.args == [True] and x_min <= pelvis[0] <= x_max and y_min <= pelvis[1] <= y_max


def test_a_wall_cut_away_is_seen_through_when_picking(qtbot, window):
    model, view = window.model, window.view
    mesh = model.scene.mesh
    corners = mesh.vertices[mesh.object_faces(mesh.object_names.index("armchair")).reshape(-1)]
    armchair = (corners.min(axis=0) + corners.max(axis=0)) / 2
    # From outside the room, low, through the wall nearest the armchair: the view cuts that wall away.
    view.set_camera(OrbitCamera(target=tuple(armchair), distance=7.0, azimuth=90.0, elevation=15.0))
    _frame(qtbot, window)
    assert view.pick_at(QPointF(_at(view, armchair))) == mesh.object_names.index("armchair")
    view.set_options(cutaway_walls=False)
    try:
        picked = view.pick_at(QPointF(_at(view, armchair)))
        assert picked is None  # a wall in the way, and walls are not picked
    finally:
        view.set_options(cutaway_walls=True)


def test_excluded_furniture_and_a_drawn_floor_area_are_kept_clear(qtbot, placed_window, errors, tmp_path):
    model, view = placed_window.model, placed_window.view
    mesh = model.scene.mesh
    armchair = mesh.object_names.index("armchair")
    x_min, y_min, x_max, y_max = mesh.object_region(armchair, margin=0.0)
    assert x_min <= _seated_pelvis(model.actor)[0] <= x_max  # the open search sat in the armchair
    model.set_picked(armchair)
    placed_window.exclude_action.trigger()
    assert model.session.exclude == [mesh.object_region(armchair, 0.1)] and model.modified
    assert placed_window.clear_exclusions_action.isEnabled()
    assert model.placement_stale(model.actor) and "excluded areas changed" in placed_window.panel.status.text()
    assert _place(qtbot, model, model.run_placement) == [True]
    assert not model.placement_stale(model.actor) and "out of date" not in placed_window.panel.status.text()
    points = transform_points(model.prepared.body.vertices.reshape(-1, 3), model.actor.transform)
    inside = (points[:, 0] >= x_min) & (points[:, 0] <= x_max) & (points[:, 1] >= y_min) & (points[:, 1] <= y_max)
    assert not inside.any() and errors == []
    assert model.save_project(tmp_path / "aside.paak.json")
    assert read_project(tmp_path / "aside.paak.json").exclude == model.session.exclude  # kept with the project
    model.undo_stack.undo()
    assert model.session.exclude == []
    # Ctrl+Shift+drag on the floor: a rectangle kept clear, drawn in red while dragged and after.
    floor = _top_of(mesh, "coffee_table")
    floor[2] = 0.0
    _look_down_at(qtbot, placed_window, floor)
    modifiers = Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier
    _drag(view, _at(view, floor - [0.5, 0.3, 0]), _at(view, floor + [0.5, 0.3, 0]), modifiers)
    (area,) = model.session.exclude
    assert np.allclose(area, (*(floor[:2] - [0.5, 0.3]), *(floor[:2] + [0.5, 0.3])), atol=0.03)
    red = _pixels(placed_window, _frame(qtbot, placed_window))
    assert ((red[..., 0].astype(int) - red[..., 1] > 100) & (red[..., 1] < 120)).sum() > 50
    model.clear_exclusions()
    assert model.session.exclude == []
    placed_window.clear_exclusions_action.trigger()  # nothing to clear: no undo step
    assert model.undo_stack.undoText() == "Clear excluded areas"
    model.set_picked(None)
    assert not placed_window.exclude_action.isEnabled() and not placed_window.place_here_action.isEnabled()
    assert not model.exclude_picked()
    assert errors == [("Cannot exclude", "pick a piece of furniture first: click it in the view")]


def test_ctrl_drag_moves_the_placed_body_on_the_floor_and_ctrl_wheel_turns_it(qtbot, placed_window):
    from PySide6.QtGui import QWheelEvent

    model, view = placed_window.model, placed_window.view
    seated = model.actor.candidates[0]
    grab = transform_points(model.prepared.body.joints[-1, 0], seated.transform)
    grab[2] = seated.translation[2] + model.prepared.interactions.floor_height  # the body's floor under its pelvis
    _look_down_at(qtbot, placed_window, grab)
    target = grab + [0.4, -0.3, 0.0]
    with qtbot.waitSignal(model.metricsChanged, timeout=60_000, check_params_cb=lambda: model.metrics is not None):
        _drag(view, _at(view, grab), _at(view, target), Qt.KeyboardModifier.ControlModifier)
    moved = model.actor.candidates[0]
    assert np.allclose(moved.translation[:2] - seated.translation[:2], [0.4, -0.3], atol=0.03)
    assert np.isclose(moved.yaw, seated.yaw) and "moved by hand" in placed_window.panel.candidates.item(0).text()
    assert placed_window.actors.table.item(0, 3).text() == "moved by hand"  # not "E nan"
    assert model.undo_stack.undoText() == "Move sit_down"
    at = _at(view, target)
    for _ in range(2):  # two notches of one turn
        QApplication.sendEvent(view, QWheelEvent(QPointF(at), QPointF(view.mapToGlobal(at)), QPoint(), QPoint(0, 120),
                                                 Qt.MouseButton.NoButton, Qt.KeyboardModifier.ControlModifier,
                                                 Qt.ScrollPhase.NoScrollPhase, False))
    turned = model.actor.candidates[0]
    assert np.isclose(np.degrees(turned.yaw - seated.yaw) % 360, 10.0)
    model.undo_stack.undo()  # the turn, one step
    assert model.actor.candidates[0] is moved
    model.undo_stack.undo()  # the whole drag, one step
    assert model.actor.candidates[0] is seated


def test_choosing_a_candidate_updates_metrics(qtbot, placed_window):
    model = placed_window.model
    placed_window.panel.candidates.setCurrentRow(1)
    assert model.chosen == 1 and np.allclose(model.display_transform(), model.candidates[1].transform)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)
    placed_window.panel.candidates.setCurrentRow(0)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)


def test_metrics_panel_shows_pass_through_and_warns(window):
    model = window.model
    model.actor.metrics = Metrics(non_collision=0.97, contact=1.0, semantic_match=0.9, foot_floor=1.0,
                                  pass_through=0.25)
    model.metricsChanged.emit()
    text = window.panel.metrics.text()
    assert "Pass-through: 0.250" in text and "passes through furniture in 25% of the frames" in text
    assert "inside furniture" in text  # non-collision 0.97 is doubtful too
    model.actor.metrics = dataclasses.replace(model.metrics, pass_through=0.0, non_collision=0.999)
    model.metricsChanged.emit()
    assert "Pass-through: 0.000" in window.panel.metrics.text() and "⚠" not in window.panel.metrics.text()
    model.actor.metrics = dataclasses.replace(model.metrics, foot_floor=0.5, semantic_match=0.3)
    model.metricsChanged.emit()
    text = window.panel.metrics.text()
    assert "feet are off the floor" in text and "right kind of furniture" in text and "Run again" in text


def test_each_candidate_is_measured_and_a_doubtful_one_is_marked_in_the_list(qtbot, placed_window):
    model, listing = placed_window.model, placed_window.panel.candidates
    qtbot.waitUntil(lambda: all(model.candidate_metrics(c) is not None for c in model.candidates), timeout=120_000)
    assert listing.count() == len(model.candidates)
    assert all(listing.item(i).toolTip() for i in range(listing.count()))
    shown = model.candidate_metrics(model.candidates[2])
    model._keep_metrics(model.actor, model.candidates[2], dataclasses.replace(shown, pass_through=0.3))
    item = listing.item(2)
    assert item.text().startswith("⚠ 3.") and "passes through furniture in 30% of the frames" in item.toolTip()
    clean = next(i for i in range(listing.count()) if not doubts(model.candidate_metrics(model.candidates[i])))
    assert not listing.item(clean).text().startswith("⚠") and "No doubts" in listing.item(clean).toolTip()


def test_a_result_for_replaced_inputs_is_dropped(qtbot, window):
    model = window.model
    before = list(model.candidates)
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS) as ended:
        model.run_placement()
        model.actor.prepared = dataclasses.replace(model.actor.prepared)  # another clip came in meanwhile
    assert ended.args == [False] and model.candidates == before


# --- weights ---------------------------------------------------------------------------------------


def test_pin_changes_weights_and_undo_restores(window):
    model = window.model
    original = model.used.copy()
    frame = int(original.argmin())
    window.curves.box.clicked.emit(float(frame))  # a click on the curves at that frame
    assert model.used[frame] == max(1.0, original.max()) and model.edited
    model.undo_stack.undo()
    assert np.array_equal(model.used, original) and not model.edited
    model.undo_stack.redo()
    assert model.used[frame] == max(1.0, original.max())


def test_drag_is_one_undo_step_and_range_zero_and_reset(window, errors):
    model = window.model
    original = model.used.copy()
    for value in (0.2, 0.4, 0.6):
        window.curves.box.dragged.emit(3.0, value, 77)
    assert model.used[3] == pytest.approx(0.6)
    model.undo_stack.undo()
    assert np.array_equal(model.used, original)
    window.curves.select(10, 20)
    assert window.curves.zero_selection()
    assert not model.used[10:21].any() and model.used[21] == original[21]
    assert window.curves.selection() is None  # the band goes once its frames are zeroed
    window.curves.select(30, 40)
    window.curves.box.clicked.emit(50.0)  # a click elsewhere pins that frame and drops the band
    assert window.curves.selection() is None and model.used[50] >= 1
    model.zero_range(0, model.frames - 1)  # refused: nothing would count
    assert errors and model.used[21] == original[21]
    assert model.reset_weights() and np.array_equal(model.used, model.weights.used)


def test_a_placement_searched_with_other_settings_is_marked_out_of_date(qtbot, placed_window):
    model, panel = placed_window.model, placed_window.panel
    assert model.actor.placed and not model.actor.placement_stale and "placed" in panel.status.text()
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(method="geometric")
    assert model.actor.placement_stale and "out of date" in panel.status.text()
    model.undo_stack.undo()  # the settings it was searched with again
    assert not model.actor.placement_stale and "out of date" not in panel.status.text()
    model.pin_frame(3)  # an edited weight makes it stale too
    assert model.actor.placement_stale
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        placed_window.open_path(str(WALK))  # a new actor: its own state, not the last run's "Done"
    assert panel.status.text() == "walk: not placed yet" and panel.progress.value() == 0


def test_method_and_lambdas_change_weights_undoably(qtbot, window):
    model = window.model
    assert model.config.method == "active"  # the core's default
    original, original_K_g = model.used.copy(), model.weights.K_g.copy()
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(lambda_m=0.0)  # K_g changes, and with it W_d (its gradient target) and K_a
    expected = geometric_weights(model.prepared.interactions.class_labels, model.prepared.body.joints[:, 0],
                                 lambda_m=0.0)
    assert np.allclose(model.weights.K_g, expected.K_g) and not np.allclose(model.weights.K_g, original_K_g)
    assert not np.array_equal(model.used, original) and np.allclose(model.used, model.weights.K_a)
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(method="geometric")
    assert np.allclose(model.used, expected.K_g)
    model.undo_stack.undo()  # back to active weights with lambda_m 0: the method and its curves come back too
    assert model.config.method == "active" and model.weights.method == "active"
    assert window.panel.method.currentText() == "active"
    model.undo_stack.undo()
    assert np.array_equal(model.used, original) and model.config.lambda_m == 0.2
    assert np.allclose(model.weights.K_g, original_K_g) and not model.edited
    model.undo_stack.redo()
    assert model.config.lambda_m == 0.0 and np.allclose(model.weights.K_g, expected.K_g)


def test_only_the_latest_weighing_counts(qtbot, window):
    model = window.model
    model.set_config(lambda_m=0.0)
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(lambda_m=0.2)  # started last: its result is the one kept, whatever finishes first
    qtbot.waitUntil(lambda: not model.busy(TaskKind.WEIGH), timeout=30_000)
    expected = geometric_weights(model.prepared.interactions.class_labels, model.prepared.body.joints[:, 0])
    assert np.allclose(model.weights.K_g, expected.K_g)
    qtbot.waitUntil(lambda: not window.task_bar.isVisible(), timeout=5_000)  # hidden once nothing runs


# --- actors ----------------------------------------------------------------------------------------


def test_adding_a_clip_adds_a_selected_actor_undoably(qtbot, window):
    model = window.model
    first = model.actor
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        window.open_path(str(WALK))  # File > Add Clip, drag and drop and recent files come here
    assert [a.name for a in model.session.actors] == ["sit_down", "walk"] and _names(window) == ["sit_down", "walk"]
    walk = model.actor
    assert walk.name == "walk" and walk.frames == 82 and walk.colour != first.colour and not walk.placed
    assert window.actors.table.currentRow() == 1 and len(window.curves.used.yData) == 82
    assert walk.config == Config(**QUICK)  # the settings in use when it was added
    assert model.timeline_frames == 86
    model.select(first)
    assert model.frames == 86 and len(window.curves.used.yData) == 86 and window.actors.table.currentRow() == 0
    window.actors.table.setCurrentCell(1, 0)  # selecting a row selects the actor
    assert model.actor is walk
    model.undo_stack.undo()
    assert model.session.actors == [first] and model.actor is first and _names(window) == ["sit_down"]
    model.undo_stack.redo()
    assert model.session.actors == [first, walk] and model.actor is walk


def test_a_dropped_bvh_recording_becomes_an_actor(qtbot, window):
    """The CMU recording dropped on the window: a BVH clip is an actor like any other (issue 12)."""
    from PySide6.QtCore import QMimeData, QPointF, QUrl
    from PySide6.QtGui import QDropEvent

    assert "*.bvh" in dialogs.CLIP_FILTER
    data = QMimeData()
    data.setUrls([QUrl.fromLocalFile(str(CMU_WALK))])
    drop = QDropEvent(QPointF(10, 10), Qt.DropAction.CopyAction, data, Qt.MouseButton.NoButton,
                      Qt.KeyboardModifier.NoModifier)
    with qtbot.waitSignal(window.model.actorsChanged, timeout=LOAD_MS):
        window.dropEvent(drop)
    actor = window.model.actor
    assert actor.name == CMU_WALK.stem and actor.frames == 312 and _names(window)[-1] == CMU_WALK.stem


def test_duplicate_rename_lock_start_and_remove_are_undoable(qtbot, window, errors):
    model, panel = window.model, window.actors
    first = model.actor
    panel.duplicate_button.click()
    copy = model.actor
    assert model.session.actors == [first, copy] and copy.name == "sit_down 2" and copy.colour != first.colour
    assert copy.prepared is first.prepared and np.array_equal(copy.weights_in_use(), first.weights_in_use())

    panel.table.item(1, 0).setText("guest")  # renamed in place
    assert copy.name == "guest" and _names(window) == ["sit_down", "guest"]
    assert model.rename_actor(copy, "sit_down") and copy.name == "sit_down 2"  # names stay distinct
    assert not model.rename_actor(copy, "  ") and errors and copy.name == "sit_down 2"
    model.undo_stack.undo()
    assert copy.name == "guest"
    model.undo_stack.undo()
    assert copy.name == "sit_down 2" and _names(window) == ["sit_down", "sit_down 2"]
    model.undo_stack.redo()
    assert copy.name == "guest"

    panel.table.item(1, 1).setCheckState(Qt.CheckState.Checked)
    assert copy.locked and model.session.placement_order() == [first]
    model.undo_stack.undo()
    assert not copy.locked and panel.table.item(1, 1).checkState() == Qt.CheckState.Unchecked
    model.undo_stack.redo()
    assert copy.locked

    model.select(copy)
    panel.start.setValue(30)
    assert copy.start_frame == 30 and panel.table.item(1, 2).text() == "30" and model.timeline_frames == 116
    model.undo_stack.undo()
    assert copy.start_frame == 0 and panel.start.value() == 0 and model.timeline_frames == 86
    model.undo_stack.redo()

    model.select(first)  # undo selects the actor it changes
    model.undo_stack.undo()
    assert copy.start_frame == 0 and model.actor is copy
    model.undo_stack.redo()

    panel.remove_button.click()
    assert model.session.actors == [first] and model.actor is first and _names(window) == ["sit_down"]
    model.undo_stack.undo()
    assert model.session.actors == [first, copy] and model.actor is copy
    assert copy.name == "guest" and copy.locked and copy.start_frame == 30
    model.undo_stack.redo()
    assert model.session.actors == [first]
    while model.undo_stack.canUndo():  # back to where the test started
        model.undo_stack.undo()
    assert model.session.actors == [first] and model.modified


def test_selecting_an_actor_shows_its_weights_candidates_and_metrics(placed_window):
    model, panel = placed_window.model, placed_window.panel
    first = model.actor
    copy = model.duplicate_actor()
    assert model.actor is copy and panel.candidates.count() == 0 and "No placement" in panel.metrics.text()
    model.pin_frame(3)
    assert copy.used is not None and first.used is None
    model.select(first)
    assert panel.candidates.count() == len(first.candidates) and "Non-collision" in panel.metrics.text()
    assert not np.array_equal(placed_window.curves.used.yData, copy.weights_in_use())
    model.set_config(seeds=4)
    assert first.config.seeds == 4 and copy.config.seeds == Config().seeds
    model.select(copy)
    assert panel.seeds.value() == copy.config.seeds
    model.undo_stack.undo()  # the pin on the copy
    assert copy.used is None


def test_the_frame_counter_and_the_curve_cursor_number_frames_alike(window):
    window.model.set_frame(49)
    assert window.timeline.label.text().startswith(f"frame 49 / {window.model.timeline_frames - 1} ")
    assert window.curves.cursor.value() == 49


def test_timeline_spans_every_actor_and_plays_them_together(qtbot, placed_window):
    model, view = placed_window.model, placed_window.view
    first = model.actor
    model.touch_ups.set_enabled(first, False)  # both actors show the clip as recorded: one body between them
    copy = model.duplicate_actor()
    model.set_start_frame(copy, 40)
    assert model.timeline_frames == 40 + 86 and placed_window.timeline.slider.maximum() == 125
    model.set_frame(100)
    assert first.clip_frame(100) == 85 and copy.clip_frame(100) == 60
    request = view.state().request
    assert [a.frame for a in request.actors] == [85, 60]
    assert [a.colour for a in request.actors] == [first.colour, copy.colour]
    assert request.selected == 1 and placed_window.curves.cursor.value() == 60
    assert np.allclose(request.actors[0].transform, first.transform)
    assert len(view.state().bodies) == 1  # one body for actors of one clip: sent to the render process once
    frames = []
    model.frameChanged.connect(frames.append)
    model.set_frame(model.timeline_frames - 2)
    placed_window.timeline.set_playing(True)
    qtbot.waitUntil(lambda: len(frames) >= 3, timeout=10_000)
    placed_window.timeline.set_playing(False)
    assert frames[1:3] == [model.timeline_frames - 1, 0]  # the whole timeline, looping
    assert _frame(qtbot, placed_window).std() > 10


def test_playback_draws_previews_and_a_full_frame_when_it_stops(qtbot, placed_window):
    model, view = placed_window.model, placed_window.view
    _frame(qtbot, placed_window)
    shown = []
    view.frameShown.connect(lambda serial: shown.append(view.shown.request))
    placed_window.timeline.set_playing(True)
    qtbot.waitUntil(lambda: len({request.actors[0].frame for request in shown}) >= 3, timeout=60_000)
    placed_window.timeline.set_playing(False)
    assert all(request.preview for request in shown)
    stopped = model.frame
    qtbot.waitUntil(lambda: not shown[-1].preview, timeout=60_000)
    assert shown[-1].actors[0].frame == model.actor.clip_frame(stopped)


def test_second_actor_is_placed_clear_of_the_first(qtbot, placed_window):
    model = placed_window.model
    first = model.actor
    second = model.duplicate_actor()
    assert _place(qtbot, model, model.run_placement) == [True]
    assert first.placed and second.placed and model.last_placed == [second]
    assert np.linalg.norm(_seated_pelvis(first)[:2] - _seated_pelvis(second)[:2]) > 0.4  # not one seat
    # Measured between the bodies as shown: once the second's touch-up (on by default) has arrived and the
    # measurement it starts has ended.
    qtbot.waitUntil(lambda: not second.touch_up_due and not model.busy(TaskKind.TOUCH_UP), timeout=PLACE_MS)
    qtbot.waitUntil(lambda: not model._inter_timer.isActive() and not model.busy(TaskKind.METRICS)
                    and model.inter_actor is not None, timeout=30_000)
    inter = model.session.inter_actor()
    assert inter["closest_m"] > 0 and inter["touching_frames"] == 0
    assert model.inter_actor["closest_m"] == pytest.approx(inter["closest_m"])
    assert "closest" in placed_window.actors.inter.text()


def test_place_all_places_every_unlocked_actor_in_turn(qtbot, window):
    model, panel = window.model, window.actors
    sitter = model.actor
    model.duplicate_actor()
    locked = model.duplicate_actor()
    locked.candidates, locked.chosen = [Candidate(np.array([0.5, 0.5, 0.0]), 0.0, 1.0)], 0
    model.set_locked(locked, True)
    guest = model.session.actors[1]
    started, statuses = [], []
    model.placementStarted.connect(lambda: started.append(model.placing_actor))
    model.placementProgress.connect(lambda progress: statuses.append(panel.status.text()))
    with qtbot.waitSignal(model.placementEnded, timeout=PLACE_MS) as ended:
        panel.place_all_button.click()
    assert ended.args == [True]
    assert started == [sitter, guest] == model.last_placed
    assert sitter.placed and guest.placed and locked.candidates[0].energy == 1.0 and len(locked.candidates) == 1
    assert any(s.startswith("Placing 1 / 2: sit_down,") for s in statuses)
    assert any(s.startswith("Placing 2 / 2: sit_down 2,") and "Refining" in s for s in statuses)
    assert panel.status.text() == "Placed sit_down, sit_down 2" and panel.progress.value() == 1000
    inter = model.session.inter_actor()
    assert inter["closest_m"] > 0


def test_cancel_stops_place_all(qtbot, window):
    model = window.model
    copy = model.duplicate_actor()
    with qtbot.waitSignal(model.placementEnded, timeout=60_000) as ended:
        model.place_all()
        assert window.actors.cancel_button.isEnabled()
        window.actors.cancel_button.click()
    assert ended.args == [False] and not model.placing and not model.queue
    assert not model.actor.placed and not copy.placed and model.last_placed == []


def test_removing_the_actor_being_placed_stops_its_search(qtbot, window):
    model = window.model
    copy = model.duplicate_actor()
    with qtbot.waitSignal(model.placementEnded, timeout=60_000) as ended:
        model.run_placement()
        model.remove_actor(copy)
    assert ended.args == [False] and copy not in model.session.actors and not copy.placed


# --- projects and export ------------------------------------------------------------------------------


def test_project_round_trip_with_two_actors(qtbot, placed_window, tmp_path):
    model = placed_window.model
    first = model.actor
    copy = model.duplicate_actor()
    model.select(first)
    model.pin_frame(5)
    placed_window.panel.candidates.setCurrentRow(2)
    model.rename_actor(copy, "guest")
    model.set_locked(copy, True)
    model.set_start_frame(copy, 12)
    model.set_frame(40)
    saved = (first.used.copy(), [c.translation.copy() for c in first.candidates], first.chosen, first.config)
    path = tmp_path / "demo.paak.json"
    assert model.save_project(path) and not model.modified
    data = json.loads(path.read_text())
    assert data["version"] == 2 and [a["name"] for a in data["actors"]] == ["sit_down", "guest"]
    assert data["actors"][0]["weights"][5] == pytest.approx(saved[0][5]) and data["actors"][1]["weights"] is None
    assert read_project(path).actors[0].chosen == 2
    model.select(first)
    model.reset_weights()
    model.choose(0)
    model.remove_actor(copy)
    model.set_frame(0)
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        model.open_project(path)
    first, copy = model.session.actors
    assert np.allclose(first.used, saved[0]) and first.chosen == saved[2] and first.config == saved[3]
    assert all(np.allclose(a.translation, b) for a, b in zip(first.candidates, saved[1], strict=True))
    assert (copy.name, copy.locked, copy.start_frame, copy.placed) == ("guest", True, 12, False)
    assert copy.prepared is first.prepared  # one clip, posed once
    assert model.actor is first and model.frame == 40 and not model.modified and model.project_path == str(path)
    assert _names(placed_window) == ["sit_down", "guest"] and not model.undo_stack.canUndo()
    assert placed_window.windowTitle().startswith(f"{path.name} - {DEMO_SCENE.name}")  # as the command line opens it
    assert placed_window.recent_files()[0] == str(path)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)  # measured again if saved without them


def test_version_1_project_opens_as_one_actor(qtbot, window, tmp_path):
    model = window.model
    path = tmp_path / "old.paak.json"
    weights = np.linspace(0.0, 1.0, 86)
    path.write_text(json.dumps({
        "format": "paak-studio-project", "version": 1, "scene": str(DEMO_SCENE), "clip": str(DEMO_CLIP),
        "settings": {"method": "geometric", "lambda_m": 0.3, "grid_step": 0.4},
        "weights": weights.tolist(),
        "placement": {"candidates": [{"translation": [3.0, 3.9, 0.0], "yaw": 4.7, "energy": 600.0},
                                     {"translation": [1.0, 3.7, 0.0], "yaw": 0.0, "energy": 900.0}], "chosen": 1},
        "frame": 30}))
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        model.open_project(path)
    assert len(model.session.actors) == 1 and model.actor.name == "sit_down" and model.frame == 30
    assert model.config.method == "geometric" and model.config.lambda_m == 0.3 and model.weights.method == "geometric"
    assert np.allclose(model.used, weights) and model.chosen == 1 and len(model.candidates) == 2
    assert _names(window) == ["sit_down"] and window.panel.candidates.currentRow() == 1 and not model.modified
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)


@pytest.mark.parametrize("settings, problem", [(None, None), ({"method": "magic"}, "unknown method"),
                                               ({"grid_step": "wide"}, "malformed")])
def test_project_settings_are_checked(tmp_path, settings, problem):
    path = tmp_path / "p.paak.json"
    path.write_text(json.dumps({"format": "paak-studio-project", "version": 1, "scene": "s.glb", "clip": "c.npz",
                                "settings": settings, "weights": None, "placement": None, "frame": 0}))
    if problem is None:
        assert read_project(path).actors[0].config.method == "active"
    else:
        with pytest.raises(InputError, match=problem):
            read_project(path)


def _second_actor_at_10(model):
    """A copy of the selected actor placed at (1, 3.5) from frame 10: a populated scene to export."""
    copy = model.duplicate_actor()
    copy.candidates, copy.chosen = [Candidate(np.array([1.0, 3.5, 0.0]), 0.0, 1.0)], 0
    model.set_start_frame(copy, 10)
    return copy


@needs_validator
def test_export_with_two_actors_is_a_valid_glb(qtbot, placed_window, tmp_path):
    model = placed_window.model
    first, copy = model.actor, _second_actor_at_10(model)
    out = tmp_path / "demo.glb"
    with qtbot.waitSignal(model.exported, timeout=120_000):
        model.export_glb(out)
    report = json.loads(subprocess.run(["node", str(VALIDATOR), str(out)], check=True, capture_output=True,
                                       text=True).stdout)
    assert report["issues"]["numErrors"] == 0
    gltf = pygltflib.GLTF2().load(str(out))
    assert [a.name for a in gltf.animations] == ["populated"]
    colours = {m.name: m.pbrMetallicRoughness.baseColorFactor for m in gltf.materials}
    assert colours["sit_down_material"][:3] == pytest.approx(first.colour)
    assert colours["sit_down 2_material"][:3] == pytest.approx(copy.colour)
    times = [gltf.accessors[s.input].min[0] for s in gltf.animations[0].samplers]
    assert min(times) == 0 and max(times) == pytest.approx(10 / 30)  # the second starts 10 frames later


def test_export_usdz_from_the_file_menu_in_a_worker(qtbot, placed_window, tmp_path, monkeypatch):
    """File > Export USDZ: the two actors, each in its colour and from its start frame, written off the GUI thread
    and valid by USD's own validation."""
    pytest.importorskip("pxr", reason="needs usd-core")
    import threading

    from pxr import Usd, UsdShade, UsdSkel
    from test_usd_export import validation_issues

    import paak.io.usd_export as usd_export

    model = placed_window.model
    first, copy = model.actor, _second_actor_at_10(model)
    out = tmp_path / "demo.usdz"
    monkeypatch.setattr(dialogs, "save_path", lambda parent, title, folder, file_filter: str(out.with_suffix("")))
    writers = []
    export_usd = usd_export.export_usd
    monkeypatch.setattr(usd_export, "export_usd",
                        lambda *args: writers.append(threading.current_thread()) or export_usd(*args))
    (action,) = [a for a in placed_window.menuBar().actions()[0].menu().actions() if a.text() == "Export &USDZ..."]
    with qtbot.waitSignal(model.exported, timeout=120_000) as exported:
        action.trigger()  # the dialog's name without a suffix gets .usdz
    assert exported.args == [str(out)] and writers and writers[0] is not threading.main_thread()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.usdz"]
    assert validation_issues(out) == []
    stage = Usd.Stage.Open(str(out))
    for actor, start in ((first, 0), (copy, 10)):
        root = stage.GetPrimAtPath(f"/World/{usd_export.prim_name(actor.name, 'actor')}")
        assert root.IsA(UsdSkel.Root)
        motion = UsdSkel.Animation(root.GetChild("Motion"))
        assert motion.GetRotationsAttr().GetTimeSamples()[0] == start
        material, _ = UsdShade.MaterialBindingAPI(root.GetChild("Body")).ComputeBoundMaterial()
        colour = UsdShade.Shader(material.GetPrim().GetChild("PreviewSurface")).GetInput("diffuseColor").Get()
        assert tuple(colour) == pytest.approx(actor.colour)


# --- errors and unsaved work --------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["turn.gif", "turn.png"])
def test_a_turntable_video_is_written_with_every_frame(qtbot, placed_window, tmp_path, name):
    from PIL import Image, ImageSequence

    path = tmp_path / name
    progress = []
    placed_window.model.taskProgress.connect(
        lambda kind, fraction, message: kind == TaskKind.EXPORT and progress.append(fraction))
    with qtbot.waitSignal(placed_window.model.exported, timeout=PLACE_MS) as exported:
        placed_window.export_video(str(path), turntable=True, frames=6)
        assert placed_window.cancel_video_action.isEnabled()
    assert exported.args == [str(path)] and sorted(p.name for p in tmp_path.iterdir()) == [name]  # no temporary
    qtbot.waitUntil(lambda: not placed_window.cancel_video_action.isEnabled())
    assert progress == sorted(progress) and progress[-1] >= 0.95
    with Image.open(path) as animation:
        frames = [np.asarray(frame.convert("RGB"), float) for frame in ImageSequence.Iterator(animation)]
        assert animation.info.get("loop") == 0
    assert len(frames) == 6 and frames[0].shape == (*reversed(placed_window.view.render_size()), 3)
    assert all(np.abs(a - b).mean() > 2 for a, b in zip(frames, frames[1:], strict=False))  # the camera turned


def test_a_cancelled_playback_video_writes_nothing(qtbot, placed_window, tmp_path):
    model = placed_window.model
    with qtbot.waitSignal(model.taskEnded, timeout=PLACE_MS, check_params_cb=lambda kind: kind == TaskKind.EXPORT):
        placed_window.export_video(str(tmp_path / "play.gif"), turntable=False)
        model.cancel_export()
    assert list(tmp_path.iterdir()) == []


def test_corrupt_clip_gives_a_dialog_not_a_crash(qtbot, window, errors, tmp_path):
    model = window.model
    actors, used = list(model.session.actors), model.used.copy()
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a zip archive")
    with qtbot.waitSignal(model.taskEnded, timeout=30_000, check_params_cb=_not_a_touch_up):
        model.add_clip(bad)
    assert errors and str(bad) in errors[-1][1]
    assert model.session.actors == actors and np.array_equal(model.used, used) and not model.undo_stack.canUndo()


def test_corrupt_project_and_scene_give_dialogs(qtbot, window, errors, tmp_path):
    bad = tmp_path / "bad.paak.json"
    bad.write_text("{not json")
    assert window.model.open_project(bad) is None
    scene = tmp_path / "broken.glb"
    scene.write_bytes(b"glTF nonsense")
    with qtbot.waitSignal(window.model.taskEnded, timeout=30_000, check_params_cb=_not_a_touch_up):
        window.model.open_scene(scene)
    assert [str(bad) in errors[0][1], str(scene) in errors[1][1]] == [True, True]
    assert Path(window.model.session.scene_path) == DEMO_SCENE


def test_a_broken_file_fails_without_a_question_and_is_not_a_recent_file(qtbot, placed_window, errors, monkeypatch,
                                                                          tmp_path):
    model = placed_window.model
    model.pin_frame(7)  # unsaved work: replacing the scene would ask
    asked = []
    monkeypatch.setattr(dialogs, "ask_save_changes", lambda parent, action: asked.append(action) or "discard")
    broken, garbage = tmp_path / "broken.glb", tmp_path / "garbage.npz"
    broken.write_bytes(b"glTF not really")
    garbage.write_bytes(b"garbage")
    recent = placed_window.recent_files()
    for path in (broken, garbage):
        with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
            placed_window.open_path(str(path))
    assert asked == [] and placed_window.recent_files() == recent and model.actor.placed
    assert [title for title, _ in errors] == ["Cannot open scene", "Cannot open clip"]
    assert "not a clip" in errors[1][1] and "pickle" not in errors[1][1]  # the house style, not numpy's words


def test_unsaved_work_is_not_replaced_without_asking(qtbot, placed_window, monkeypatch, tmp_path):
    model = placed_window.model
    project = tmp_path / "other.paak.json"
    write_project(project, model.session)
    model.pin_frame(7)
    asked = []
    monkeypatch.setattr(dialogs, "ask_save_changes", lambda parent, action: asked.append(action) or "cancel")
    session, recent = model.session, placed_window.recent_files()
    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        placed_window.open_path(str(project))  # asked once it has loaded
    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        placed_window.open_path(str(DEMO_SCENE))  # a new scene would drop the placement
    assert asked == ["opening another project", "replacing the scene"]
    assert model.session is session and model.used[7] >= 1 and model.actor.placed
    assert placed_window.recent_files() == recent  # declined: not a recent file either
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        placed_window.open_path(str(DEMO_CLIP))  # adding a clip loses nothing: no question
    assert len(asked) == 2 and len(model.session.actors) == 2 and model.session.actors[0].used[7] >= 1


def test_furniture_classes_have_colours_told_apart_at_a_glance():
    from app.geometry import PALETTE
    from paak.classes import CLASS_INDEX

    names = ["chair", "sofa", "bed", "table", "stool", "counter", "seating", "cabinet", "shelving"]
    colours = PALETTE[[CLASS_INDEX[n] for n in names]]
    gaps = np.linalg.norm(colours[:, None] - colours[None], axis=-1)[np.triu_indices(len(names), 1)]
    assert gaps.min() > 0.25  # RGB in [0, 1]: no two of them alike (chairs, sofas and beds were all magenta)


def test_toolbar_toggles_look_toggled(qtbot, window):
    action = window.option_actions["show_contacts"]
    button = window.toolbar.widgetForAction(action)

    def looks() -> np.ndarray:
        from PySide6.QtGui import QImage

        image = button.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
        pixels = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())
        return pixels[:, :3 * image.width()].reshape(image.height(), image.width(), 3).astype(float)

    action.setChecked(True)
    on = looks()
    action.setChecked(False)
    off = looks()
    action.setChecked(True)
    assert button.isChecked() and button.isCheckable()
    blue = on[..., 2] - on[..., 0]  # the checked fill is a light blue; the bar around it grey
    assert (blue > 15).mean() > 0.3 and (off[..., 2] - off[..., 0] > 15).mean() < 0.05


def test_every_control_says_what_it_means_and_help_lists_the_shortcuts(window, monkeypatch):
    from PySide6.QtWidgets import QAbstractButton, QAbstractSpinBox, QComboBox, QListWidget

    for panel in (window.panel, window.actors):
        controls = [w for kind in (QAbstractButton, QAbstractSpinBox, QComboBox, QListWidget)
                    for w in panel.findChildren(kind) if w.isVisibleTo(panel)]
        silent = [w.text() if isinstance(w, QAbstractButton) else type(w).__name__
                  for w in controls if not w.toolTip()]
        assert controls and silent == [], silent
    assert all(words_in in window.panel.metrics.toolTip() for words_in in ("Non-collision", "Pass-through"))
    assert "K_a (active)" in window.curves.plot.toolTip()
    assert all(action.toolTip() for action in window.option_actions.values())
    shown = []
    monkeypatch.setattr(dialogs, "show_help", lambda parent, title, html: shown.append((title, html)))
    help_menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "&Help")
    for action in help_menu.actions():
        action.trigger()
    assert [title for title, _ in shown] == ["PAAK Studio", "Keyboard shortcuts", "Class colours"]
    assert all(name in shown[2][1] for name in ("chair", "sofa", "bed", "table"))  # the demo room's furniture
    assert "Export GLB" in shown[0][1]
    assert all(keys in shown[1][1] for keys in ("Ctrl+Return", "Space", "Ctrl+Z", "Place All", "Place Here",
                                                 "Ctrl+drag", "Ctrl+wheel", "Ctrl+Shift+drag", "click it"))
    assert all(action.toolTip() for action in window.context_menu.actions())


# --- the command line and settings ------------------------------------------------------------------


@pytest.mark.slow
def test_screenshot_command(tmp_path):
    """The real window on this run's platform (offscreen, or xcb on Xvfb in ``make test-x11``), and a quiet
    terminal: no Qt warnings, no renderer chatter, no XDG_RUNTIME_DIR complaint, unless --verbose."""
    out = tmp_path / "shot.png"
    env = {key: value for key, value in os.environ.items() if key != "XDG_RUNTIME_DIR"}
    command = [sys.executable, "-m", "app.main", str(DEMO_SCENE), str(DEMO_CLIP), "--screenshot", str(out),
               "--frame", "10", "--size", "960x640"]
    done = subprocess.run(command, check=True, cwd=ROOT, env=env, timeout=300, capture_output=True, text=True)
    assert done.stdout == "" and done.stderr == ""
    from PySide6.QtGui import QImage

    image = QImage(str(out))
    assert (image.width(), image.height()) == (960, 640)
    view = image.copy(0, 60, 600, 400)  # the 3D view: the room drawn, not a blank widget
    colours = {view.pixel(x, y) for x in range(0, 600, 10) for y in range(0, 400, 10)}
    assert len(colours) > 50
    verbose = subprocess.run([*command, "--verbose"], check=True, cwd=ROOT, env=env, timeout=300,
                             capture_output=True, text=True)
    assert verbose.stdout or verbose.stderr


def test_runs_on_the_platform_asked_for(qapp):
    """``make test-x11`` runs these tests again on Xvfb: they must really use the xcb platform there."""
    assert qapp.platformName() == os.environ["QT_QPA_PLATFORM"]


def test_version_option():
    done = subprocess.run([sys.executable, "-m", "app.main", "--version"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    from paak import __version__

    assert done.returncode == 0 and done.stdout.strip() == f"paak-studio {__version__}"


def _modules_after(code: str) -> set[str]:
    """The modules a fresh interpreter has imported after running ``code`` (in this tree)."""
    done = subprocess.run([sys.executable, "-c", f"{code}\nimport sys\nprint(' '.join(sys.modules))"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=True)
    return set(done.stdout.split())


def test_the_window_imports_without_torch():
    """What the GUI process imports before it draws the room (the command line, the window, the scene) leaves
    torch out (1-2 s, imported by the first weighing or placement, in a worker)."""
    modules = _modules_after("import app.main, app.window, paak.scene")
    assert "app.window" in modules and not any(name == "torch" or name.startswith("torch.") for name in modules)


def test_the_placement_data_a_run_sends_and_reads_import_without_the_search():
    """A Run in the window's process sends settings and obstacles and reads progress: paak.placement gives them
    without torch or the search's modules (its first Run imported them there, holding the GIL)."""
    modules = _modules_after("from paak.placement import Cancelled, Candidate, Obstacle, Progress, SearchResult, "
                             "SearchSettings, obstacle")
    assert "paak.placement.records" in modules and "paak.placement.obstacles" in modules
    assert not any(name == "torch" or name.startswith("torch.") for name in modules)
    assert not modules & {"paak.placement.search", "paak.placement.objective", "scipy.spatial"}


def test_child_processes_import_open3d_without_what_they_do_not_use():
    modules = _modules_after("from paak.open3d_import import import_open3d\nimport_open3d()\n"
                             "from open3d.visualization import rendering")
    assert "open3d.visualization.rendering" in modules
    assert not {"sklearn", "dash", "plotly"} & modules
    assert not {"open3d.ml", "open3d.visualization.draw_plotly"} & modules  # nor the placeholders left behind


def test_remembered_settings_are_not_unsaved_changes(qapp, tmp_path):
    settings = QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat)
    settings.setValue("config/method", "geometric")
    settings.setValue("config/grid_step", 0.3)
    other = MainWindow(settings=settings)
    try:
        assert other.model.config.method == "geometric" and other.model.config.grid_step == 0.3
        assert other.panel.method.currentText() == "geometric" and not other.model.modified
    finally:
        other.shutdown()
        other.deleteLater()


def test_a_picked_objects_class_is_corrected_undone_saved_and_written_to_the_sidecar(qtbot, window, tmp_path):
    """Issue 25: the designer corrects a class read from names or shape; Ctrl+Z undoes it, the project keeps it,
    File > Write Labels Sidecar writes it beside the scene, where the command line reads it too."""
    model = window.model
    scene_path = tmp_path / "room.glb"
    shutil.copy(DEMO_SCENE, scene_path)
    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        model.open_scene(scene_path)
    mesh = model.scene.mesh
    sofa = mesh.object_names.index("sofa")
    top = _top_of(mesh, "sofa")
    assert model.pick(top + [0.0, 0.0, 2.0], np.array([0.0, 0.0, -1.0])) == sofa
    assert window.class_menu.isEnabled()

    def class_of_sofa() -> tuple[str, str]:
        index = model.scene.mesh.object_names.index("sofa")
        return CLASS_NAMES[model.scene.mesh.object_classes[index]], model.scene.mesh.object_sources[index].kind

    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        next(a for a in window.class_menu.actions() if a.text() == "bed").trigger()
    assert class_of_sofa() == ("bed", "labels") and model.session.labels == {"sofa": "bed"} and model.modified
    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        model.undo_stack.undo()
    assert class_of_sofa() == ("sofa", "name") and model.session.labels == {}
    with qtbot.waitSignal(model.taskEnded, timeout=LOAD_MS, check_params_cb=_not_a_touch_up):
        model.undo_stack.redo()
    assert class_of_sofa() == ("bed", "labels")
    project = tmp_path / "room.paak.json"
    assert model.save_project(project)
    assert json.loads(project.read_text())["labels"] == {"sofa": "bed"} and read_project(project).labels == {
        "sofa": "bed"}
    window.write_labels_sidecar()
    sidecar = tmp_path / "room.labels.json"
    assert json.loads(sidecar.read_text()) == {"sofa": "bed"} and "room.labels.json" in (
        window.statusBar().currentMessage())
    mesh = load_scene_mesh(scene_path)  # as the command line reads it now
    assert CLASS_NAMES[mesh.object_classes[sofa]] == "bed" and mesh.object_sources[sofa].kind == "sidecar"
