"""The placement panel, for the selected actor: method, lambdas and search settings, Run/Cancel with progress,
candidates, metrics."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from app import words
from app.model import StudioModel
from app.touchup_box import TouchUpBox
from paak.keyframes.weights import METHODS
from paak.metrics import doubts
from paak.session import Actor

if TYPE_CHECKING:
    from paak.placement import Candidate, Progress

METRIC_LABELS = {"non_collision": "Non-collision", "contact": "Contact", "semantic_match": "Semantic match",
                 "foot_floor": "Foot-floor", "pass_through": "Pass-through"}
DOUBT_COLOUR = "#c0392b"
DOUBT_ADVICE = "Pick another candidate, pin the frames that matter, or Run again."


def describe_progress(progress: Progress, actor: Actor) -> tuple[float, str]:
    """The fraction of an actor's search done and a line saying which phase it is in."""
    if progress.phase == "score":
        text = f"Scoring {progress.candidates_scored} / {progress.candidates_total} candidates"
    else:
        text = f"Refining {actor.config.seeds} seeds: iteration {progress.iteration + 1} / {progress.iterations}"
    if progress.best is not None:  # while refining, the seed ahead now (Adam's steps may raise its energy)
        text += f"   {'best' if progress.phase == 'score' else 'leading seed'} E = {progress.best.energy:.2f}"
    return progress.fraction, text


def describe_energy(candidate: Candidate) -> str:
    """A candidate's energy as the lists show it ("E 916"), or that it was moved by hand (its energy unknown)."""
    return f"E {candidate.energy:.0f}" if np.isfinite(candidate.energy) else "moved by hand"


def _spin(low: float, high: float, step: float, decimals: int) -> QDoubleSpinBox:
    box = QDoubleSpinBox(minimum=low, maximum=high, singleStep=step, decimals=decimals)
    box.setKeyboardTracking(False)
    return box


