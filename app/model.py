"""The application's state (scene, clip, weights and their edits, placement) with Qt signals for the views.

Heavy work (scene grids, clip preparation, weights, placement, metrics, export) runs on worker threads;
the model applies their results in the GUI thread and reports failures through ``error``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

# Imported here, in the GUI thread before any window shows, rather than lazily by torch's autograd on the first
# gradient with given grad outputs (the active method's W_d): that import pulls sympy, about 0.4 s of which
# 0.15-0.3 s holds the GIL in one piece, which froze the event loop while a worker weighed a clip.
import torch.fx.experimental.symbolic_shapes  # noqa: F401
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from app.placement_process import PlacementProcess
from app.project import Config, Project, read_project, write_project
from app.workers import Task, TaskKind, TaskRunner
from paak.errors import InputError
from paak.io.gltf_export import PlacedBody, export_glb, scene_export_meshes
from paak.keyframes.weights import KeyframeWeights, with_overrides
from paak.metrics import Metrics
from paak.pipeline import PreparedClip, prepare_clip, weigh
from paak.placement import Candidate, Progress
from paak.scene import Scene, load_scene

DRAG_COMMAND = 1  # QUndoCommand id: consecutive updates of one drag merge into one undo step


def weights_for(prepared: PreparedClip, config: Config) -> KeyframeWeights:
    """The configured method's weights with the configured lambdas."""
    return weigh(prepared, config.method, lambda_s=config.lambda_s, lambda_m=config.lambda_m)


def _weighing(config: Config) -> tuple[str, float, float]:
    """The settings the method's weights depend on."""
    return config.method, config.lambda_s, config.lambda_m


def describe(error: Exception) -> str:
    """One line for a dialog: ``path: problem`` for bad input, the type and message otherwise."""
    return str(error) if isinstance(error, InputError) else f"{type(error).__name__}: {error}"


class SetWeights(QUndoCommand):
    """Replace the weights in use; drags of one gesture merge.

    A change of method or lambda also carries the (config, method weights) pairs before and after, so
    that undo brings back the method that the restored weights came from."""

    def __init__(self, model: StudioModel, before: np.ndarray, after: np.ndarray, text: str,
                 gesture: int | None = None,
                 methods: tuple[tuple[Config, KeyframeWeights], tuple[Config, KeyframeWeights]] | None = None) -> None:
        super().__init__(text)
        self.model, self.before, self.after, self.gesture = model, before.copy(), after.copy(), gesture
        self.methods = methods

    def id(self) -> int:
        return DRAG_COMMAND if self.gesture is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SetWeights) or other.gesture != self.gesture:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        if self.methods is not None:
            self.model._apply_method(*self.methods[1])
        self.model._apply_used(self.after)

    def undo(self) -> None:
        if self.methods is not None:
            self.model._apply_method(*self.methods[0])
        self.model._apply_used(self.before)


