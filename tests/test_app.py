"""The desktop application (design 6), headless: one window on the demo shared by the module."""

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
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, QTimer

from app import dialogs
from app.camera import OrbitCamera
from app.geometry import sight_blocked
from app.project import read_project
from app.window import MainWindow
from app.workers import TaskKind
from paak.errors import InputError
from paak.keyframes import geometric_weights
from paak.metrics import Metrics
from paak.pipeline import DEMO_CLIP, DEMO_SCENE

ROOT = Path(__file__).resolve().parents[1]
QUICK = {"grid_step": 0.4, "iterations": 10}
LOAD_MS = 120_000


@pytest.fixture(scope="module")
def window(qapp, tmp_path_factory):
    """The main window on the demo scene and clip, with quick search settings and throwaway QSettings."""
    folder = tmp_path_factory.mktemp("settings")
    settings = QSettings(str(folder / "studio.ini"), QSettings.Format.IniFormat)
    main = MainWindow(settings=settings)
    main.resize(900, 640)
    main.show()
    main.model.set_config(**QUICK)
    main.model.open_scene(DEMO_SCENE)
    main.model.open_clip(DEMO_CLIP)
    _wait(qapp, lambda: main.model.scene is not None and main.model.prepared is not None, LOAD_MS)
    yield main
    main.model.modified = False
    main.shutdown()
    main.deleteLater()


@pytest.fixture
def errors(monkeypatch):
    """Dialogs recorded instead of shown."""
    shown: list[tuple[str, str]] = []
    monkeypatch.setattr(dialogs, "show_error", lambda parent, title, message: shown.append((title, message)))
    return shown


def _wait(qapp, condition, timeout_ms: int) -> None:
    from pytestqt.qtbot import QtBot

    QtBot(qapp).waitUntil(condition, timeout=timeout_ms)


def _frame(qtbot, window) -> np.ndarray:
    """Ask for a new frame and return it as an array once shown."""
    serial = window.view.request()
    qtbot.waitUntil(lambda: window.view.shown_serial >= serial, timeout=60_000)
    image = window.view.image.convertToFormat(window.view.image.Format.Format_RGB888)
    return np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())


def _placed(qtbot, window) -> None:
    model = window.model
    if not model.candidates:
        with qtbot.waitSignal(model.placementEnded, timeout=120_000):
            model.run_placement()


def test_window_opens_on_demo(window):
    model = window.model
    assert Path(model.scene_path) == DEMO_SCENE and Path(model.clip_path) == DEMO_CLIP
    assert model.frames == 86 and model.used.shape == (86,)
    assert "living_room.glb" in window.windowTitle()
    assert len(window.curves.used.yData) == 86 and len(window.curves.lines["K_g"].yData) == 86
    assert window.timeline.slider.maximum() == 85


def test_view_renders_and_changes_when_orbiting(qtbot, window):
    before = _frame(qtbot, window)
    assert before.std() > 10, "blank image"
    window.view.set_camera(window.view.camera.orbited(60, 10))
    after = _frame(qtbot, window)
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 2


def test_camera_pan_zoom_fit():
    camera = OrbitCamera(target=(0, 0, 0), distance=5)
    assert np.isclose(np.linalg.norm(camera.eye), 5)
    assert camera.zoomed(0.5).distance == 2.5
    assert camera.orbited(0, 200).elevation <= 89
    assert not np.allclose(camera.panned(0.1, 0).target, camera.target)
    fitted = camera.fitted(np.zeros(3), np.array([4.0, 4.0, 2.0]))
    assert np.allclose(fitted.target, (2, 2, 1)) and fitted.distance > 3


