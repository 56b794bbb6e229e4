"""The main window: 3D view over the timeline and weight curves, the actors and placement panels, menus and
settings."""

from __future__ import annotations

import sys
from dataclasses import asdict, fields
from pathlib import Path

from PySide6.QtCore import QPoint, QSettings, Qt
from PySide6.QtGui import QAction, QCloseEvent, QDragEnterEvent, QDropEvent, QKeySequence, QShowEvent
from PySide6.QtWidgets import (
    QDockWidget,
    QFrame,
    QLabel,
    QMainWindow,
    QMenu,
    QProgressBar,
    QScrollArea,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from app import dialogs, video, words
from app.actors import ActorsPanel
from app.curves import WeightCurves
from app.geometry import ViewOptions, class_legend
from app.model import StudioModel, object_label
from app.panel import PlacementPanel
from app.timeline import Timeline
from app.viewer import ViewWidget
from app.workers import TaskKind
from paak.classes import CLASS_NAMES, FURNITURE_CLASSES
from paak.io.formats import is_clip, is_scene, suffix_list
from paak.keyframes.weights import DEFAULT_METHOD, METHODS
from paak.session import SUFFIX, Config

MAX_RECENT = 8
NUDGE_M, NUDGE_DEG = 0.05, 5.0  # one nudge of the placed body: 5 cm or 5 degrees
TOGGLE_STYLE = ("QToolButton { padding: 3px 6px; border: 1px solid transparent; border-radius: 3px; }"
                "QToolButton:hover { border-color: #9bb8d9; }"
                "QToolButton:checked { background: #cfe2fb; border-color: #3d7cc9; color: #0b3d7a; }")
# What the designer may correct a picked object to: the furniture a body uses, the architecture, or nothing of it.
CORRECTABLE_CLASSES = (*FURNITURE_CLASSES, "floor", "wall", "objects")
OPTION_LABELS = {"colour_by_class": "Colour scene by &class", "show_contacts": "Show &contacts",
                 "show_candidates": "Show candidate &markers", "cutaway_walls": "Cut &away walls facing the camera"}


def _scrolling(panel: QWidget) -> QScrollArea:
    """A dock's panel in a vertical scroll area as wide as the panel asks."""
    scroll = QScrollArea(widgetResizable=True, frameShape=QFrame.Shape.NoFrame)
    scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    scroll.setWidget(panel)
    scroll.setMinimumWidth(panel.sizeHint().width() + scroll.verticalScrollBar().sizeHint().width())
    return scroll


class MainWindow(QMainWindow):
    """PAAK Studio's window; it owns the model and the views observing it."""

    def __init__(self, model: StudioModel | None = None, settings: QSettings | None = None) -> None:
        super().__init__()
        self.model = model if model is not None else StudioModel()
        self.settings = settings if settings is not None else QSettings()
        self.setAcceptDrops(True)
        self._shown = False
        self.view = ViewWidget(self.model)
        self.timeline = Timeline(self.model)
        self.timeline.playingChanged.connect(self.view.set_playing)
        self.curves = WeightCurves(self.model)
        self.panel = PlacementPanel(self.model)
        self.actors = ActorsPanel(self.model, lambda: self.choose_and_open("Add clip", dialogs.CLIP_FILTER))
        lower = QWidget()
        lower_layout = QVBoxLayout(lower)
        lower_layout.setContentsMargins(0, 0, 0, 0)
        lower_layout.addWidget(self.timeline)
        lower_layout.addWidget(self.curves, 1)
        self.splitter = QSplitter(Qt.Orientation.Vertical)
        self.splitter.addWidget(self.view)
        self.splitter.addWidget(lower)
        self.splitter.setStretchFactor(0, 3)
        self.splitter.setStretchFactor(1, 1)
        self.setCentralWidget(self.splitter)
        # The actors panel scrolls in a short window rather than adding its height to the placement panel's
        # minimum (the window could no longer be made as small as before).
        # The placement panel too: the touch-up report's lines would otherwise grow the window and resize the 3D view
        # (a new render process).
        features = QDockWidget.DockWidgetFeature
        for title, name, widget in (("Actors", "actors", _scrolling(self.actors)),
                                    ("Placement", "placement", _scrolling(self.panel))):
            dock = QDockWidget(title, self, objectName=name)
            dock.setFeatures(features.DockWidgetMovable | features.DockWidgetFloatable)
            dock.setWidget(widget)
            self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
            if name == "actors":
                self.actors_dock = dock
        self.task_label, self.task_bar = QLabel(), QProgressBar(maximum=1000, maximumWidth=220)
        self.statusBar().addPermanentWidget(self.task_label)
        self.statusBar().addPermanentWidget(self.task_bar)
        # Its room is kept while hidden: a status bar that grew when it showed would resize the 3D view,
        # and a new view size means a new render process.
        policy = self.task_bar.sizePolicy()
        policy.setRetainSizeWhenHidden(True)
        self.task_bar.setSizePolicy(policy)
        self.task_bar.hide()
        self._build_menus()
        self._restore_settings()

        model = self.model
        model.error.connect(lambda title, message: dialogs.show_error(self, title, message))
        model.modifiedChanged.connect(lambda _: self._update_title())
        model.sceneChanged.connect(self._update_title)
        model.projectSaved.connect(lambda path: (self._add_recent(path), self._update_title()))
        model.fileOpened.connect(self._remember)
        model.exported.connect(lambda path: self.statusBar().showMessage(f"Exported {path}", 8000))
        model.taskStarted.connect(self._task_started)
        model.taskProgress.connect(self._task_progress)
        model.taskEnded.connect(self._task_ended)
        model.pickedChanged.connect(self._picked)
        model.exclusionsChanged.connect(lambda: self.clear_exclusions_action.setEnabled(bool(model.session.exclude)))
        self.view.frameShown.connect(self._room_drawn)
        self.view.renderRestarted.connect(lambda message: self.statusBar().showMessage(message, 10_000))
        self._picked()
        self._update_title()

    # --- menus -----------------------------------------------------------------------------------

    def _action(self, menu, text: str, slot, shortcut: QKeySequence | str | None = None) -> QAction:
        action = QAction(text, self)
        if shortcut is not None:
            action.setShortcut(QKeySequence(shortcut))
        action.triggered.connect(slot)
        menu.addAction(action)
        return action

    def _build_menus(self) -> None:
        bar = self.menuBar()
        file = bar.addMenu("&File")
        self._action(file, "Open &Scene...", lambda: self.choose_and_open("Open scene", dialogs.SCENE_FILTER),
                     "Ctrl+Shift+O")
        self._action(file, "Add &Clip...", lambda: self.choose_and_open("Add clip", dialogs.CLIP_FILTER), "Ctrl+L")
        self._action(file, "&Open Project...", lambda: self.choose_and_open("Open project", dialogs.PROJECT_FILTER),
                     QKeySequence.StandardKey.Open)
        self.recent_menu = file.addMenu("&Recent Files")
        file.addSeparator()
        self._action(file, "&Save Project", self.save, QKeySequence.StandardKey.Save)
        self._action(file, "Save Project &As...", self.save_as, QKeySequence.StandardKey.SaveAs)
        self._action(file, "&Export GLB...", self.choose_export, "Ctrl+E")
        self._action(file, "Export &USDZ...", self.choose_export_usdz).setToolTip(words.USDZ)
        self._action(file, "Write &Labels Sidecar", self.write_labels_sidecar).setToolTip(words.AIM["sidecar"])
        self._action(file, "Export &Turntable Video...", lambda: self.choose_video(turntable=True)).setToolTip(
            words.VIDEO["turntable"])
        self._action(file, "Export &Playback Video...", lambda: self.choose_video(turntable=False)).setToolTip(
            words.VIDEO["playback"])
        self.cancel_video_action = self._action(file, "Cancel &Video Export", self.model.cancel_export)
        self.cancel_video_action.setEnabled(False)
        file.setToolTipsVisible(True)
        file.addSeparator()
        self._action(file, "&Quit", self.close, QKeySequence.StandardKey.Quit)

        edit = bar.addMenu("&Edit")
        undo = self.model.undo_stack.createUndoAction(self, "&Undo")
        undo.setShortcut(QKeySequence("Ctrl+Z"))
        redo = self.model.undo_stack.createRedoAction(self, "&Redo")
        redo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        edit.addActions([undo, redo])
        edit.addSeparator()
        self._action(edit, "&Duplicate Actor", lambda: self.model.duplicate_actor(), "Ctrl+D")
        self._action(edit, "Re&move Actor", lambda: self.model.remove_actor())
        edit.addSeparator()
        self._action(edit, "&Pin Current Frame", lambda: self.model.pin_frame(self.model.clip_frame), "K")
        self._action(edit, "&Zero Selected Frames", self.curves.zero_selection, QKeySequence.StandardKey.Delete)
        self._action(edit, "&Reset Weights to Method", self.model.reset_weights, "Ctrl+R")

        view = bar.addMenu("&View")
        self.option_actions: dict[str, QAction] = {}
        toolbar = self.addToolBar("View")
        toolbar.setObjectName("view_toolbar")
        # Some styles (Fusion, offscreen) draw a checked tool button much like an unchecked one: a toggle that is
        # on must look on.
        toolbar.setStyleSheet(TOGGLE_STYLE)
        self.toolbar = toolbar
        for name, label in OPTION_LABELS.items():
            action = QAction(label, self, checkable=True, toolTip=words.VIEW_OPTIONS[name])
            action.toggled.connect(lambda on, name=name: self.view.set_options(**{name: on}))
            view.addAction(action)
            toolbar.addAction(action)
            self.option_actions[name] = action
        view.addSeparator()
        toolbar.addSeparator()
        toolbar.addAction(self._action(view, "&Fit Scene", self.view.fit_scene, "F"))
        toolbar.addAction(self._action(view, "Frame &Body", self.view.frame_body, "B"))
        toolbar.addAction(self._action(view, "&Play / Pause", self.timeline.toggle, "Space"))

        placement = bar.addMenu("&Placement")
        self._action(placement, "&Run (Selected Actor)", lambda: self.model.run_placement(), "Ctrl+Return")
        self._action(placement, "Place &All", self.model.place_all, "Ctrl+Shift+Return")
        self._action(placement, "&Cancel", self.model.cancel_placement, "Escape")
        placement.addSeparator()
        for text, keys, move in (("Move &Left (-x)", "Alt+Left", (-NUDGE_M, 0, 0)),
                                 ("Move &Right (+x)", "Alt+Right", (NUDGE_M, 0, 0)),
                                 ("Move &Back (+y)", "Alt+Up", (0, NUDGE_M, 0)),
                                 ("Move &Front (-y)", "Alt+Down", (0, -NUDGE_M, 0)),
                                 ("&Turn Left", "Alt+[", (0, 0, NUDGE_DEG)),
                                 ("T&urn Right", "Alt+]", (0, 0, -NUDGE_DEG))):
            self._action(placement, text, lambda move=move: self.model.nudge(*move), keys)
        self._action(placement, "Re&fine from Here", self.model.refine_from_here, "Alt+R")
        placement.addSeparator()
        self.place_here_action = self._action(placement, "Place &Here (Picked Furniture)",
                                              lambda: self.model.place_here(), "P")
        self.exclude_action = self._action(placement, "E&xclude Picked Furniture", self.model.exclude_picked, "X")
        self.clear_exclusions_action = self._action(placement, "C&lear Excluded Areas", self.model.clear_exclusions)
        for action, key in ((self.place_here_action, "place_here"), (self.exclude_action, "exclude"),
                            (self.clear_exclusions_action, "clear_exclusions")):
            action.setToolTip(words.AIM[key])
        placement.setToolTipsVisible(True)
        self.context_menu = QMenu(self)
        self.context_menu.setToolTipsVisible(True)
        self.context_menu.addActions([self.place_here_action, self.exclude_action, self.clear_exclusions_action])
        self.class_menu = placement.addMenu("Set &Class of Picked")
        self.class_menu.setToolTipsVisible(True)
        for cls in CORRECTABLE_CLASSES:
            action = self.class_menu.addAction(cls.replace("_", " "), lambda cls=cls: self.model.set_picked_class(cls))
            action.setToolTip(words.AIM["set_class"])
        self.class_menu.setEnabled(False)
        self.context_menu.addMenu(self.class_menu)
        self.view.contextRequested.connect(self._view_menu)
        self.place_on_menu = placement.addMenu("Place &On")
        self.place_on_menu.setToolTipsVisible(True)
        self.model.sceneChanged.connect(self._fill_place_on)
        self._fill_place_on()

        help_menu = bar.addMenu("&Help")
        self._action(help_menu, "&Quick Guide", lambda: dialogs.show_help(self, "PAAK Studio", words.GUIDE),
                     QKeySequence.StandardKey.HelpContents)
        self._action(help_menu, "&Keyboard Shortcuts",
                     lambda: dialogs.show_help(self, "Keyboard shortcuts", self.shortcuts_html()))
        self._action(help_menu, "&Class Colours", lambda: dialogs.show_help(self, "Class colours", self.legend_html()))

    def _room_drawn(self) -> None:
        """Once the view has drawn a room, start the placement process (not before: its imports would take a core
        from the first frames)."""
        if self.view.shown is not None and self.view.shown.scene is not None:
            self.view.frameShown.disconnect(self._room_drawn)
            self.model.start_placer()

    def _view_menu(self, position: QPoint) -> None:
        """The view's right-click menu: what to do with the furniture just picked (not blocking: popup)."""
        picked = self.model.picked is not None
        self.place_here_action.setEnabled(picked)
        self.exclude_action.setEnabled(picked)
        self.class_menu.setEnabled(picked)
        self.clear_exclusions_action.setEnabled(bool(self.model.session.exclude))
        self.context_menu.popup(position)

    def _picked(self) -> None:
        """The picked furniture's name in the status bar; the aim actions on once something is picked."""
        name = self.model.picked_name()
        self.statusBar().showMessage(f"Picked {name}: P places the selected actor here, X keeps everyone out"
                                     if name else "", 0)
        for action in (self.place_here_action, self.exclude_action, self.class_menu):
            action.setEnabled(bool(name))

    def write_labels_sidecar(self) -> None:
        """File > Write Labels Sidecar: the class corrections into the scene's sidecar, said in the status bar."""
        written = self.model.write_labels_sidecar()
        if written is not None:
            self.statusBar().showMessage(f"Class corrections written to {written}", 5000)

    def legend_html(self) -> str:
        """What each colour means with "Colour scene by class" on: the classes of the open scene, largest first."""
        scene = self.model.scene
        if scene is None:
            return "Open a scene to see its classes."
        swatches = "".join(
            f"<tr><td bgcolor='#{round(255 * r):02x}{round(255 * g):02x}{round(255 * b):02x}' width='28'></td>"
            f"<td>{name.replace('_', ' ')}</td></tr>" for name, (r, g, b) in class_legend(scene.mesh.face_class))
        return f"<p>With <i>Colour scene by class</i> on, and for the contact dots:</p><table>{swatches}</table>"

    def _fill_place_on(self) -> None:
        """One entry per piece of furniture a body can use in the open scene: Run restricted to it and around."""
        self.place_on_menu.clear()
        scene = self.model.scene
        if scene is None:
            return
        for index, kind in enumerate(scene.mesh.object_classes):
            if CLASS_NAMES[kind] in FURNITURE_CLASSES:
                action = self.place_on_menu.addAction(object_label(scene.mesh, index))
                action.setToolTip("Place the selected actor on this and around it, the rest of the room left out")
                action.triggered.connect(lambda checked=False, index=index: self.model.place_on(index))

    def shortcuts_html(self) -> str:
        """Every menu command with a shortcut, as a table (read from the menus, so it cannot drift)."""
        rows = []
        for menu_action in self.menuBar().actions():
            for action in menu_action.menu().actions():
                if not action.shortcut().isEmpty():
                    keys = action.shortcut().toString(QKeySequence.SequenceFormat.NativeText)
                    rows.append(f"<tr><td>{action.text().replace('&', '')}</td><td><b>{keys}</b></td></tr>")
        view = "".join(f"<tr><td>{what}</td><td><b>{how}</b></td></tr>" for what, how in words.MOUSE)
        return f"<table cellspacing='6'>{''.join(rows)}{view}</table>"

    # --- files -----------------------------------------------------------------------------------

    def _folder(self) -> str:
        return str(self.settings.value("last_folder", str(Path.home())))

    def _remember(self, path: str) -> None:
        self.settings.setValue("last_folder", str(Path(path).parent))
        self._add_recent(path)

    def _add_recent(self, path: str) -> None:
        recent = [p for p in self.recent_files() if p != str(path)]
        self.settings.setValue("recent_files", [str(path), *recent][:MAX_RECENT])
        self._fill_recent()

    def recent_files(self) -> list[str]:
        """Recently opened files, newest first."""
        value = self.settings.value("recent_files", [])
        return [value] if isinstance(value, str) else list(value or [])

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for path in self.recent_files():
            self.recent_menu.addAction(Path(path).name, lambda path=path: self.open_path(path)).setToolTip(path)
        self.recent_menu.setEnabled(bool(self.recent_files()))

    def _may_discard(self, action: str) -> bool:
        """True when nothing unsaved would be lost (after asking and maybe saving)."""
        if not self.model.modified:
            return True
        answer = dialogs.ask_save_changes(self, action)
        return answer == "discard" or (answer == "save" and self.save())

    def open_path(self, path: str) -> None:
        """Open a scene or project by its file type, or add a clip as a new actor (undoable: nothing is lost)."""
        # Unsaved work is asked about once the file has loaded (a broken file fails without a question), and a
        # file becomes recent once it is in use (model.fileOpened), so a failed one is not listed.
        if path.lower().endswith(".json"):
            self.model.open_project(path, confirm=lambda: self._may_discard("opening another project"))
        elif is_scene(path):
            self.model.open_scene(path, confirm=lambda: not any(a.placed for a in self.model.session.actors)
                                  or self._may_discard("replacing the scene"))
        elif is_clip(path):
            self.model.add_clip(path)
        else:
            dialogs.show_error(self, "Cannot open file", f"{path}: not a scene ({suffix_list('scene')}), "
                                                         f"clip ({suffix_list('clip')}) or project (.json)")

    def choose_and_open(self, title: str, file_filter: str) -> None:
        """Ask for a file (scene, clip or project, by ``file_filter``) and open it."""
        path = dialogs.open_path(self, title, self._folder(), file_filter)
        if path:
            self.open_path(path)

    def save(self) -> bool:
        """Save to the project's file, asking for one the first time."""
        if self.model.project_path is None:
            return self.save_as()
        return self.model.save_project(self.model.project_path)

    def save_as(self) -> bool:
        """Ask for a project file and save to it."""
        default = str(Path(self._folder()) / f"{self._stem('untitled')}{SUFFIX}")
        path = dialogs.save_path(self, "Save project", default, dialogs.PROJECT_FILTER)
        if not path:
            return False
        if not path.lower().endswith(".json"):
            path += SUFFIX  # what File > Open and the recent files recognise as a project
        self.settings.setValue("last_folder", str(Path(path).parent))
        return self.model.save_project(path)

    def _stem(self, default: str) -> str:
        """The project's file name without its suffix, else the scene's, else ``default``."""
        if self.model.project_path is not None:
            return Path(self.model.project_path).name.removesuffix(SUFFIX).removesuffix(".json")
        return Path(self.model.session.scene_path or default).stem

    def choose_export(self) -> None:
        """Ask for a GLB file and export the scene with every actor to it."""
        default = str(Path(self._folder()) / f"{self._stem('scene')}.glb")
        path = dialogs.save_path(self, "Export GLB", default, dialogs.GLB_FILTER)
        if path:
            self.model.export_glb(path)

    def choose_export_usdz(self) -> None:
        """Ask for a USDZ (or USDA) file and export the scene with every actor to it."""
        default = str(Path(self._folder()) / f"{self._stem('scene')}.usdz")
        path = dialogs.save_path(self, "Export USDZ", default, dialogs.USD_FILTER)
        if path:
            self.model.export_usdz(path if Path(path).suffix.lower() in (".usdz", ".usda") else f"{path}.usdz")

    def choose_video(self, turntable: bool) -> None:
        """Ask for a GIF or PNG file and write a turntable of the view (or the timeline played) to it."""
        default = str(Path(self._folder()) / f"{self._stem('scene')}_{'turntable' if turntable else 'playback'}.gif")
        path = dialogs.save_path(self, "Export video", default, dialogs.VIDEO_FILTER)
        if path:
            self.export_video(path if Path(path).suffix.lower() in video.SUFFIXES else f"{path}.gif", turntable)

    def export_video(self, path: str, turntable: bool, frames: int = video.TURNTABLE_FRAMES) -> None:
        """Write the view turning around its target in ``frames`` steps, or the scene's timeline played from the
        view's camera, to an animated GIF or PNG."""
        state = self.view.state()
        if turntable:
            requests, fps = video.turntable(state.request, frames), video.TURNTABLE_FPS
        else:
            requests = [self.view.state(frame).request for frame in range(self.model.timeline_frames)]
            fps = self.model.fps
        if self.model.export_video(path, requests, state.scene, state.bodies, fps) is not None:
            self.cancel_video_action.setEnabled(True)  # until the model's taskEnded (``_task_ended``)

    def dragEnterEvent(self, event: QDragEnterEvent) -> None:
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dropEvent(self, event: QDropEvent) -> None:
        for url in event.mimeData().urls():
            if url.isLocalFile():
                self.open_path(url.toLocalFile())
        event.acceptProposedAction()

    # --- status and settings ---------------------------------------------------------------------

    def _task_started(self, name: str, label: str) -> None:
        if name != TaskKind.PLACE:
            self.task_label.setText(label)
            self.task_bar.setValue(0)
            self.task_bar.show()

    def _task_progress(self, name: str, fraction: float, message: str) -> None:
        self.task_bar.setValue(round(1000 * fraction))
        self.task_label.setText(message)

    def _task_ended(self, name: str) -> None:
        # Through the model's signal, connected before any task starts: a video written quickly ended before a
        # connection to its own task's ``ended`` was made, and Cancel Video Export stayed enabled.
        if name == TaskKind.EXPORT and not self.model.busy(TaskKind.EXPORT):
            self.cancel_video_action.setEnabled(False)
        if not any(self.model.busy(other) for other in TaskKind if other != TaskKind.PLACE):
            self.task_bar.hide()
            self.task_label.clear()

    def _update_title(self) -> None:
        model = self.model
        parts = [Path(p).name for p in (model.project_path, model.session.scene_path) if p]
        self.setWindowTitle(f"{' - '.join(parts) or 'untitled'}{' *' if model.modified else ''} - PAAK Studio")

    def _restore_settings(self) -> None:
        geometry = self.settings.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        for name, action in self.option_actions.items():
            default = getattr(ViewOptions(), name)
            action.setChecked(str(self.settings.value(f"view/{name}", default)).lower() == "true")
        saved = {f.name: self.settings.value(f"config/{f.name}") for f in fields(Config)}
        try:
            config = {f.name: type(getattr(Config(), f.name))(saved[f.name]) for f in fields(Config)
                      if saved[f.name] is not None}
            if config.get("method", DEFAULT_METHOD) in METHODS:
                self.model.restore_config(Config(**config))
        except (TypeError, ValueError):
            pass  # settings from another version: keep the defaults
        self._fill_recent()

    def _save_settings(self) -> None:
        self.settings.setValue("window/geometry", self.saveGeometry())
        for name, action in self.option_actions.items():
            self.settings.setValue(f"view/{name}", action.isChecked())
        for name, value in asdict(self.model.defaults).items():
            self.settings.setValue(f"config/{name}", value)
        self.settings.sync()

    def showEvent(self, event: QShowEvent) -> None:
        super().showEvent(event)
        if not self._shown:  # sized once the window has its size: the actors panel all it asks, the rest below
            self._shown = True
            self.resizeDocks([self.actors_dock], [self.actors.sizeHint().height()], Qt.Orientation.Vertical)

    def closeEvent(self, event: QCloseEvent) -> None:
        if not self._may_discard("closing"):
            event.ignore()
            return
        self._save_settings()
        self.shutdown()
        event.accept()

    def shutdown(self) -> None:
        """Stop the model's timers, workers and placement process, and the render thread."""
        if not self.model.shutdown():
            print("paak-studio: a background task did not finish within 30 s of closing", file=sys.stderr)
        self.view.shutdown()
