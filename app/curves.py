"""The selected actor's per-frame weight curves (K_g, K_a, W_d, the weights in use) over its clip's frames, with
its clip frame at the scene frame, editable by mouse.

Click a frame to pin it as a keyframe, drag vertically to set a weight, shift-drag to select a range
(then Delete zeroes it), drag the frame line to scrub (the scene's timeline, through the actor's clip).
"""

from __future__ import annotations

import itertools

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QVBoxLayout, QWidget

from app import words
from app.model import StudioModel

CURVES = (  # attribute, label, colour, width
    ("K_g", "K_g (geometric)", (120, 165, 225), 6.0),
    ("K_g_hat", "K̂_g (network)", (120, 170, 230), 1.0),
    ("W_d", "W_d (diversity)", (150, 110, 200), 1.0),
    ("K_a", "K_a (active)", (40, 160, 90), 1.5),
)
USED_COLOUR = (230, 90, 30)


class EditBox(pg.ViewBox):
    """A view box that turns clicks and drags into edit requests instead of panning."""

    clicked = Signal(float)
    dragged = Signal(float, float, int)  # x, y, gesture
    selecting = Signal(float, float)  # from x, to x

    def __init__(self) -> None:
        super().__init__(enableMenu=False)
        self.setMouseEnabled(x=False, y=False)
        self._gestures = itertools.count(1)
        self._gesture = 0

    def mouseClickEvent(self, event) -> None:
        if event.button() == Qt.MouseButton.LeftButton:
            event.accept()
            self.clicked.emit(self.mapSceneToView(event.scenePos()).x())

    def mouseDragEvent(self, event, axis=None) -> None:
        if event.button() != Qt.MouseButton.LeftButton:
            event.ignore()
            return
        event.accept()
        start, now = self.mapSceneToView(event.buttonDownScenePos()), self.mapSceneToView(event.scenePos())
        if event.modifiers() & Qt.KeyboardModifier.ShiftModifier:
            self.selecting.emit(start.x(), now.x())
            return
        if event.isStart():
            self._gesture = next(self._gestures)
        self.dragged.emit(now.x(), now.y(), self._gesture)


class WeightCurves(QWidget):
    """The plot of the selected actor's weights; edits go to the model, which keeps the undo history."""

    def __init__(self, model: StudioModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.box = EditBox()
        self.plot = pg.PlotWidget(viewBox=self.box, background="w")
        self.plot.setLabel("bottom", "frame")
        self.plot.setLabel("left", "weight")
        self.plot.showGrid(x=True, y=True, alpha=0.2)
        # one row across the top-left: the plot is short, a column of five entries would hide the curves
        self.plot.setToolTip(words.CURVES)
        self.legend = self.plot.addLegend(offset=(40, 1), colCount=5, labelTextColor=(60, 60, 60))
        self.lines = {name: self.plot.plot(name=label, pen=pg.mkPen(colour, width=width))
                      for name, label, colour, width in CURVES}
        self.used = self.plot.plot(name="in use", pen=pg.mkPen(USED_COLOUR, width=2),
                                   symbol="o", symbolSize=4, symbolBrush=USED_COLOUR, symbolPen=None)
        self.cursor = pg.InfiniteLine(angle=90, movable=True, pen=pg.mkPen((40, 40, 40), width=1.5),
                                      hoverPen=pg.mkPen((0, 0, 0), width=3))
        self.plot.addItem(self.cursor)
        self.region = pg.LinearRegionItem(brush=(230, 90, 30, 40), movable=True)
        self.region.setZValue(-10)
        self.region.hide()
        self.plot.addItem(self.region)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plot)
        self.box.clicked.connect(lambda x: (self.clear_selection(), model.pin_frame(self._frame_at(x))))
        self.box.dragged.connect(lambda x, y, gesture: model.drag_weight(self._frame_at(x), y, gesture))
        self.box.selecting.connect(self._select)
        self.cursor.sigPositionChanged.connect(lambda line: model.set_clip_frame(self._frame_at(line.value())))
        model.weightsChanged.connect(self.refresh)
        model.selectionChanged.connect(self._selection_changed)
        model.actorChanged.connect(lambda actor: actor is model.actor and self._show_actor())
        model.frameChanged.connect(self._frame_changed)
        self._selection_changed()

    def _frame_at(self, x: float) -> int:
        return int(np.clip(round(x), 0, max(self.model.frames - 1, 0)))

    def selection(self) -> tuple[int, int] | None:
        """The selected frame range (inclusive), if any."""
        if not self.region.isVisible():
            return None
        first, last = self.region.getRegion()
        return self._frame_at(np.ceil(first)), self._frame_at(np.floor(last))

    def select(self, first: int, last: int) -> None:
        """Select a frame range (as a shift-drag does)."""
        self.region.setRegion((first, last))
        self.region.show()

    def clear_selection(self) -> None:
        """Drop the selected range."""
        self.region.hide()

    def zero_selection(self) -> bool:
        """Set the weights of the selected frames to zero (the band goes: its work is done)."""
        selected = self.selection()
        if selected is None or not self.model.zero_range(*selected):
            return False
        self.clear_selection()
        return True

    def _select(self, start: float, now: float) -> None:
        self.select(min(start, now), max(start, now))

    def _show_actor(self) -> None:
        """The selected actor's name under the axis and its clip frame (its name or start frame changed)."""
        actor = self.model.actor
        self.plot.setLabel("bottom", "frame" if actor is None else f"frame of {actor.name}")
        self._frame_changed(self.model.frame)

    def _selection_changed(self) -> None:
        self.clear_selection()
        frames = max(self.model.frames - 1, 1)
        self.box.setLimits(xMin=-1, xMax=frames + 1)
        self.box.setXRange(0, frames, padding=0.01)
        self.refresh()
        self._show_actor()

    def _frame_changed(self, frame: int) -> None:
        clip_frame = self.model.clip_frame  # of the scene frame
        if round(self.cursor.value()) != clip_frame:
            self.cursor.blockSignals(True)  # showing the frame is not scrubbing to it
            self.cursor.setValue(clip_frame)
            self.cursor.blockSignals(False)

    def refresh(self) -> None:
        """Redraw the curves from the model."""
        weights, used = self.model.weights, self.model.used
        frames = np.arange(self.model.frames)
        for name, line in self.lines.items():
            values = getattr(weights, name, None) if weights is not None else None
            self.legend.removeItem(line)
            if values is None:
                line.setData([], [])
            else:
                line.setData(frames, np.asarray(values, float))
                self.legend.addItem(line, line.name())
        self.used.setData(*((frames, used) if used is not None else ([], [])))
        self.legend.removeItem(self.used)
        self.legend.addItem(self.used, self.used.name())
        top = max([1.0] + [float(np.max(line.yData)) for line in (*self.lines.values(), self.used)
                           if line.yData is not None and len(line.yData)])
        self.box.setYRange(0, top * 1.3, padding=0)  # headroom for the legend row