class PlacementPanel(QWidget):
    """The selected actor's settings in, its candidates and metrics out; every change goes through the model."""

    def __init__(self, model: StudioModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.method = QComboBox()
        self.method.addItems(list(METHODS))
        self.lambda_s, self.lambda_m = _spin(0, 10, 0.1, 2), _spin(0, 10, 0.05, 2)
        self.grid_step = _spin(0.05, 1.0, 0.05, 2)
        self.grid_step.setSuffix(" m")
        self.seeds = QSpinBox(minimum=1, maximum=50)
        self.settings = settings = QGroupBox("Keyframes and search")
        form = QFormLayout(settings)
        form.addRow("Method", self.method)
        form.addRow("λ_s (semantic)", self.lambda_s)
        form.addRow("λ_m (motion)", self.lambda_m)
        form.addRow("Grid step", self.grid_step)
        form.addRow("Refined seeds", self.seeds)
        self.run_button, self.cancel_button = QPushButton("Run placement"), QPushButton("Cancel")
        self.progress = QProgressBar(maximum=1000, textVisible=True)
        self.status = QLabel("Ready")
        # Wrapped, not widening the panel: a wider panel would shrink the 3D view, and a new view size
        # means a new render process.
        self.status.setWordWrap(True)
        self.status.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
        self.candidates = QListWidget(minimumHeight=48)  # three rows: room for the actors panel in a short window
        self.metrics = QLabel("No placement yet")
        self.metrics.setWordWrap(True)
        for widget, key in ((self.method, "method"), (self.lambda_s, "lambda_s"), (self.lambda_m, "lambda_m"),
                            (self.grid_step, "grid_step"), (self.seeds, "seeds"), (self.run_button, "run"),
                            (self.cancel_button, "cancel"), (self.candidates, "candidates")):
            widget.setToolTip(words.SETTINGS[key])
        self.metrics.setToolTip("<br>".join(f"<b>{METRIC_LABELS[name]}</b>: {text}"
                                            for name, text in words.METRICS.items()))
        buttons = QHBoxLayout()
        buttons.addWidget(self.run_button)
        buttons.addWidget(self.cancel_button)
        layout = QVBoxLayout(self)
        layout.addWidget(settings)
        layout.addLayout(buttons)
        layout.addWidget(self.progress)
        layout.addWidget(self.status)
        layout.addWidget(QLabel("Candidates (lowest energy first)"))
        layout.addWidget(self.candidates, 1)
        layout.addWidget(QLabel("Metrics"))
        layout.addWidget(self.metrics)
        self.touch_up = TouchUpBox(model)
        layout.addWidget(self.touch_up)

        self.method.currentTextChanged.connect(lambda text: model.set_config(method=text))
        self.lambda_s.valueChanged.connect(lambda value: model.set_config(lambda_s=value))
        self.lambda_m.valueChanged.connect(lambda value: model.set_config(lambda_m=value))
        self.grid_step.valueChanged.connect(lambda value: model.set_config(grid_step=value))
        self.seeds.valueChanged.connect(lambda value: model.set_config(seeds=value))
        self.run_button.clicked.connect(lambda: model.run_placement())  # not clicked's ``checked`` as an argument
        self.cancel_button.clicked.connect(model.cancel_placement)
        self.candidates.currentRowChanged.connect(model.choose)
        model.configChanged.connect(self._show_config)
        model.placementProgress.connect(self._show_progress)
        model.placementEnded.connect(self._ended)
        model.placementChanged.connect(lambda actor: actor in (None, model.actor) and self._show_placement())
        model.metricsChanged.connect(self._show_metrics)
        model.candidateMeasured.connect(lambda actor: actor is model.actor and self._show_placement())
        model.placementStarted.connect(self._started)
        model.selectionChanged.connect(self._show_actor)
        model.actorsChanged.connect(self._show_actor)
        model.configChanged.connect(self._show_state)
        model.weightsChanged.connect(self._show_state)
        model.exclusionsChanged.connect(self._show_state)
        self._show_actor()

    def _show_actor(self) -> None:
        self._show_config()
        self._show_placement()
        self._show_metrics()
        self._show_state()
        self._enable()

    def _show_state(self) -> None:
        """The progress and status line of the selected actor (not of another actor's run, or of an old one)."""
        model, actor = self.model, self.model.actor
        if model.placing and actor is model.placing_actor:
            return
        self.progress.setValue(0)
        if actor is None:
            self.status.setText("Ready")
        elif model.placement_stale(actor):
            self.status.setText(f"<b>{actor.name}: settings, weights or excluded areas changed since this "
                                "placement</b>: the "
                                "candidates and metrics below are out of date; Run to update them.")
        elif actor.placed:
            self.status.setText(f"{actor.name}: placed")
        else:
            self.status.setText(f"{actor.name}: not placed yet")

    def _enable(self) -> None:
        placing, selected = self.model.placing, self.model.actor is not None
        self.settings.setEnabled(selected)
        self.run_button.setEnabled(selected and not placing)
        self.cancel_button.setEnabled(placing)

    def _started(self) -> None:
        actor, model = self.model.placing_actor, self.model
        batch = f" ({model.batch_size - len(model.queue)} / {model.batch_size})" if model.batch_size > 1 else ""
        self.status.setText(f"Placing {actor.name}{batch}: scoring candidates...")
        self.progress.setValue(0)
        self._enable()

    def _show_config(self) -> None:
        config = self.model.config
        for widget, value in ((self.method, config.method), (self.lambda_s, config.lambda_s),
                              (self.lambda_m, config.lambda_m), (self.grid_step, config.grid_step),
                              (self.seeds, config.seeds)):
            widget.blockSignals(True)
            if isinstance(widget, QComboBox):
                widget.setCurrentText(value)
            else:
                widget.setValue(value)
            widget.blockSignals(False)

    def _show_progress(self, progress: Progress) -> None:
        actor = self.model.placing_actor
        fraction, text = describe_progress(progress, actor)
        self.status.setText(f"{actor.name}: {text}")
        self.progress.setValue(round(1000 * fraction))

    def _ended(self, succeeded: bool) -> None:
        self.progress.setValue(1000 if succeeded else 0)
        self.status.setText("Done" if succeeded else "Cancelled")
        self._enable()

    def _show_placement(self) -> None:
        model = self.model
        self.candidates.blockSignals(True)
        self.candidates.clear()
        for index, candidate in enumerate(model.candidates):
            x, y, _ = candidate.translation
            energy = describe_energy(candidate)
            metrics = model.candidate_metrics(candidate)
            found = [] if metrics is None else doubts(metrics)
            mark = "⚠ " if found else ""
            self.candidates.addItem(f"{mark}{index + 1}. {energy}  at ({x:.2f}, {y:.2f})  "
                                    f"{candidate.yaw_deg % 360:.0f}°")
            item = self.candidates.item(index)
            if found:
                item.setForeground(QColor(DOUBT_COLOUR))
                item.setToolTip("<br>".join(f"⚠ {doubt[0].upper()}{doubt[1:]}" for doubt in found))
            else:
                item.setToolTip("Not measured yet" if metrics is None else "No doubts: every metric reads well")
        self.candidates.setCurrentRow(model.chosen)
        self.candidates.blockSignals(False)

    def _show_metrics(self) -> None:
        model = self.model
        if model.metrics is not None:
            values = model.metrics.as_dict()
            lines = [f"{METRIC_LABELS.get(k, k)}: {v:.3f}" for k, v in values.items()]
            found = doubts(model.metrics)
            lines += [f"<b style='color:{DOUBT_COLOUR}'>⚠ {doubt[0].upper()}{doubt[1:]}</b>" for doubt in found]
            if found:
                lines.append(DOUBT_ADVICE)
            self.metrics.setText("<br>".join(lines))
        else:
            self.metrics.setText("Measuring..." if model.candidates else "No placement yet")
