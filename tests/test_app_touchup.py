"""The touch-up in the application (issue 26), offscreen: a sit-down recorded on a 0.43 m seat, placed as recorded
on a seat 5 cm higher in a generated room; the Touch-up toggle shows the fitted body (undoably), the rigid one as a
ghost beside it, the report, the project keeps the setting and the GLB export carries the fitted motion."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings
from test_app import LOAD_MS, _frame, dialogs_shown  # noqa: F401 (the dialogs fixture: no test hangs on one)
from test_export import _Glb
from test_touchup import CLIP_SEAT, _room_with_seat

import app.touchup
from app.window import MainWindow
from app.workers import TaskKind
from paak import synth
from paak.pipeline import prepare_clip, weigh
from paak.placement import Candidate
from paak.session import Session, read_project
from paak.touchup import TOUCH_UP_DEFAULT

HIGHER = 0.05  # the room's seat above the clip's


@pytest.fixture(scope="module")
def seat_room(tmp_path_factory):
    """The sit-down clip (prepared and weighed) and a room whose seat is 5 cm higher than the clip's, under its
    buttocks where the clip sits (the identity placement)."""
    folder = tmp_path_factory.mktemp("touchup_room")
    clip_path = folder / "sit.npz"
    synth.sit_down(synth.MotionParams(seat_height=CLIP_SEAT, seed=3)).save(clip_path)
    prepared = prepare_clip(clip_path)
    scene = _room_with_seat(folder, prepared.body, CLIP_SEAT + HIGHER)
    return folder, clip_path, scene, prepared, weigh(prepared, "active")


@pytest.fixture(scope="module")
def studio(qapp, tmp_path_factory):
    folder = tmp_path_factory.mktemp("settings")
    main = MainWindow(settings=QSettings(str(folder / "studio.ini"), QSettings.Format.IniFormat))
    main.resize(900, 640)
    main.show()
    yield main
    main.model.modified = False
    main.shutdown()
    main.deleteLater()


@pytest.fixture
def window(qtbot, studio, seat_room):
    """The window on the seat room with the sit-down placed as recorded (identity), its touch-up off."""
    folder, clip_path, scene, prepared, weights = seat_room
    model = studio.model
    qtbot.waitUntil(lambda: not any(model.busy(kind) for kind in TaskKind), timeout=LOAD_MS)
    session = Session(scene_path=str(folder / "room.obj"), scene=scene)
    actor = session.add_actor(clip_path, prepared)
    assert actor.touch_up is TOUCH_UP_DEFAULT  # a new actor's
    actor.touch_up = False  # each test turns it on
    actor.weights = weights
    actor.candidates, actor.chosen = [Candidate(np.zeros(3), 0.0, 1.0)], 0
    model.set_session(session)
    studio.panel.touch_up.compare.setChecked(False)
    return studio


def _shown(window):
    """The selected actor's body in the view's next request, and the request's actors."""
    state = window.view.state()
    actors = state.request.actors
    return state.bodies[actors[0].body][0], actors, state.bodies


def _pelvis_lift(body, rigid) -> np.ndarray:
    """[T] metres the pelvis joint of ``body`` is above the rigid one's (the placement is the identity)."""
    return body.joints[:, 0, 2] - rigid.joints[:, 0, 2]


