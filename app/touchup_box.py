"""The placement panel's Touch-up box: the selected actor's toggle, the ghost of the rigid body, the report."""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtWidgets import QCheckBox, QGroupBox, QLabel, QSizePolicy, QVBoxLayout, QWidget

from app import words

if TYPE_CHECKING:
    from app.model import StudioModel


class TouchUpBox(QGroupBox):
    """The selected actor's touch-up: the toggle, the ghost to compare, the report."""

    def __init__(self, model: StudioModel, parent: QWidget | None = None) -> None:
        super().__init__("Touch-up", parent)
        self.model = model
        touch_ups = model.touch_ups
        self.toggle = QCheckBox("Touch up the motion", toolTip=words.TOUCH_UP["toggle"])
        self.compare = QCheckBox("Ghost of the rigid body", toolTip=words.TOUCH_UP["compare"])
        self.report = QLabel(wordWrap=True, toolTip=words.TOUCH_UP["report"])
        # Wrapped, not widening the dock (a new view size means a new render process).
        self.report.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
        layout = QVBoxLayout(self)
        layout.addWidget(self.toggle)
        layout.addWidget(self.compare)
        layout.addWidget(self.report)
        self.toggle.toggled.connect(lambda on: touch_ups.set_enabled(model.actor, on))
        self.compare.toggled.connect(touch_ups.set_compare)
        touch_ups.changed.connect(lambda actor: actor in (None, model.actor) and self.show_actor())
        for signal in (model.selectionChanged, model.actorsChanged, model.placementChanged):
            signal.connect(self.show_actor)
        self.show_actor()

    def show_actor(self) -> None:
        """The selected actor's setting and report."""
        actor = self.model.actor
        self.toggle.blockSignals(True)
        self.toggle.setChecked(actor is not None and actor.touch_up)
        self.toggle.blockSignals(False)
        self.toggle.setEnabled(actor is not None)
        self.report.setText(self.model.touch_ups.describe(actor))