def test_walls_between_camera_and_body_are_cut_away():
    wall = np.array([[2.0, -1.0, 0.0], [2.2, 1.0, 2.5]])
    assert sight_blocked(wall, np.array([5.0, 0.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    assert not sight_blocked(wall, np.array([-5.0, 0.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))


def test_placement_runs_in_worker_with_live_seeds(qtbot, window):
    model = window.model
    ticks, progress, live = [], [], []
    timer = QTimer(interval=20, timeout=lambda: ticks.append(1))
    model.placementProgress.connect(progress.append)
    model.liveChanged.connect(lambda: model.live is not None and live.append(model.live))
    timer.start()
    with qtbot.waitSignal(model.placementEnded, timeout=120_000) as ended:
        assert model.run_placement() is not None
        assert model.placing
    timer.stop()
    assert ended.args == [True]
    assert len(ticks) > 10, "the event loop stalled during the search"
    assert progress and {p.phase for p in progress} == {"score", "refine"}
    assert live and live[0].transform.shape == (4, 4)
    assert len(model.candidates) == model.config.seeds and model.chosen == 0
    assert model.metrics is not None and 0 <= model.metrics.non_collision <= 1
    assert window.panel.candidates.count() == len(model.candidates)
    frame = _frame(qtbot, window)
    assert frame.std() > 10


def test_cancel_stops_the_search(qtbot, window):
    model = window.model
    before = list(model.candidates)
    with qtbot.waitSignal(model.placementEnded, timeout=60_000) as ended:
        window.panel.run_button.click()
        assert window.panel.cancel_button.isEnabled()
        window.panel.cancel_button.click()
    assert ended.args == [False] and not model.placing and model.live is None
    assert model.candidates == before


def test_placement_process_reports_a_failure_and_serves_the_next_run(window):
    from app.project import Config
    from paak.keyframes.weights import with_overrides

    model = window.model
    settings = Config(**QUICK).search_settings()
    wrong = with_overrides(model.weights, np.ones(model.frames + 5))  # one weight per frame is required
    with pytest.raises(Exception, match="5|frame|shape|size"):
        model.placer.place(model.scene, model.prepared, wrong, settings, lambda progress: None, lambda: False)
    reports = []
    outcome = model.placer.place(model.scene, model.prepared, model.weights, settings, reports.append, lambda: False)
    assert reports and len(outcome.result.candidates) == settings.seeds
    assert np.allclose(outcome.result.best.transform[3], [0, 0, 0, 1])


def test_choosing_a_candidate_updates_metrics(qtbot, window):
    _placed(qtbot, window)
    model = window.model
    window.panel.candidates.setCurrentRow(1)
    assert model.chosen == 1 and np.allclose(model.display_transform(), model.candidates[1].transform)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)
    window.panel.candidates.setCurrentRow(0)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)


def test_metrics_panel_shows_pass_through_and_warns(window):
    model = window.model
    saved = model.metrics
    try:
        model.metrics = Metrics(non_collision=0.97, contact=1.0, semantic_match=0.9, foot_floor=1.0, pass_through=0.25)
        model.metricsChanged.emit()
        text = window.panel.metrics.text()
        assert "Pass-through: 0.250" in text and "passes through furniture in 25% of the frames" in text
        model.metrics = dataclasses.replace(model.metrics, pass_through=0.0)
        model.metricsChanged.emit()
        assert "Pass-through: 0.000" in window.panel.metrics.text()
        assert "passes through" not in window.panel.metrics.text()
    finally:
        model.metrics = saved
        model.metricsChanged.emit()


def test_pin_changes_weights_and_undo_restores(window):
    model = window.model
    original = model.used.copy()
    frame = int(original.argmin())
    window.curves.box.clicked.emit(float(frame))  # a click on the curves at that frame
    assert model.used[frame] == max(1.0, original.max()) and model.edited
    model.undo_stack.undo()
    assert np.array_equal(model.used, original)
    model.undo_stack.redo()
    assert model.used[frame] == max(1.0, original.max())
    model.undo_stack.undo()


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
    model.zero_range(0, model.frames - 1)  # refused: nothing would count
    assert errors and model.used[21] == original[21]
    assert model.reset_weights() and np.array_equal(model.used, model.weights.used)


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
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(lambda_m=0.2)


def test_only_the_latest_weighing_counts(qtbot, window):
    model = window.model
    model.set_config(lambda_m=0.0)
    with qtbot.waitSignal(model.weightsChanged, timeout=30_000):
        model.set_config(lambda_m=0.2)  # started last: its result is the one kept, whatever finishes first
    qtbot.waitUntil(lambda: not model.busy(TaskKind.WEIGH), timeout=30_000)
    expected = geometric_weights(model.prepared.interactions.class_labels, model.prepared.body.joints[:, 0])
    assert np.allclose(model.weights.K_g, expected.K_g)
    assert not window.task_bar.isVisible()  # the status bar's progress hides once nothing runs


def test_a_result_for_replaced_inputs_is_dropped(qtbot, window):
    model = window.model
    before = list(model.candidates)
    with qtbot.waitSignal(model.placementEnded, timeout=120_000) as ended:
        model.run_placement()
        model.prepared = dataclasses.replace(model.prepared)  # another clip came in meanwhile
    assert ended.args == [False] and model.candidates == before


def test_project_saves_and_reopens_to_the_same_state(qtbot, window, tmp_path):
    _placed(qtbot, window)
    model = window.model
    model.pin_frame(5)
    window.panel.candidates.setCurrentRow(2)
    model.set_frame(40)
    saved = model.used.copy(), [c.translation.copy() for c in model.candidates], model.chosen, model.config
    path = tmp_path / "demo.paak.json"
    assert model.save_project(path) and not model.modified
    assert json.loads(path.read_text())["weights"][5] == pytest.approx(saved[0][5])
    assert read_project(path).chosen == 2
    model.reset_weights()
    model.choose(0)
    model.set_frame(0)
    with qtbot.waitSignal(model.clipChanged, timeout=LOAD_MS):
        model.open_project(path)
    assert np.allclose(model.used, saved[0]) and model.chosen == saved[2] and model.config == saved[3]
    assert all(np.allclose(a.translation, b) for a, b in zip(model.candidates, saved[1], strict=True))
    assert model.frame == 40 and not model.modified and model.project_path == str(path)
    qtbot.waitUntil(lambda: model.metrics is not None, timeout=60_000)  # measured again if saved without them


@pytest.mark.skipif(shutil.which("node") is None or not (ROOT / "tools/gltf/node_modules").exists(),
                    reason="node or the glTF validator is missing")
def test_export_produces_a_valid_glb(qtbot, window, tmp_path):
    _placed(qtbot, window)
    out = tmp_path / "demo.glb"
    with qtbot.waitSignal(window.model.exported, timeout=120_000):
        window.model.export_glb(out)
    report = json.loads(subprocess.run(["node", str(ROOT / "tools/gltf/validate.mjs"), str(out)], check=True,
                                       capture_output=True, text=True).stdout)
    assert report["issues"]["numErrors"] == 0


def test_corrupt_clip_gives_a_dialog_not_a_crash(qtbot, window, errors, tmp_path):
    model = window.model
    clip, used = model.prepared, model.used.copy()
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a zip archive")
    with qtbot.waitSignal(model.taskEnded, timeout=30_000):
        model.open_clip(bad)
    assert errors and str(bad) in errors[-1][1]
    assert model.prepared is clip and np.array_equal(model.used, used)


@pytest.mark.parametrize("settings, problem", [(None, None), ({"method": "magic"}, "unknown method"),
                                               ({"grid_step": "wide"}, "malformed")])
def test_project_settings_are_checked(tmp_path, settings, problem):
    path = tmp_path / "p.paak.json"
    path.write_text(json.dumps({"format": "paak-studio-project", "version": 1, "scene": "s.glb", "clip": "c.npz",
                                "settings": settings, "weights": None, "placement": None, "frame": 0}))
    if problem is None:
        assert read_project(path).config.method == "active"
    else:
        with pytest.raises(InputError, match=problem):
            read_project(path)


def test_corrupt_project_and_scene_give_dialogs(qtbot, window, errors, tmp_path):
    bad = tmp_path / "bad.paak.json"
    bad.write_text("{not json")
    assert window.model.open_project(bad) is None
    scene = tmp_path / "broken.glb"
    scene.write_bytes(b"glTF nonsense")
    with qtbot.waitSignal(window.model.taskEnded, timeout=30_000):
        window.model.open_scene(scene)
    assert [str(bad) in errors[0][1], str(scene) in errors[1][1]] == [True, True]
    assert Path(window.model.scene_path) != scene


def test_unsaved_work_is_not_replaced_without_asking(window, monkeypatch):
    model = window.model
    model.pin_frame(7)
    asked = []
    monkeypatch.setattr(dialogs, "ask_save_changes", lambda parent, action: asked.append(action) or "cancel")
    clip, recent = model.prepared, window.recent_files()
    window.open_path(str(DEMO_CLIP))
    assert asked and model.prepared is clip and model.used[7] >= 1
    assert window.recent_files() == recent  # declined: not a recent file either
    assert not model.busy(TaskKind.CLIP)
    model.undo_stack.undo()


def test_screenshot_command(tmp_path):
    out = tmp_path / "shot.png"
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    subprocess.run([sys.executable, "-m", "app.main", str(DEMO_SCENE), str(DEMO_CLIP), "--screenshot", str(out),
                    "--frame", "10", "--size", "960x640"], check=True, cwd=ROOT, env=env, timeout=300,
                   capture_output=True)
    from PySide6.QtGui import QImage

    image = QImage(str(out))
    assert (image.width(), image.height()) == (960, 640)


def test_version_option():
    done = subprocess.run([sys.executable, "-m", "app.main", "--version"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    from paak import __version__

    assert done.returncode == 0 and done.stdout.strip() == f"paak-studio {__version__}"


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