@pytest.mark.slow
def test_the_touch_up_toggle_shows_the_fitted_body_undoably_with_a_ghost_and_the_report(qtbot, window):
    model, box = window.model, window.panel.touch_up
    actor = model.actor
    rigid = actor.prepared.body
    used, curve = model.used.copy(), window.curves.used.getData()[1].copy()
    assert _shown(window)[0] is rigid and box.report.text().startswith("Off")
    before = _frame(qtbot, window)
    size = window.view.size()
    box.toggle.setChecked(True)  # through the panel, as a user does
    assert actor.touch_up and model.undo_stack.canUndo() and model.modified
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    report = actor.fit.report
    assert report.applied, report.reason
    shown, actors, _ = _shown(window)
    assert shown is actor.fit.prepared.body and len(actors) == 1
    lift = _pelvis_lift(shown, rigid)
    # The shown pelvis moves by the report's offset: up onto the higher seat while seated.
    assert np.abs(lift).max() == pytest.approx(report.largest_root_offset_m, abs=1e-4)
    assert lift[-1] == pytest.approx(HIGHER, abs=0.015)
    assert "Applied to" in box.report.text() and "non-collision" in box.report.text()
    assert window.view.size() == size  # the report's lines do not resize the view (a new render process)
    assert np.abs(_frame(qtbot, window).astype(int) - before).mean() > 0  # drawn as fitted
    # The curves and weights are the clip's: the touch-up changes the motion, not the keyframes.
    assert np.array_equal(model.used, used) and np.array_equal(window.curves.used.getData()[1], curve)
    box.compare.setChecked(True)
    shown, actors, bodies = _shown(window)
    assert len(actors) == 2 and actors[1].ghost and not actors[0].ghost
    assert bodies[actors[1].body][0] is rigid and shown is actor.fit.prepared.body
    _frame(qtbot, window)  # the see-through ghost draws
    model.undo_stack.undo()
    assert not actor.touch_up and not box.toggle.isChecked() and box.report.text().startswith("Off")
    shown, actors, _ = _shown(window)
    assert shown is rigid and len(actors) == 1  # no ghost without a touch-up
    model.undo_stack.redo()  # the fit is kept: shown again at once
    assert actor.touch_up and _shown(window)[0] is actor.fit.prepared.body


@pytest.mark.slow
def test_a_saved_project_keeps_the_touch_up_and_opens_with_the_same_body(qtbot, window, tmp_path: Path):
    model = window.model
    actor = model.actor
    model.touch_ups.set_enabled(actor, True)
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    fitted = actor.fit.prepared.body
    path = tmp_path / "seat.paak.json"
    assert model.save_project(path)
    assert json.loads(path.read_text())["actors"][0]["touch_up"] is True
    assert read_project(path).actors[0].touch_up
    with qtbot.waitSignal(model.actorsChanged, timeout=LOAD_MS):
        model.open_project(path)
    opened = model.actor
    assert opened is not actor and opened.touch_up and not model.modified
    qtbot.waitUntil(lambda: opened.fit is not None, timeout=LOAD_MS)  # computed again, the same
    shown = _shown(window)[0]
    assert shown is opened.fit.prepared.body
    np.testing.assert_allclose(shown.vertices, fitted.vertices, atol=1e-5)


@pytest.mark.slow
def test_export_glb_carries_the_touched_up_motion(qtbot, window, tmp_path: Path):
    model = window.model
    actor = model.actor
    model.touch_ups.set_enabled(actor, True)  # exported before the view's touch-up arrives: computed for the export
    out = tmp_path / "seat.glb"
    with qtbot.waitSignal(model.exported, timeout=LOAD_MS):
        assert model.export_glb(out) is not None
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    fitted, rigid = actor.fit.prepared.body, actor.prepared.body
    (vertices,) = _Glb(out).posed((fitted.num_frames - 1) / fitted.fps).values()
    assert np.abs(vertices - fitted.vertices[-1]).max() < 0.01
    assert np.abs(vertices - rigid.vertices[-1]).max() > 0.03


@pytest.mark.slow
def test_a_placement_that_comes_back_gets_its_touch_up_at_once_within_the_bound(qtbot, window, monkeypatch):
    model = window.model
    actor = model.actor
    model.touch_ups.set_enabled(actor, True)
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    fitted = actor.fit
    assert model.nudge(dx=0.02)  # a new placement, touched up in the placement process
    assert actor.fit is None
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    nudged = actor.fit
    model.undo_stack.undo()
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    assert actor.fit is fitted and not model.busy(TaskKind.TOUCH_UP)  # the one computed before: no task
    # Kept within the bound: with room for one body only, the first placement's is computed again.
    monkeypatch.setattr(app.touchup, "RECENT_BYTES", fitted.prepared.body.vertices.nbytes)
    assert model.nudge(dx=0.01)
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    assert len(model.touch_ups._recent) == 1 and actor.fit is not nudged
    model.undo_stack.undo()
    qtbot.waitUntil(lambda: actor.fit is not None, timeout=LOAD_MS)
    assert actor.fit is not fitted
    # Those of another scene are let go, with their scene: a session on another scene object keeps none.
    model.set_session(Session(scene_path=model.session.scene_path, scene=dataclasses.replace(model.scene)))
    qtbot.waitUntil(lambda: not model.touch_ups._recent, timeout=LOAD_MS)
