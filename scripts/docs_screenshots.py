"""The application's pictures in docs/app.md, drawn by the real window (offscreen): aiming at the sofa, the
armchair left out, the body dragged by hand, and two tooltips (a candidate's doubts, a control's words).

``python scripts/docs_screenshots.py [OUT_FOLDER]`` (default: docs/). Each picture is driven as a designer would:
clicks and drags sent to the 3D view at the pixels where the furniture and the body show.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from app.main import configure_environment, wait_until

SIZE = (1400, 900)
TIMEOUT_S = 600


def main(argv: list[str]) -> int:
    out = Path(argv[0] if argv else Path(__file__).resolve().parents[1] / "docs")
    configure_environment(offscreen=True)
    from PySide6.QtCore import QEvent, QPoint, QPointF, QSettings, Qt
    from PySide6.QtGui import QMouseEvent, QPainter
    from PySide6.QtWidgets import QApplication, QToolTip

    from app import dialogs
    from app.camera import OrbitCamera
    from app.window import MainWindow
    from app.workers import LOADING, TaskKind
    from paak.pipeline import DEMO_CLIP, DEMO_SCENE

    _application = QApplication.instance() or QApplication(sys.argv[:1])  # alive while the window is
    dialogs.set_batch(True)
    settings = QSettings(str(Path(tempfile.mkdtemp(prefix="paak-docs-")) / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(settings=settings)
    window.resize(*SIZE)
    window.show()
    model, view = window.model, window.view
    model.open_scene(DEMO_SCENE)
    model.add_clip(DEMO_CLIP)
    wait_until(lambda: model.scene is not None and model.prepared is not None
               and not any(map(model.busy, LOADING)), TIMEOUT_S)
    mesh = model.scene.mesh

    def settle() -> None:
        wait_until(lambda: not model.placing and not model.busy(TaskKind.METRICS), TIMEOUT_S)
        serial = view.request()
        wait_until(lambda: view.shown_serial >= serial, TIMEOUT_S)
        wait_until(lambda: False, 0.3)  # the widgets paint

    def at(point: np.ndarray) -> QPoint:
        rect = view.image_rect()
        x, y = view.camera.project(point, rect.width() / rect.height())
        return QPoint(round(rect.x() + (x + 1) / 2 * rect.width()), round(rect.y() + (1 - y) / 2 * rect.height()))

    def mouse(kind: QEvent.Type, where: QPoint, button: Qt.MouseButton = Qt.MouseButton.LeftButton,
              modifiers: Qt.KeyboardModifier = Qt.KeyboardModifier.NoModifier) -> None:
        buttons = Qt.MouseButton.NoButton if kind == QEvent.Type.MouseButtonRelease else button
        QApplication.sendEvent(view, QMouseEvent(kind, QPointF(where), QPointF(view.mapToGlobal(where)), button,
                                                 buttons, modifiers))

    def click(where: QPoint, button: Qt.MouseButton = Qt.MouseButton.LeftButton) -> None:
        mouse(QEvent.Type.MouseButtonPress, where, button)
        mouse(QEvent.Type.MouseButtonRelease, where, button)

    def top_of(name: str) -> np.ndarray:
        corners = mesh.vertices[mesh.object_faces(mesh.object_names.index(name)).reshape(-1)]
        return np.array([*(corners.min(axis=0)[:2] + corners.max(axis=0)[:2]) / 2, corners[:, 2].max() - 0.05])

    def look_at(point: np.ndarray, azimuth: float = -60.0, elevation: float = 50.0, distance: float = 4.5) -> None:
        view.set_camera(OrbitCamera(target=tuple(float(v) for v in point), distance=distance, azimuth=azimuth,
                                    elevation=elevation))
        settle()

    def save(name: str, tooltip_at: QPoint | None = None) -> None:
        image = window.grab().toImage()
        tip = next((w for w in QApplication.topLevelWidgets() if w.inherits("QTipLabel") and w.isVisible()), None)
        if tooltip_at is not None and tip is not None:
            # A tooltip is a window of its own, kept inside the (offscreen, smaller) screen: painted where it
            # shows on a screen as large as the window, just below the pointer and inside the window.
            spot = window.mapFromGlobal(tooltip_at) + QPoint(0, 20)
            spot.setX(min(spot.x(), image.width() - tip.width() - 4))
            painter = QPainter(image)
            painter.drawPixmap(spot, tip.grab())
            painter.end()
        if not image.save(str(out / name)):
            raise OSError(f"{out / name}: cannot write")
        print(out / name)

    # Aim: click the sofa, right-click > Place Here.
    sofa = top_of("sofa")
    look_at(sofa)
    click(at(sofa))
    model.place_here()
    settle()
    model.set_frame(model.actor.frames - 1)  # seated
    look_at(sofa, azimuth=-30.0, elevation=40.0)
    save("screenshot_aim.png")

    # Exclude: the armchair the open search would use kept clear; Run places the body elsewhere.
    armchair = top_of("armchair")
    look_at(armchair)
    click(at(armchair))
    model.exclude_picked()
    model.run_placement()
    settle()
    model.set_picked(None)
    look_at(armchair + [-1.0, -1.0, 0.0], azimuth=-70.0, elevation=55.0, distance=6.0)
    save("screenshot_exclude.png")

    # Nudge: Ctrl+drag the placed body 60 cm along the floor; the list says "moved by hand", the metrics update.
    actor = model.actor
    pelvis = actor.prepared.body.joints[-1, 0]
    grab = actor.transform[:3, :3] @ pelvis + actor.transform[:3, 3]
    grab[2] = actor.transform[2, 3] + actor.prepared.interactions.floor_height
    look_at(grab, azimuth=-80.0, elevation=60.0, distance=4.0)
    start, end = at(grab), at(grab + [0.6, -0.4, 0.0])
    control = Qt.KeyboardModifier.ControlModifier
    mouse(QEvent.Type.MouseButtonPress, start, modifiers=control)
    for step in range(1, 9):
        mouse(QEvent.Type.MouseMove, start + (end - start) * step / 8, modifiers=control)
    mouse(QEvent.Type.MouseButtonRelease, end, modifiers=control)
    wait_until(lambda: False, 0.5)
    settle()
    save("screenshot_nudge.png")

    # A tooltip: the doubts of the candidate moved by hand, over it in the list.
    listing = window.panel.candidates
    wait_until(lambda: listing.item(0).text().startswith("⚠"), TIMEOUT_S)
    where = listing.mapToGlobal(listing.visualItemRect(listing.item(0)).center())
    QToolTip.showText(where, listing.item(0).toolTip(), listing)
    wait_until(lambda: False, 0.5)
    save("screenshot_tooltip.png", tooltip_at=where)
    QToolTip.hideText()

    # A control's tooltip in plain words: lambda_s.
    spin = window.panel.lambda_s
    where = spin.mapToGlobal(spin.rect().center())
    QToolTip.showText(where, spin.toolTip(), spin)
    wait_until(lambda: False, 0.5)
    save("screenshot_tooltip_control.png", tooltip_at=where)
    QToolTip.hideText()
    model.modified = False
    window.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
