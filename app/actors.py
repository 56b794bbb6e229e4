"""The actors panel: the session's actors (colour, name, lock, start frame, placement), Add clip / Duplicate /
Remove, the selected actor's start frame, Place all with its progress and Cancel, the inter-actor metrics.

Selecting a row selects the actor; every edit goes through the model, which makes it an undo step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from PySide6.QtCore import Qt
from PySide6.QtGui import QColor, QIcon, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QFormLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app import words
from app.model import StudioModel
from app.panel import describe_energy, describe_progress
from paak.session import Actor

if TYPE_CHECKING:
    from paak.placement import Progress

NAME, LOCK, START, PLACED = range(4)
HEADERS = ("Actor", "Lock", "Start", "Placement")
ITEM = Qt.ItemFlag


def colour_icon(colour: tuple[float, float, float], size: int = 14) -> QIcon:
    """A square of an actor's colour."""
    pixmap = QPixmap(size, size)
    pixmap.fill(QColor.fromRgbF(*colour))
    return QIcon(pixmap)


def _wrapped(text: str = "") -> QLabel:
    # Wrapped, not widening the dock: a wider dock would shrink the 3D view, and a new view size means a new
    # render process.
    label = QLabel(text)
    label.setWordWrap(True)
    label.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
    return label


class ActorsPanel(QWidget):
    """The list of actors and the edits of the actors as a whole; ``add_clip`` asks for a clip and opens it."""

    def __init__(self, model: StudioModel, add_clip: Callable[[], None], parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.table = QTableWidget(0, len(HEADERS))
        self.table.setHorizontalHeaderLabels(HEADERS)
        self.table.verticalHeader().hide()
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.DoubleClicked
                                   | QAbstractItemView.EditTrigger.EditKeyPressed)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(NAME, QHeaderView.ResizeMode.Stretch)
        for column in (LOCK, START, PLACED):
            header.setSectionResizeMode(column, QHeaderView.ResizeMode.ResizeToContents)
        self.table.setMinimumHeight(90)
        self.start = QSpinBox(minimum=0, maximum=1_000_000, keyboardTracking=False, toolTip=words.ACTORS["start"])
        self.add_button, self.duplicate_button = QPushButton("Add clip..."), QPushButton("Duplicate")
        self.remove_button = QPushButton("Remove")
        self.place_all_button, self.cancel_button = QPushButton("Place all"), QPushButton("Cancel")
        for widget, key in ((self.add_button, "add"), (self.duplicate_button, "duplicate"),
                            (self.remove_button, "remove"), (self.place_all_button, "place_all"),
                            (self.table, "table")):
            widget.setToolTip(words.ACTORS[key])
        self.cancel_button.setToolTip(words.SETTINGS["cancel"])
        self.progress = QProgressBar(maximum=1000, textVisible=True)
        self.status, self.inter = _wrapped(), _wrapped()
        edits, form, placing = QHBoxLayout(), QFormLayout(), QHBoxLayout()
        for button in (self.add_button, self.duplicate_button, self.remove_button):
            edits.addWidget(button)
        form.addRow("Start frame", self.start)
        placing.addWidget(self.place_all_button, 2)
        placing.addWidget(self.cancel_button, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(edits)
        layout.addWidget(self.table, 1)
        layout.addLayout(form)
        layout.addLayout(placing)
        layout.addWidget(self.progress)
        layout.addWidget(self.status)
        layout.addWidget(self.inter)

        self.add_button.clicked.connect(add_clip)
        self.duplicate_button.clicked.connect(lambda: model.duplicate_actor())
        self.remove_button.clicked.connect(lambda: model.remove_actor())
        self.place_all_button.clicked.connect(model.place_all)
        self.cancel_button.clicked.connect(model.cancel_placement)
        self.start.valueChanged.connect(lambda value: model.actor is not None and
                                        model.set_start_frame(model.actor, value))
        self.table.currentCellChanged.connect(lambda row, *_: self._select_row(row))
        self.table.itemChanged.connect(self._item_changed)
        model.actorsChanged.connect(self._fill)
        model.actorChanged.connect(self._show_row)
        model.selectionChanged.connect(self._show_selection)
        model.placementChanged.connect(lambda actor: self._show_placements())
        model.placementStarted.connect(self._started)
        model.placementProgress.connect(self._show_progress)
        model.placementEnded.connect(self._ended)
        model.interActorChanged.connect(self._show_inter)
        self._fill()
        self._show_inter()

    def actor_at(self, row: int) -> Actor | None:
        """The actor shown in a row."""
        actors = self.model.session.actors
        return actors[row] if 0 <= row < len(actors) else None

    def _fill(self) -> None:
        """One row per actor of the session, in its order."""
        blocked = self.table.blockSignals(True)
        self.table.setRowCount(len(self.model.session.actors))
        for row, actor in enumerate(self.model.session.actors):
            name = QTableWidgetItem(actor.name)
            name.setFlags(ITEM.ItemIsEnabled | ITEM.ItemIsSelectable | ITEM.ItemIsEditable)
            lock = QTableWidgetItem()
            lock.setFlags(ITEM.ItemIsEnabled | ITEM.ItemIsSelectable | ITEM.ItemIsUserCheckable)
            lock.setCheckState(Qt.CheckState.Unchecked)
            lock.setToolTip("Locked: Place all keeps it where it is")
            for column, item in ((NAME, name), (LOCK, lock), (START, QTableWidgetItem()),
                                 (PLACED, QTableWidgetItem())):
                if column in (START, PLACED):
                    item.setFlags(ITEM.ItemIsEnabled | ITEM.ItemIsSelectable)
                self.table.setItem(row, column, item)
            self._show_row(actor)
        self.table.blockSignals(blocked)
        self._show_placements()
        self._show_selection()

    def _show_row(self, actor: Actor) -> None:
        if actor not in self.model.session.actors:
            return
        row = self.model.session.actors.index(actor)
        blocked = self.table.blockSignals(True)  # showing is not editing; nested in _fill, it stays blocked
        name = self.table.item(row, NAME)
        name.setText(actor.name)
        name.setIcon(colour_icon(actor.colour))
        self.table.item(row, LOCK).setCheckState(Qt.CheckState.Checked if actor.locked else Qt.CheckState.Unchecked)
        self.table.item(row, START).setText(str(actor.start_frame))
        self.table.blockSignals(blocked)
        if actor is self.model.actor:
            self._show_start()

    def _show_placements(self) -> None:
        blocked = self.table.blockSignals(True)
        for row, actor in enumerate(self.model.session.actors):
            if actor is self.model.placing_actor:
                text = "placing..."
            elif actor.placed:
                text = describe_energy(actor.candidates[actor.chosen])
            else:
                text = "not placed"
            self.table.item(row, PLACED).setText(text)
        self.table.blockSignals(blocked)

    def _show_selection(self) -> None:
        model = self.model
        row = model.session.actors.index(model.actor) if model.actor is not None else -1
        blocked = self.table.blockSignals(True)
        if row >= 0:
            self.table.setCurrentCell(row, NAME)
        else:
            self.table.clearSelection()
        self.table.blockSignals(blocked)
        self._show_start()
        self._enable()

    def _show_start(self) -> None:
        actor = self.model.actor
        self.start.blockSignals(True)
        self.start.setValue(0 if actor is None else actor.start_frame)
        self.start.blockSignals(False)
        self.start.setEnabled(actor is not None)

    def _enable(self) -> None:
        model = self.model
        selected, placing = model.actor is not None, model.placing
        self.duplicate_button.setEnabled(selected)
        self.remove_button.setEnabled(selected)
        self.place_all_button.setEnabled(bool(model.session.actors) and not placing)
        self.cancel_button.setEnabled(placing)

    def _select_row(self, row: int) -> None:
        actor = self.actor_at(row)
        if actor is not None:
            self.model.select(actor)

    def _item_changed(self, item: QTableWidgetItem) -> None:
        actor = self.actor_at(item.row())
        if actor is None:
            return
        if item.column() == NAME and item.text() != actor.name:
            if not self.model.rename_actor(actor, item.text()):
                self._show_row(actor)  # refused or unchanged: show the name it keeps
        elif item.column() == LOCK:
            self.model.set_locked(actor, item.checkState() == Qt.CheckState.Checked)

    def _started(self) -> None:
        model = self.model
        done = model.batch_size - len(model.queue) - 1
        self.status.setText(f"Placing {done + 1} / {model.batch_size}: {model.placing_actor.name}")
        self.progress.setValue(round(1000 * done / max(model.batch_size, 1)))
        self._show_placements()
        self._enable()

    def _show_progress(self, progress: Progress) -> None:
        model = self.model
        done = model.batch_size - len(model.queue) - 1
        fraction, text = describe_progress(progress, model.placing_actor)
        self.status.setText(f"Placing {done + 1} / {model.batch_size}: {model.placing_actor.name}, {text}")
        self.progress.setValue(round(1000 * (done + fraction) / max(model.batch_size, 1)))

    def _ended(self, succeeded: bool) -> None:
        placed = ", ".join(actor.name for actor in self.model.last_placed)
        self.status.setText(f"Placed {placed}" if succeeded else
                            f"Stopped{' after placing ' + placed if placed else ''}")
        self.progress.setValue(1000 if succeeded else 0)
        self._show_placements()
        self._enable()

    def _show_inter(self) -> None:
        inter = self.model.inter_actor
        if inter is None:
            self.inter.setText("")
        else:
            text = (f"Between actors: closest {inter['closest_m']:.3f} m, touching in "
                    f"{inter['touching_frames']:.0%} of the frames")
            if inter["penetration_m"] > 0:
                text = f"<span style='color:#c0392b'>{text}: two bodies intersect</span>"
            self.inter.setText(text)