class StudioModel(QObject):
    """Scene, clip, weights (method and edited), placement and the current frame."""

    sceneChanged = Signal()
    clipChanged = Signal()
    weightsChanged = Signal()
    frameChanged = Signal(int)
    configChanged = Signal()
    placementChanged = Signal()  # candidates or the chosen one
    metricsChanged = Signal()
    liveChanged = Signal()  # the best seed so far while a search runs
    placementStarted = Signal()
    placementProgress = Signal(object)  # paak.placement.Progress
    placementEnded = Signal(bool)  # True when a result arrived, False on cancel or failure
    taskStarted = Signal(str, str)  # TaskKind, label
    taskProgress = Signal(str, float, str)  # TaskKind, fraction, message
    taskEnded = Signal(str)  # TaskKind
    modifiedChanged = Signal(bool)
    projectSaved = Signal(str)
    exported = Signal(str)
    error = Signal(str, str)  # title, message

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__()
        self.runner = runner if runner is not None else TaskRunner()
        self.placer = PlacementProcess()
        self.placer.start()
        self.undo_stack = QUndoStack(self)
        self.scene_path: str | None = None
        self.scene: Scene | None = None
        self.clip_path: str | None = None
        self.prepared: PreparedClip | None = None
        self.config = Config()
        self.weights: KeyframeWeights | None = None  # the method's
        self.used: np.ndarray | None = None  # the weights in use (edited)
        self.candidates: list[Candidate] = []
        self.chosen = -1
        self.metrics: Metrics | None = None
        self.live: Candidate | None = None
        self.frame = 0
        self.modified = False
        self.project_path: str | None = None
        self._placement: Task | None = None
        self._latest: dict[str, Task] = {}  # the last started task of each name

    # --- state queries ---------------------------------------------------------------------------

    @property
    def frames(self) -> int:
        """Frames in the clip (0 without one)."""
        return 0 if self.prepared is None else len(self.prepared.body.vertices)

    @property
    def fps(self) -> float:
        """The clip's frame rate."""
        return 30.0 if self.prepared is None else float(self.prepared.body.fps)

    @property
    def edited(self) -> bool:
        """Whether the weights in use differ from the method's."""
        return self.used is not None and self.weights is not None and not np.array_equal(self.used, self.weights.used)

    @property
    def placing(self) -> bool:
        """Whether a placement search is running."""
        return self._placement is not None

    def busy(self, kind: TaskKind) -> bool:
        """Whether a task of that kind is running."""
        return bool(self.runner.running(kind))

    def display_transform(self) -> np.ndarray:
        """Where the body is drawn: the live seed while searching, else the chosen candidate, else the clip frame."""
        if self.live is not None:
            return self.live.transform
        if 0 <= self.chosen < len(self.candidates):
            return self.candidates[self.chosen].transform
        return np.eye(4)

    # --- loading ---------------------------------------------------------------------------------

    def _start(self, kind: TaskKind, label: str, job, succeeded, failure_title: str, **callbacks) -> Task:
        """Run ``job`` in a worker; of several tasks of one kind, only the last started one's result counts."""
        def failed(error: Exception) -> None:
            self.error.emit(failure_title, describe(error))

        def latest_succeeded(result: object) -> None:
            if self._latest.get(kind) is task:
                succeeded(result)

        self.taskStarted.emit(kind, label)
        task = self.runner.start(kind, job, succeeded=latest_succeeded, failed=callbacks.pop("failed", failed),
                                 ended=lambda: self.taskEnded.emit(kind), **callbacks)
        self._latest[kind] = task
        return task

    def _progress(self, kind: TaskKind):
        return lambda payload: self.taskProgress.emit(kind, *payload)

    def open_scene(self, path: str | Path) -> Task:
        """Load a scene and its grids in a worker; on success it replaces the scene and clears the placement."""
        path = str(path)

        def job(report, cancelled):
            return load_scene(path, progress=lambda fraction, message: report((fraction, message)))

        return self._start(TaskKind.SCENE, f"Loading {Path(path).name}", job,
                           lambda scene: self._set_scene(path, scene), "Cannot open scene",
                           progressed=self._progress(TaskKind.SCENE))

    def open_clip(self, path: str | Path) -> Task:
        """Prepare a clip and its weights in a worker; on success it replaces the clip, weights and placement."""
        path, config = str(path), self.config

        def job(report, cancelled):
            report((0.1, "posing the body"))
            prepared = prepare_clip(path)
            report((0.8, "keyframe weights"))
            return prepared, weights_for(prepared, config)

        def apply(result: tuple[PreparedClip, KeyframeWeights]) -> None:
            self._set_clip(path, *result)
            if self.config != config:  # the method or a lambda changed while the clip was being prepared
                self._reweigh(config)

        return self._start(TaskKind.CLIP, f"Preparing {Path(path).name}", job, apply, "Cannot open clip",
                           progressed=self._progress(TaskKind.CLIP))

    def _set_scene(self, path: str, scene: Scene) -> None:
        self.cancel_placement()
        self.scene_path, self.scene = path, scene
        self._clear_placement()
        self._send_to_placer()
        self.sceneChanged.emit()
        self._set_modified(self.modified or self.project_path is not None)

    def _set_clip(self, path: str, prepared: PreparedClip, weights: KeyframeWeights, used: np.ndarray | None = None,
                  frame: int = 0) -> None:
        self.cancel_placement()
        self.clip_path, self.prepared, self.weights = path, prepared, weights
        self.used = (weights.used if used is None else used).astype(float).copy()
        self.frame = min(max(frame, 0), self.frames - 1)
        self.undo_stack.clear()
        self._clear_placement()
        self._send_to_placer()
        self.clipChanged.emit()
        self.weightsChanged.emit()
        self.frameChanged.emit(self.frame)
        self._set_modified(self.project_path is not None)

    def _send_to_placer(self) -> None:
        """Hand new inputs to the placement process now rather than when Run is pressed."""
        scene, prepared = self.scene, self.prepared
        # A failure here is not the user's concern: the next run starts the process afresh and reports.
        self.runner.start("send", lambda report, cancelled: self.placer.load(scene, prepared),
                          failed=lambda error: None)

    # --- settings and weights --------------------------------------------------------------------

    def set_config(self, **changes: object) -> None:
        """Change settings; a new method or lambda recomputes the method's weights (in use, undoably)."""
        if self._replace_config(dataclasses.replace(self.config, **changes)):
            self._set_modified(True)

    def restore_config(self, config: Config) -> None:
        """Settings remembered from an earlier run: applied like ``set_config`` but not an unsaved change."""
        self._replace_config(config)

    def _replace_config(self, config: Config) -> bool:
        """Take ``config``, reweighing if the method or a lambda changed; whether anything changed."""
        old, self.config = self.config, config
        if config == old:
            return False
        self.configChanged.emit()
        self._reweigh(old)
        return True

    def _reweigh(self, old: Config) -> None:
        """Recompute the method's weights in a worker if the method or a lambda differs from ``old``'s."""
        if self.prepared is None or _weighing(self.config) == _weighing(old):
            return
        prepared, config, before = self.prepared, self.config, (old, self.weights)

        def applied(weights: KeyframeWeights) -> None:
            if self.prepared is prepared and _weighing(self.config) == _weighing(config):
                self.undo_stack.push(SetWeights(self, self.used, weights.used, f"{config.method} weights",
                                                methods=(before, (config, weights))))

        self._start(TaskKind.WEIGH, f"Weighing frames ({config.method})", lambda report, cancelled:
                    weights_for(prepared, config), applied, "Cannot compute the weights")

    def _apply_method(self, config: Config, weights: KeyframeWeights) -> None:
        """Put back a method's settings and weights (undo and redo of a method change)."""
        changed = _weighing(config) != _weighing(self.config)
        self.config = dataclasses.replace(self.config, method=config.method, lambda_s=config.lambda_s,
                                          lambda_m=config.lambda_m)
        self.weights = weights
        if changed:
            self.configChanged.emit()

    def _apply_used(self, used: np.ndarray) -> None:
        self.used = used.copy()
        self.weightsChanged.emit()
        self._set_modified(True)

    def _edit(self, after: np.ndarray, text: str, gesture: int | None = None) -> bool:
        if self.used is None:
            return False
        if after.sum() <= 0:
            self.error.emit("Cannot edit the weights", "at least one frame must keep a weight above zero")
            return False
        self.undo_stack.push(SetWeights(self, self.used, after, text, gesture))
        return True

    def pin_frame(self, frame: int) -> bool:
        """Make a frame a keyframe: its weight becomes 1 or the current maximum, whichever is larger."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(1.0, float(self.used.max()))
        return self._edit(after, f"Pin frame {frame}")

    def drag_weight(self, frame: int, value: float, gesture: int) -> bool:
        """Set one frame's weight (not below 0); calls with the same gesture are one undo step."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(0.0, float(value))
        return self._edit(after, f"Set weight of frame {frame}", gesture)

    def zero_range(self, first: int, last: int) -> bool:
        """Set the weights of frames first..last (inclusive) to zero."""
        if self.used is None:
            return False
        first, last = sorted((max(first, 0), min(last, self.frames - 1)))
        after = self.used.copy()
        after[first:last + 1] = 0.0
        return self._edit(after, f"Zero frames {first}-{last}")

    def reset_weights(self) -> bool:
        """Back to the method's weights."""
        if self.weights is None or not self.edited:
            return False
        return self._edit(self.weights.used.copy(), "Reset weights")

    def set_frame(self, frame: int) -> None:
        """Show another frame of the clip."""
        frame = int(min(max(frame, 0), max(self.frames - 1, 0)))
        if frame != self.frame:
            self.frame = frame
            self.frameChanged.emit(frame)

    # --- placement -------------------------------------------------------------------------------

    def run_placement(self) -> Task | None:
        """Start the search in a worker with the weights in use; live seeds arrive through ``liveChanged``."""
        if self.scene is None or self.prepared is None or self.used is None:
            self.error.emit("Cannot place", "open a scene and a clip first")
            return None
        if self.placing:
            return self._placement
        scene, prepared, settings = self.scene, self.prepared, self.config.search_settings()
        weights = with_overrides(self.weights, self.used)

        def job(report, cancelled):
            return self.placer.place(scene, prepared, weights, settings, report, cancelled)

        def failed(error: Exception) -> None:
            self._placement_over(False)
            self.error.emit("Placement failed", describe(error))

        def placed(outcome) -> None:
            if self.scene is scene and self.prepared is prepared:
                self._placed(outcome)
            else:  # finished just as another scene or clip came in: it belongs to the old ones
                self._placement_over(False)

        self._placement = self._start(TaskKind.PLACE, "Placing", job, placed, "Placement failed",
                                      progressed=self._on_progress, cancelled=lambda: self._placement_over(False),
                                      failed=failed)
        self.placementStarted.emit()
        return self._placement

    def cancel_placement(self) -> None:
        """Stop a running search at its next check."""
        if self._placement is not None:
            self._placement.cancel()

    def _on_progress(self, progress: Progress) -> None:
        if self._placement is None or self._placement.is_cancelled():
            return
        self.placementProgress.emit(progress)
        if progress.best is not None and progress.best is not self.live:
            self.live = progress.best
            self.liveChanged.emit()

    def _placed(self, outcome) -> None:
        self.candidates = list(outcome.result.candidates)
        self.chosen = 0
        self.metrics = outcome.metrics
        self._set_modified(True)
        self._placement_over(True)

    def _placement_over(self, succeeded: bool) -> None:
        self._placement, self.live = None, None
        if succeeded:
            self.placementChanged.emit()
            self.metricsChanged.emit()
        else:
            self.liveChanged.emit()
        self.placementEnded.emit(succeeded)

    def _clear_placement(self) -> None:
        self.candidates, self.chosen, self.metrics, self.live = [], -1, None, None
        self.placementChanged.emit()
        self.metricsChanged.emit()

    def choose(self, index: int) -> None:
        """Preview and pick a candidate; its metrics are recomputed in a worker."""
        if not 0 <= index < len(self.candidates) or index == self.chosen:
            return
        self.chosen = index
        self.placementChanged.emit()
        self._set_modified(True)
        self._measure()

    def _measure(self) -> None:
        """Recompute the chosen candidate's metrics in a worker."""
        self.metrics = None
        self.metricsChanged.emit()
        scene, prepared, index = self.scene, self.prepared, self.chosen
        candidate = self.candidates[index]

        def measured(metrics: Metrics) -> None:
            if self.chosen == index and self.candidates and self.candidates[index] is candidate:
                self.metrics = metrics
                self.metricsChanged.emit()

        self._start(TaskKind.METRICS, "Measuring", lambda report, cancelled: self.placer.measure(
            scene, prepared, candidate.transform), measured, "Cannot measure")

    # --- project and export ----------------------------------------------------------------------

    def project(self) -> Project:
        """The current session as a project."""
        return Project(scene=self.scene_path or "", clip=self.clip_path or "", config=self.config,
                       used=self.used if self.edited else None, candidates=tuple(self.candidates),
                       chosen=self.chosen, metrics=self.metrics, frame=self.frame)

    def save_project(self, path: str | Path) -> bool:
        """Write the project file atomically (small: done in the GUI thread)."""
        if self.scene_path is None or self.clip_path is None:
            self.error.emit("Cannot save the project", "open a scene and a clip first")
            return False
        try:
            write_project(path, self.project())
        except OSError as error:
            self.error.emit("Cannot save the project", f"{path}: {error.strerror or error}")
            return False
        self.project_path = str(path)
        self._set_modified(False)
        self.projectSaved.emit(str(path))
        return True

    def open_project(self, path: str | Path) -> Task | None:
        """Read a project and load its scene and clip in a worker; the current state stays until that succeeds."""
        path = str(path)
        try:
            project = read_project(path)
        except InputError as error:
            self.error.emit("Cannot open project", describe(error))
            return None

        def job(report, cancelled):
            scene = load_scene(project.scene, progress=lambda fraction, message: report((0.7 * fraction, message)))
            report((0.7, "preparing the clip"))
            prepared = prepare_clip(project.clip)
            weights = weights_for(prepared, project.config)
            if project.used is not None and len(project.used) != len(weights.used):
                raise InputError(path, f"the project has {len(project.used)} weights but the clip "
                                       f"{project.clip} has {len(weights.used)} frames")
            return scene, prepared, weights

        def loaded(result: tuple) -> None:
            scene, prepared, weights = result
            self._set_scene(project.scene, scene)
            self.config = project.config
            self.configChanged.emit()
            self._set_clip(project.clip, prepared, weights, project.used, project.frame)
            if project.candidates:
                self.candidates, self.chosen, self.metrics = list(project.candidates), project.chosen, project.metrics
                self.placementChanged.emit()
                self.metricsChanged.emit()
                if self.metrics is None:  # saved while they were being measured
                    self._measure()
            self.project_path = path
            self._set_modified(False)

        return self._start(TaskKind.PROJECT, f"Opening {Path(path).name}", job, loaded, "Cannot open project",
                           progressed=self._progress(TaskKind.PROJECT))

    def export_glb(self, path: str | Path) -> Task | None:
        """Write the scene with the body at the chosen placement (or the clip frame) as GLB, in a worker."""
        if self.scene is None or self.prepared is None:
            self.error.emit("Cannot export", "open a scene and a clip first")
            return None
        path, mesh, body = str(path), self.scene.mesh, self.prepared.body
        transform = self.display_transform()
        name = Path(self.clip_path or "body").stem

        def job(report, cancelled):
            export_glb(path, scene_export_meshes(mesh), [PlacedBody(name, body, transform)])
            return path

        return self._start(TaskKind.EXPORT, f"Exporting {Path(path).name}", job, self.exported.emit, "Cannot export")

    def _set_modified(self, modified: bool) -> None:
        if modified != self.modified:
            self.modified = modified
            self.modifiedChanged.emit(modified)
