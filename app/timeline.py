"""Play, pause and scrub through the scene's timeline (every actor together) with a frame counter."""

from __future__ import annotations

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QSlider, QStyle, QToolButton, QWidget

from app.model import StudioModel


class Timeline(QWidget):
    """A play button, a scene-frame slider and ``frame / frames  time s @ fps``."""

    playingChanged = Signal(bool)

    def __init__(self, model: StudioModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.play_button = QToolButton(checkable=True, toolTip="Play / pause (Space)")
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.label = QLabel()
        self.label.setMinimumWidth(190)
        self.timer = QTimer(self, timeout=self._tick)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(4, 0, 4, 0)
        layout.addWidget(self.play_button)
        layout.addWidget(self.slider, 1)
        layout.addWidget(self.label)
        self.play_button.toggled.connect(self.set_playing)
        self.slider.valueChanged.connect(model.set_frame)
        model.timelineChanged.connect(self._timeline_changed)
        model.frameChanged.connect(self._frame_changed)
        self.set_playing(False)
        self._timeline_changed()

    @property
    def playing(self) -> bool:
        """Whether the timeline is playing."""
        return self.timer.isActive()

    def set_playing(self, playing: bool) -> None:
        """Start or stop playback at the clips' frame rate."""
        was_playing = self.playing
        if playing and self.model.timeline_frames > 1:
            self.timer.start(round(1000 / self.model.fps))
        else:
            self.timer.stop()
        if self.playing != was_playing:
            self.playingChanged.emit(self.playing)
        icon = QStyle.StandardPixmap.SP_MediaPause if self.playing else QStyle.StandardPixmap.SP_MediaPlay
        self.play_button.setIcon(self.style().standardIcon(icon))
        self.play_button.blockSignals(True)
        self.play_button.setChecked(self.playing)
        self.play_button.blockSignals(False)

    def toggle(self) -> None:
        """Play if paused, pause if playing."""
        self.set_playing(not self.playing)

    def _tick(self) -> None:
        self.model.set_frame((self.model.frame + 1) % max(self.model.timeline_frames, 1))

    def _timeline_changed(self) -> None:
        frames = self.model.timeline_frames
        if frames <= 1:
            self.set_playing(False)
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(frames - 1, 0))
        self.slider.blockSignals(False)
        self.slider.setEnabled(frames > 0)
        self._frame_changed(self.model.frame)

    def _frame_changed(self, frame: int) -> None:
        self.slider.blockSignals(True)
        self.slider.setValue(frame)
        self.slider.blockSignals(False)
        frames, fps = self.model.timeline_frames, self.model.fps
        # Frames are numbered from 0 everywhere (the curves' axis, --frame, the JSON records): the label shows the
        # last frame's number, not the count, so "frame 85 / 85" is the end.
        self.label.setText(f"frame {frame} / {max(frames - 1, 0)}   {frame / fps:5.2f} s @ {fps:g} fps")
