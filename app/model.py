"""The application's model: a thin Qt adapter over ``paak.session.Session`` and the selected actor.

The session (scene, actors, scene frame) is the one copy of the state; this adds what a desktop editor needs
around it: signals for the views, undo commands for every edit of an actor (its weights, name, lock, start
frame; adding and removing actors), and background tasks for heavy work (scene grids, clip preparation,
weights, placement, metrics, export). Results of tasks are applied in the GUI thread; failures go to ``error``.
The weights, settings, candidates and metrics the panels show are the selected actor's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from app import video
from app.geometry import BodyArrays, Frame, SceneArrays
from app.placement_process import PlacementProcess
from app.workers import Job, Task, TaskKind, TaskRunner
from paak.body import BodySequence
from paak.classes import CLASS_NAMES
from paak.errors import InputError
from paak.interaction import Interactions
from paak.io.labels import exact_pattern, write_sidecar
from paak.io.scenes import SceneMesh
from paak.keyframes.weights import KeyframeWeights, with_overrides
from paak.metrics import Metrics
from paak.pipeline import PlacementOutcome, PreparedClip, prepare_clip, weigh
from paak.scene import Scene, load_scene
from paak.session import Actor, Config, Session, read_project, write_project
from paak.transforms import transform_points

# paak.placement's search is imported by the placement process, not with the window: it shows and draws the room
# first.
if TYPE_CHECKING:
    from paak.placement import Candidate, Progress

DRAG_COMMAND = 1  # QUndoCommand id: consecutive updates of one drag merge into one undo step
NUDGE_COMMAND = DRAG_COMMAND + 1  # nudges given one gesture number merge into one undo step
INTER_ACTOR_DELAY_MS = 200  # a burst of edits (start-frame spin box steps) is measured once, after it
DRAG_MEASURE_MS = 150  # a dragged body's metrics are measured this long after it last moved
STRUCTURE = {"wall", "floor", "ceiling", "void"}  # not furniture: never picked
EXCLUDE_MARGIN = 0.1  # metres kept clear around an excluded object


def weights_for(prepared: PreparedClip, config: Config) -> KeyframeWeights:
    """The configured method's weights with the configured lambdas (in a worker)."""
    return weigh(prepared, config.method, lambda_s=config.lambda_s, lambda_m=config.lambda_m)


def _weighing(config: Config) -> tuple[str, float, float]:
    """The settings the method's weights depend on."""
    return config.method, config.lambda_s, config.lambda_m


def object_label(mesh: SceneMesh, index: int) -> str:
    """A scene object as menus and the view name it: "armchair (chair)"."""
    return f"{mesh.object_names[index]} ({CLASS_NAMES[mesh.object_classes[index]].replace('_', ' ')})"


def describe(error: Exception) -> str:
    """One line for a dialog: ``path: problem`` for bad input, the type and message otherwise."""
    return str(error) if isinstance(error, InputError) else f"{type(error).__name__}: {error}"


class SetWeights(QUndoCommand):
    """Replace an actor's weights in use; drags of one gesture merge.

    A change of method or lambda also carries the (config, method weights) pairs before and after, so
    that undo brings back the method that the restored weights came from."""

    def __init__(self, model: StudioModel, actor: Actor, before: np.ndarray, after: np.ndarray, text: str,
                 gesture: int | None = None,
                 methods: tuple[tuple[Config, KeyframeWeights], tuple[Config, KeyframeWeights]] | None = None) -> None:
        super().__init__(text)
        self.model, self.actor, self.gesture, self.methods = model, actor, gesture, methods
        self.before, self.after = before.copy(), after.copy()

    def id(self) -> int:
        return DRAG_COMMAND if self.gesture is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SetWeights) or other.gesture != self.gesture or other.actor is not self.actor:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        self.model._apply_weights(self.actor, self.after, None if self.methods is None else self.methods[1])

    def undo(self) -> None:
        self.model._apply_weights(self.actor, self.before, None if self.methods is None else self.methods[0])


class ActorPresence(QUndoCommand):
    """An actor added to the session (or removed from it, ``adding`` False); undo does the other."""

    def __init__(self, model: StudioModel, actor: Actor, index: int, adding: bool, text: str) -> None:
        super().__init__(text)
        self.model, self.actor, self.index, self.adding = model, actor, index, adding

    def redo(self) -> None:
        self.model._insert(self.actor, self.index) if self.adding else self.model._take(self.actor)

    def undo(self) -> None:
        self.model._take(self.actor) if self.adding else self.model._insert(self.actor, self.index)


class SetActorField(QUndoCommand):
    """An actor's name, lock or start frame."""

    def __init__(self, model: StudioModel, actor: Actor, name: str, before: object, after: object, text: str) -> None:
        super().__init__(text)
        self.model, self.actor, self.name, self.before, self.after = model, actor, name, before, after

    def redo(self) -> None:
        self.model._set_field(self.actor, self.name, self.after)

    def undo(self) -> None:
        self.model._set_field(self.actor, self.name, self.before)


class SetCandidate(QUndoCommand):
    """The chosen placement of an actor moved by hand (a nudge); nudges of one gesture merge."""

    def __init__(self, model: StudioModel, actor: Actor, before: Candidate, after: Candidate,
                 gesture: int | None) -> None:
        super().__init__(f"Move {actor.name}")
        self.model, self.actor, self.before, self.after, self.gesture = model, actor, before, after, gesture

    def id(self) -> int:
        return NUDGE_COMMAND if self.gesture is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SetCandidate) or other.actor is not self.actor or other.gesture != self.gesture:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        self.model._set_candidate(self.actor, self.after)

    def undo(self) -> None:
        self.model._set_candidate(self.actor, self.before)


class SetExclusions(QUndoCommand):
    """The session's excluded areas replaced (an object or an area excluded, or all cleared)."""

    def __init__(self, model: StudioModel, before: list, after: list, text: str) -> None:
        super().__init__(text)
        self.model, self.before, self.after = model, list(before), list(after)

    def redo(self) -> None:
        self.model._set_exclusions(self.after)

    def undo(self) -> None:
        self.model._set_exclusions(self.before)


class SetLabels(QUndoCommand):
    """The session's class corrections replaced (a picked object's class set); the scene is read again with them."""

    def __init__(self, model: StudioModel, before: dict, after: dict, text: str) -> None:
        super().__init__(text)
        self.model, self.before, self.after = model, dict(before), dict(after)

    def redo(self) -> None:
        self.model._set_labels(self.after)

    def undo(self) -> None:
        self.model._set_labels(self.before)


class StudioModel(QObject):
    """The session, the selected actor, the undo stack and the background tasks, with signals for the views."""

    sceneChanged = Signal()
    actorsChanged = Signal()  # actors added or removed
    actorChanged = Signal(object)  # an actor's name, lock or start frame
    selectionChanged = Signal()  # another actor selected: its weights, settings, candidates and metrics show
    weightsChanged = Signal()  # the selected actor's weights
    configChanged = Signal()  # the selected actor's settings (the defaults for new actors when none is)
    frameChanged = Signal(int)  # the scene frame
    timelineChanged = Signal()  # the timeline's length may have changed
    placementChanged = Signal(object)  # an actor's candidates or chosen one changed (None: any number of them)
    candidateChosen = Signal(object)  # the user picked another of an actor's candidates (not a nudge)
    metricsChanged = Signal()  # the selected actor's metrics
    interActorChanged = Signal()  # ``inter_actor`` measured again
    pickedChanged = Signal()  # another piece of furniture picked in the view (or none)
    candidateMeasured = Signal(object)  # one more of an actor's candidates measured (``candidate_metrics``)
    exclusionsChanged = Signal()  # the session's excluded areas
    liveChanged = Signal()  # the best seed so far while a search runs
    placementStarted = Signal()  # a search started: one per actor of a Place all
    placementProgress = Signal(object)  # paak.placement.Progress of ``placing_actor``
    placementEnded = Signal(bool)  # a Run or Place all ended: True when every result arrived
    taskStarted = Signal(str, str)  # TaskKind, label
    taskProgress = Signal(str, float, str)  # TaskKind, fraction, message
    taskEnded = Signal(str)  # TaskKind
    modifiedChanged = Signal(bool)
    projectSaved = Signal(str)
    fileOpened = Signal(str)  # a scene, clip or project loaded and in use (a recent file)
    exported = Signal(str)
    error = Signal(str, str)  # title, message

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__()
        self.runner = runner if runner is not None else TaskRunner()
        # Started by ``start_placer`` once the room is drawn (its imports would take a core from the first frame),
        # or by the first Run or measurement before that.
        self.placer = PlacementProcess()
        self.undo_stack = QUndoStack(self)
        self.session = Session()
        self.actor: Actor | None = None  # the selected one
        self.defaults = Config()  # the settings a new actor gets: the last ones set
        self.live: Candidate | None = None
        self.picked: int | None = None  # the scene object picked in the view
        self._measured: dict[int, tuple[Candidate, Metrics]] = {}  # candidates' metrics, by the candidate's id
        self._measuring: Task | None = None  # measuring the selected actor's other candidates
        self._video: Task | None = None  # the last video export
        self._dragging = False  # a nudge of a mouse gesture is being applied
        self._clear_of: dict[Actor, tuple] = {}  # the excluded areas each actor's placement was searched with
        self.placing_actor: Actor | None = None
        self.queue: list[Actor] = []  # the actors a Place all has still to place, in order
        self.batch_size = 0  # how many actors the running Run (1) or Place all places
        self.last_placed: list[Actor] = []  # the actors the last Run or Place all placed
        self.inter_actor: dict[str, float] | None = None  # Session.inter_actor of the placed actors
        self.modified = False
        self.project_path: str | None = None
        self._placement: Task | None = None
        self._latest: dict[Hashable, Task] = {}  # the last started task of each slot
        self._inter_timer = QTimer(self, singleShot=True, interval=INTER_ACTOR_DELAY_MS,
                                   timeout=self._measure_inter_actor)
        # A body dragged with the mouse is measured once the pointer rests, not once per mouse move (a queue of
        # measurements would lag behind the hand).
        self._drag_measure = QTimer(self, singleShot=True, interval=DRAG_MEASURE_MS,
                                    timeout=lambda: self.actor is not None and self.actor.placed
                                    and self._measure(self.actor))

    # --- state queries ---------------------------------------------------------------------------

    @property
    def scene(self) -> Scene | None:
        """The session's scene."""
        return self.session.scene

    @property
    def frame(self) -> int:
        """The scene frame shown."""
        return self.session.frame

    @property
    def timeline_frames(self) -> int:
        """Frames of the scene's timeline, until the last actor's clip ends."""
        return self.session.timeline_frames

    @property
    def fps(self) -> float:
        """The frame rate of the clips (the selected actor's; clips are resampled to one rate)."""
        actor = self.actor if self.prepared is not None else next(
            (a for a in self.session.actors if a.prepared is not None), None)
        return 30.0 if actor is None else float(actor.prepared.body.fps)

    @property
    def prepared(self) -> PreparedClip | None:
        """The selected actor's posed clip."""
        return None if self.actor is None else self.actor.prepared

    @property
    def frames(self) -> int:
        """Frames in the selected actor's clip (0 without one)."""
        return 0 if self.actor is None else self.actor.frames

    @property
    def clip_frame(self) -> int:
        """The selected actor's clip frame at the scene frame."""
        return 0 if self.actor is None else self.actor.clip_frame(self.frame)

    @property
    def config(self) -> Config:
        """The selected actor's settings, or the defaults for new actors."""
        return self.defaults if self.actor is None else self.actor.config

    @property
    def weights(self) -> KeyframeWeights | None:
        """The selected actor's method weights."""
        return None if self.actor is None else self.actor.weights

    @property
    def used(self) -> np.ndarray | None:
        """The selected actor's weights in use."""
        return None if self.actor is None else self.actor.weights_in_use()

    @property
    def edited(self) -> bool:
        """Whether the selected actor's weights in use differ from its method's."""
        return self.actor is not None and self.actor.used is not None

    @property
    def candidates(self) -> list[Candidate]:
        """The selected actor's candidates."""
        return [] if self.actor is None else self.actor.candidates

    @property
    def chosen(self) -> int:
        """The selected actor's chosen candidate (-1: none)."""
        return -1 if self.actor is None else self.actor.chosen

    @property
    def metrics(self) -> Metrics | None:
        """The selected actor's metrics."""
        return None if self.actor is None else self.actor.metrics

    @property
    def placing(self) -> bool:
        """Whether a placement search is running."""
        return self._placement is not None

    def placement_stale(self, actor: Actor) -> bool:
        """Whether an actor's placement was searched with other settings, weights or excluded areas than now."""
        searched = self._clear_of.get(actor)
        return actor.placement_stale or (actor.placed and searched is not None
                                         and searched != tuple(self.session.exclude))

    def busy(self, kind: TaskKind) -> bool:
        """Whether a task of that kind is running."""
        return bool(self.runner.running(kind))

    def display_transform(self, actor: Actor | None = None) -> np.ndarray:
        """Where an actor (default: the selected one) is drawn: the live seed while it is searched, else its
        chosen candidate, else on the floor in the middle of the room (``Session.shown_transform``)."""
        actor = self.actor if actor is None else actor
        if actor is None:
            return np.eye(4)
        if actor is self.placing_actor and self.live is not None:
            return self.live.transform
        return self.session.shown_transform(actor)

    # --- tasks -----------------------------------------------------------------------------------

    def _start(self, kind: TaskKind, label: str, job: Job, succeeded: Callable[[object], None], failure_title: str,
               slot: Hashable | None = None, **callbacks: Callable) -> Task:
        """Run ``job`` in a worker; of several tasks in one slot (default: the kind), only the last started one's
        result counts."""
        slot = kind if slot is None else slot

        def failed(error: Exception) -> None:
            self.error.emit(failure_title, describe(error))

        def latest_succeeded(result: object) -> None:
            if self._latest.get(slot) is task:
                succeeded(result)

        def ended() -> None:
            if self._latest.get(slot) is task:
                del self._latest[slot]
            self.taskEnded.emit(kind)

        self.taskStarted.emit(kind, label)
        task = self.runner.start(kind, job, succeeded=latest_succeeded, failed=callbacks.pop("failed", failed),
                                 ended=ended, **callbacks)
        self._latest[slot] = task
        return task

    def _progress(self, kind: TaskKind) -> Callable[[tuple[float, str]], None]:
        return lambda payload: self.taskProgress.emit(kind, *payload)

    def start_placer(self) -> None:
        """Start the placement process (it imports Open3D and the core: seconds best spent before the
        first Run) and hand it the scene and clips."""
        self.placer.start()
        self._send_to_placer()

    def _send_to_placer(self) -> None:
        """Hand the scene and the actors' clips to the placement process (once started) now rather than when Run
        is pressed."""
        if self.placing or not self.placer.started:
            return  # the search holds the process, and its end sends them; or the process is not wanted yet
        scene = self.session.scene
        clips = list({id(a.prepared): a.prepared for a in self.session.actors if a.prepared is not None}.values())
        # A failure here is not the user's concern: the next run starts the process afresh and reports.
        self.runner.start("send", lambda report, cancelled: self.placer.load(scene, clips), failed=lambda error: None)

    # --- loading ---------------------------------------------------------------------------------

    def open_scene(self, path: str | Path, confirm: Callable[[], bool] = lambda: True, up: str | None = None
                   ) -> Task:
        """Load a scene and its grids in a worker; once loaded, and if ``confirm()`` agrees (asked only then, so a
        broken file fails without a question), it replaces the scene and clears the placements. ``up`` overrides an
        OBJ's or PLY's detected up axis."""
        path = str(path)

        def job(report, cancelled):
            return load_scene(path, progress=lambda fraction, message: report((fraction, message)), up=up)

        def loaded(scene: Scene) -> None:
            if confirm():
                self._set_scene(path, scene)
                self.session.up = up
                self.fileOpened.emit(path)

        return self._start(TaskKind.SCENE, f"Loading {Path(path).name}", job, loaded, "Cannot open scene",
                           progressed=self._progress(TaskKind.SCENE))

    def _set_scene(self, path: str, scene: Scene) -> None:
        self.cancel_placement()
        self.session.scene_path, self.session.scene = path, scene
        self.session.exclude, self.picked = [], None  # areas and objects of the old room
        self.session.labels, self.session.up = {}, None  # and its corrections
        for actor in self.session.actors:
            actor.clear_placement()
        self._send_to_placer()
        self.sceneChanged.emit()
        self.pickedChanged.emit()
        self.exclusionsChanged.emit()
        self.placementChanged.emit(None)
        self.metricsChanged.emit()
        self._inter_timer.start()
        self._set_modified(self.modified or self.project_path is not None)

    def add_clip(self, path: str | Path) -> Task:
        """Prepare a clip and its weights in a worker; on success it is a new actor (undoably), selected, with
        the current settings. The File menu, drag and drop and the command line open clips this way."""
        path, config = str(path), self.defaults

        def job(report, cancelled):
            report((0.1, "posing the body"))
            prepared = prepare_clip(path)
            report((0.8, "keyframe weights"))
            return prepared, weights_for(prepared, config)

        def add(result: tuple[PreparedClip, KeyframeWeights]) -> None:
            actor = self.session.add_actor(path, result[0], config=config)
            actor.weights = result[1]
            modified = self.modified
            self.undo_stack.push(ActorPresence(self, actor, len(self.session.actors) - 1, True, f"Add {actor.name}"))
            if self.project_path is None:  # as a first clip before: a change only once there is a project file
                self._set_modified(modified)
            self.fileOpened.emit(path)

        return self._start(TaskKind.CLIP, f"Preparing {Path(path).name}", job, add, "Cannot open clip",
                           slot=object(), progressed=self._progress(TaskKind.CLIP))  # every clip added counts

    # --- actors ----------------------------------------------------------------------------------

    def select(self, actor: Actor | None) -> None:
        """Make an actor of the session (or none) the selected one, whose curves, candidates and metrics show."""
        if actor is self.actor or (actor is not None and actor not in self.session.actors):
            return
        self.actor = actor
        self.selectionChanged.emit()
        self._measure_candidates()

    def duplicate_actor(self, actor: Actor | None = None) -> Actor | None:
        """A copy of an actor (default: the selected one), not placed, added undoably and selected."""
        actor = self.actor if actor is None else actor
        if actor is None:
            return None
        copy = self.session.duplicate(actor)
        self.undo_stack.push(ActorPresence(self, copy, len(self.session.actors) - 1, True, f"Duplicate {actor.name}"))
        return copy

    def remove_actor(self, actor: Actor | None = None) -> bool:
        """Remove an actor (default: the selected one), undoably."""
        actor = self.actor if actor is None else actor
        if actor is None or actor not in self.session.actors:
            return False
        self.undo_stack.push(ActorPresence(self, actor, self.session.actors.index(actor), False,
                                           f"Remove {actor.name}"))
        return True

    def rename_actor(self, actor: Actor, name: str) -> bool:
        """Rename an actor, undoably; a name another actor has gets a number (``Session.unique_name``)."""
        name = name.strip()
        if not name:
            self.error.emit("Cannot rename", "an actor needs a name")
            self.actorChanged.emit(actor)  # the views show the name it keeps
            return False
        name = self.session.unique_name(name, ignore=actor)
        if name == actor.name:
            return False
        self.undo_stack.push(SetActorField(self, actor, "name", actor.name, name, f"Rename {actor.name} to {name}"))
        return True

    def set_locked(self, actor: Actor, locked: bool) -> bool:
        """Lock an actor (Place all keeps it where it is) or unlock it, undoably."""
        if actor.locked == locked:
            return False
        self.undo_stack.push(SetActorField(self, actor, "locked", actor.locked, locked,
                                           f"{'Lock' if locked else 'Unlock'} {actor.name}"))
        return True

    def set_start_frame(self, actor: Actor, frame: int) -> bool:
        """Set the scene frame an actor's clip starts at (0 or later), undoably; its placement stays."""
        frame = max(0, int(frame))
        if actor.start_frame == frame:
            return False
        self.undo_stack.push(SetActorField(self, actor, "start_frame", actor.start_frame, frame,
                                           f"Start {actor.name} at frame {frame}"))
        return True

    def _insert(self, actor: Actor, index: int) -> None:
        if actor not in self.session.actors:
            self.session.actors.insert(min(index, len(self.session.actors)), actor)
        self._actors_edited()
        self.select(actor)

    def _take(self, actor: Actor) -> None:
        if actor is self.placing_actor:
            self.cancel_placement()
        if actor in self.queue:
            self.queue.remove(actor)
        index = self.session.remove(actor)
        if self.actor is actor:
            actors = self.session.actors
            self.actor = actors[min(index, len(actors) - 1)] if actors else None
            self.selectionChanged.emit()
        self._actors_edited()

    def _actors_edited(self) -> None:
        self.actorsChanged.emit()
        self.timelineChanged.emit()
        self.set_frame(self.frame)  # within the timeline
        self.placementChanged.emit(None)
        self._send_to_placer()
        self._inter_timer.start()
        self._set_modified(True)

    def _set_field(self, actor: Actor, name: str, value: object) -> None:
        setattr(actor, name, value)
        self.select(actor)
        self.actorChanged.emit(actor)
        if name == "start_frame":
            self.timelineChanged.emit()
            self.set_frame(self.frame)
            self._inter_timer.start()
        self._set_modified(True)

    # --- settings and weights --------------------------------------------------------------------

    def set_config(self, **changes: object) -> None:
        """Change the selected actor's settings (and so the defaults for new actors); a new method or lambda
        recomputes its method weights (in use, undoably)."""
        actor, old = self.actor, self.config
        config = self.defaults = dataclasses.replace(old, **changes)
        if actor is not None:
            actor.config = config
        if config == old:
            return
        self.configChanged.emit()
        if actor is not None:
            self._set_modified(True)
            self._reweigh(actor, old)

    def restore_config(self, config: Config) -> None:
        """Settings remembered from an earlier run, for the actors added from now on: not an unsaved change."""
        self.defaults = config
        if self.actor is None:
            self.configChanged.emit()

    def _reweigh(self, actor: Actor, old: Config) -> None:
        """Recompute an actor's method weights in a worker if the method or a lambda differs from ``old``'s."""
        if actor.prepared is None or _weighing(actor.config) == _weighing(old):
            return
        prepared, config, before = actor.prepared, actor.config, (old, actor.weights)

        def applied(weights: KeyframeWeights) -> None:
            if actor in self.session.actors and actor.prepared is prepared and \
                    _weighing(actor.config) == _weighing(config):
                self.undo_stack.push(SetWeights(self, actor, actor.weights_in_use(), weights.used,
                                                f"{config.method} weights", methods=(before, (config, weights))))

        self._start(TaskKind.WEIGH, f"Weighing frames ({config.method})",
                    lambda report, cancelled: weights_for(prepared, config), applied, "Cannot compute the weights",
                    slot=(TaskKind.WEIGH, id(actor)))

    def _apply_weights(self, actor: Actor, used: np.ndarray,
                       method: tuple[Config, KeyframeWeights] | None = None) -> None:
        """Put an actor's weights in use (and the method they came from) back: undo and redo of weight edits."""
        self.select(actor)
        if method is not None:
            config, actor.weights = method
            changed = _weighing(config) != _weighing(actor.config)
            actor.config = dataclasses.replace(actor.config, method=config.method, lambda_s=config.lambda_s,
                                               lambda_m=config.lambda_m)
            if changed and actor is self.actor:
                self.configChanged.emit()
        # None stands for the method's own weights, as in the project file
        actor.used = None if actor.weights is not None and np.array_equal(used, actor.weights.used) else used.copy()
        if actor is self.actor:
            self.weightsChanged.emit()
        self._set_modified(True)

    def _edit(self, after: np.ndarray, text: str, gesture: int | None = None) -> bool:
        if self.used is None:
            return False
        if after.sum() <= 0:
            self.error.emit("Cannot edit the weights", "at least one frame must keep a weight above zero")
            return False
        self.undo_stack.push(SetWeights(self, self.actor, self.used, after, text, gesture))
        return True

    def pin_frame(self, frame: int) -> bool:
        """Make a frame of the selected actor's clip a keyframe: its weight becomes 1 or the current maximum."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(1.0, float(self.used.max()))
        return self._edit(after, f"Pin frame {frame}")

    def drag_weight(self, frame: int, value: float, gesture: int) -> bool:
        """Set one clip frame's weight (not below 0); calls with the same gesture are one undo step."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(0.0, float(value))
        return self._edit(after, f"Set weight of frame {frame}", gesture)

    def zero_range(self, first: int, last: int) -> bool:
        """Set the weights of clip frames first..last (inclusive) to zero."""
        if self.used is None:
            return False
        first, last = sorted((max(first, 0), min(last, self.frames - 1)))
        after = self.used.copy()
        after[first:last + 1] = 0.0
        return self._edit(after, f"Zero frames {first}-{last}")

    def reset_weights(self) -> bool:
        """The selected actor back to its method's weights."""
        if self.weights is None or not self.edited:
            return False
        return self._edit(self.weights.used.copy(), "Reset weights")

    def set_frame(self, frame: int) -> None:
        """Show another scene frame (every actor at its clip frame for it)."""
        frame = int(min(max(frame, 0), max(self.timeline_frames - 1, 0)))
        if frame != self.session.frame:
            self.session.frame = frame
            self.frameChanged.emit(frame)

    def set_clip_frame(self, frame: int) -> None:
        """Show the scene frame at which the selected actor plays its clip frame ``frame``."""
        if self.actor is not None:
            self.set_frame(self.actor.start_frame + int(min(max(frame, 0), max(self.frames - 1, 0))))

    # --- placement -------------------------------------------------------------------------------

    def run_placement(self, *, region: tuple[float, float, float, float] | None = None) -> Task | None:
        """Place the selected actor against the other placed actors, in a worker (only starting in ``region``,
        x and y bounds, when given); live seeds arrive through ``liveChanged``."""
        actor = self.actor
        if self.scene is None or actor is None or actor.prepared is None or actor.weights is None:
            self.error.emit("Cannot place", "open a scene and a clip first")
            return None
        if self.placing:
            return self._placement
        self.queue, self.batch_size, self.last_placed = [], 1, []
        return self._place(actor, region=region)

    def place_on(self, index: int) -> Task | None:
        """Place the selected actor on one object of the scene and around it ("Place On")."""
        if self.scene is None:
            self.error.emit("Cannot place", "open a scene and a clip first")
            return None
        return self.run_placement(region=self.scene.mesh.object_region(index))

    def pick(self, origin: np.ndarray, direction: np.ndarray, seen_through: frozenset[int] = frozenset()) -> int | None:
        """Pick the piece of furniture a ray from the view first hits (walls, floor and ceiling are never picked;
        ``seen_through``: walls the view has cut away), or none; the picked object."""
        hit = None if self.scene is None else self.scene.mesh.ray_hit(origin, direction, seen_through)
        kind = None if hit is None else CLASS_NAMES[self.scene.mesh.object_classes[hit[0]]]
        self.set_picked(None if hit is None or kind in STRUCTURE else hit[0])
        return self.picked

    def set_picked(self, index: int | None) -> None:
        """Pick a scene object (None: nothing)."""
        if index != self.picked:
            self.picked = index
            self.pickedChanged.emit()

    def picked_name(self) -> str:
        """The picked object's name and class ("sofa (sofa)"), or ""."""
        return "" if self.picked is None or self.scene is None else object_label(self.scene.mesh, self.picked)

    def place_here(self) -> Task | None:
        """Place the selected actor on the picked piece of furniture and around it."""
        if self.picked is None:
            self.error.emit("Cannot place here", "pick a piece of furniture first: click it in the view")
            return None
        return self.place_on(self.picked)

    def set_picked_class(self, cls: str) -> bool:
        """Correct the picked object's class (undoable): kept in the project, the scene read again with it."""
        if self.picked is None or self.scene is None:
            self.error.emit("Cannot set the class", "pick a piece of furniture first: click it in the view")
            return False
        name = self.scene.mesh.object_names[self.picked]
        after = {exact_pattern(name): cls, **{k: v for k, v in self.session.labels.items() if k != exact_pattern(name)}}
        self.undo_stack.push(SetLabels(self, self.session.labels, after, f"Class of {name}: {cls.replace('_', ' ')}"))
        return True

    def _set_labels(self, labels: dict[str, str]) -> Task | None:
        """Read the scene again with these class corrections (in a worker); the placements stay."""
        self.session.labels = dict(labels)
        self._set_modified(True)
        path, up = self.session.scene_path, self.session.up
        if path is None:
            return None

        def job(report, cancelled):
            return load_scene(path, labels=labels, up=up,
                              progress=lambda fraction, message: report((fraction, message)))

        def loaded(scene: Scene) -> None:
            self.session.scene = scene
            self._send_to_placer()
            self.sceneChanged.emit()
            self.pickedChanged.emit()

        return self._start(TaskKind.SCENE, f"Reading {Path(path).name} with its classes", job, loaded,
                           "Cannot set the class", progressed=self._progress(TaskKind.SCENE))

    def write_labels_sidecar(self) -> Path | None:
        """Write the class corrections into the scene's labels sidecar (``<scene>.labels.json``), so that every
        later reading of the scene, on the command line too, has them; the path written, or None."""
        if self.session.scene_path is None or not self.session.labels:
            self.error.emit("Nothing to write", "correct the class of a piece of furniture first")
            return None
        try:
            return write_sidecar(Path(self.session.scene_path), self.session.labels)
        except (InputError, OSError) as error:
            self.error.emit("Cannot write the labels sidecar", describe(error))
            return None

    def exclude_picked(self) -> bool:
        """Keep every body out of the picked object and 10 cm around it (undoable)."""
        if self.picked is None or self.scene is None:
            self.error.emit("Cannot exclude", "pick a piece of furniture first: click it in the view")
            return False
        name = self.scene.mesh.object_names[self.picked]
        return self.exclude_area(self.scene.mesh.object_region(self.picked, EXCLUDE_MARGIN), f"Exclude {name}")

    def exclude_area(self, box: tuple[float, float, float, float], text: str = "Exclude an area") -> bool:
        """Keep every body out of a floor rectangle (x_min, y_min, x_max, y_max) from the next placement on
        (undoable); a rectangle with no area is refused."""
        x_min, y_min, x_max, y_max = box
        if not (x_min < x_max and y_min < y_max):
            return False
        box = (float(x_min), float(y_min), float(x_max), float(y_max))
        self.undo_stack.push(SetExclusions(self, self.session.exclude, [*self.session.exclude, box], text))
        return True

    def clear_exclusions(self) -> None:
        """Allow every area again (undoable)."""
        if self.session.exclude:
            self.undo_stack.push(SetExclusions(self, self.session.exclude, [], "Clear excluded areas"))

    def _set_exclusions(self, boxes: list[tuple[float, float, float, float]]) -> None:
        self.session.exclude = list(boxes)
        self._set_modified(True)
        self.exclusionsChanged.emit()

    def place_all(self) -> Task | None:
        """Place every unlocked actor in turn, most constrained first (``Session.placement_order``), each against
        the locked actors and those placed before it in this run."""
        if self.scene is None or not self.session.actors:
            self.error.emit("Cannot place", "open a scene and a clip first")
            return None
        if self.placing:
            return self._placement
        order = [a for a in self.session.placement_order() if a.prepared is not None and a.weights is not None]
        if not order:
            self.error.emit("Cannot place", "every actor is locked: unlock the ones to place")
            return None
        self.queue, self.batch_size, self.last_placed = order[1:], len(order), []
        return self._place(order[0])

    def _place(self, actor: Actor, refine_from: tuple[tuple[float, float, float], float] | None = None,
               region: tuple[float, float, float, float] | None = None) -> Task:
        scene, prepared, start_frame = self.scene, actor.prepared, actor.start_frame
        weights = with_overrides(actor.weights, actor.weights_in_use())
        settings = dataclasses.replace(self.session.search_settings(actor), refine_from=refine_from, region=region)
        # The actors still waiting in this Place all are no obstacles: their placements are about to be replaced.
        others = [(a.prepared.body, a.transform, a.start_frame) for a in self.session.actors
                  if a is not actor and a.placed and a.prepared is not None and a not in self.queue]

        def job(report, cancelled):
            from paak.placement import obstacle

            obstacles = [obstacle(*other) for other in others]
            return self.placer.place(scene, prepared, weights, settings, report, cancelled, obstacles, start_frame)

        def failed(error: Exception) -> None:
            self._placement_over(False)
            self.error.emit("Placement failed", describe(error))

        def placed(outcome: PlacementOutcome) -> None:
            if self.scene is scene and actor in self.session.actors and actor.prepared is prepared:
                if refine_from is not None and actor.placed:  # the refined placement first, in the moved one's stead
                    others = [c for i, c in enumerate(actor.candidates) if i != actor.chosen]
                    outcome = dataclasses.replace(outcome, result=dataclasses.replace(
                        outcome.result, candidates=[outcome.result.best, *others]))
                self._clear_of[actor] = settings.exclude
                self._placed(actor, outcome)
            else:  # finished just as another scene or clip came in, or the actor went: it belongs to the old ones
                self._placement_over(False)

        if self._measuring is not None:  # it would wait for the search, holding a worker
            self._measuring.cancel()
        self.placing_actor, self.live = actor, None
        self._placement = self._start(TaskKind.PLACE, f"Placing {actor.name}", job, placed, "Placement failed",
                                      progressed=self._on_progress, cancelled=lambda: self._placement_over(False),
                                      failed=failed)
        self.placementStarted.emit()
        return self._placement

    def cancel_placement(self) -> None:
        """Stop a running search at its next check, and a Place all with it (and measuring the candidates)."""
        self.queue = []
        if self._measuring is not None:
            self._measuring.cancel()
        if self._placement is not None:
            self._placement.cancel()

    def _on_progress(self, progress: Progress) -> None:
        if self._placement is None or self._placement.is_cancelled():
            return
        self.placementProgress.emit(progress)
        if progress.best is not None and progress.best is not self.live:
            self.live = progress.best
            self.liveChanged.emit()

    def _placed(self, actor: Actor, outcome: PlacementOutcome) -> None:
        Session.install(actor, outcome)
        self._keep_metrics(actor, actor.candidates[0], outcome.metrics)
        self.last_placed.append(actor)
        self.live = None
        self._set_modified(True)
        self.placementChanged.emit(actor)
        if actor is self.actor:
            self.metricsChanged.emit()
        if self.queue:
            self._place(self.queue.pop(0))
        else:
            self._placement_over(True)

    def _placement_over(self, succeeded: bool) -> None:
        self._placement, self.live, self.placing_actor, self.queue = None, None, None, []
        self.liveChanged.emit()
        self.placementEnded.emit(succeeded)
        self._send_to_placer()
        self._measure_candidates()
        self._inter_timer.start()

    def nudge(self, dx: float = 0.0, dy: float = 0.0, turn_deg: float = 0.0, gesture: int | None = None) -> bool:
        """Move the selected actor's chosen placement by hand (metres along world x and y, degrees about its
        pelvis), undoably, keeping its height above the floor where the floor under it changes; its metrics are
        measured again. Its energy is unknown until "Refine from here"."""
        actor = self.actor
        if actor is None or not actor.placed or self.placing or self.scene is None:
            return False
        before = actor.candidates[actor.chosen]
        pelvis = transform_points(actor.ready.body.joints[:, 0].mean(axis=0), before.transform)
        turn = np.radians(turn_deg)
        c, s = np.cos(turn), np.sin(turn)
        rotated = before.translation[:2] - pelvis[:2]
        translation = np.array([pelvis[0] + c * rotated[0] - s * rotated[1] + dx,
                                pelvis[1] + s * rotated[0] + c * rotated[1] + dy, before.translation[2]])
        floors = self.scene.floor_height_at(np.array([pelvis[:2], pelvis[:2] + [dx, dy]]))
        if np.isfinite(floors).all():
            translation[2] += floors[1] - floors[0]  # onto a step or a raised floor, as the floor goes
        from paak.placement import Candidate  # imported already: ``before`` is one

        after = Candidate(translation, (before.yaw + turn) % (2 * np.pi), float("nan"))
        self._dragging = gesture is not None
        self.undo_stack.push(SetCandidate(self, actor, before, after, gesture))
        self._dragging = False
        return True

    def _set_candidate(self, actor: Actor, candidate: Candidate) -> None:
        actor.candidates = [candidate if i == actor.chosen else c for i, c in enumerate(actor.candidates)]
        self.placementChanged.emit(actor)
        self._set_modified(True)
        if self._dragging:
            actor.metrics = None
            self.metricsChanged.emit()
            self._drag_measure.start()
        else:
            self._drag_measure.stop()  # measured now
            self._measure(actor)
        self._inter_timer.start()

    def refine_from_here(self) -> Task | None:
        """Refine the selected actor's chosen placement where it stands (after a nudge), no search: the refined
        placement replaces the chosen candidate."""
        actor = self.actor
        if actor is None or not actor.placed or self.placing:
            return None
        chosen = actor.candidates[actor.chosen]
        self.queue, self.batch_size, self.last_placed = [], 1, []
        return self._place(actor, refine_from=(tuple(float(v) for v in chosen.translation), chosen.yaw))

    def choose(self, index: int) -> None:
        """Preview and pick one of the selected actor's candidates; its metrics are measured in a worker."""
        actor = self.actor
        if actor is None or not 0 <= index < len(actor.candidates) or index == actor.chosen:
            return
        actor.chosen = index
        self.placementChanged.emit(actor)
        self.candidateChosen.emit(actor)
        self._set_modified(True)
        self._measure(actor)
        self._inter_timer.start()

    def _measure(self, actor: Actor) -> None:
        """Measure an actor's chosen candidate in the placement process (from a worker)."""
        actor.metrics = None
        if actor is self.actor:
            self.metricsChanged.emit()
        scene, prepared, index = self.scene, actor.prepared, actor.chosen
        candidate = actor.candidates[index]

        def measured(metrics: Metrics) -> None:
            self._keep_metrics(actor, candidate, metrics)
            if actor.chosen == index and actor.candidates and actor.candidates[index] is candidate:
                actor.metrics = metrics
                if actor is self.actor:
                    self.metricsChanged.emit()

        self._start(TaskKind.METRICS, "Measuring", lambda report, cancelled: self.placer.measure(
            scene, prepared, candidate.transform), measured, "Cannot measure", slot=(TaskKind.METRICS, id(actor)))

    def candidate_metrics(self, candidate: Candidate) -> Metrics | None:
        """A candidate's metrics, once measured."""
        kept = self._measured.get(id(candidate))
        return kept[1] if kept is not None and kept[0] is candidate else None

    def _keep_metrics(self, actor: Actor, candidate: Candidate, metrics: Metrics) -> None:
        self._measured[id(candidate)] = (candidate, metrics)
        self.candidateMeasured.emit(actor)

    def _measure_candidates(self) -> None:
        """Measure the selected actor's candidates not measured yet, one after another in a worker, for their
        doubts in the list (the chosen one is measured on its own); stopped by a placement or another selection."""
        if self._measuring is not None:
            self._measuring.cancel()
            self._measuring = None
        actor = self.actor
        if actor is None or self.placing or self.scene is None or actor.prepared is None:
            return
        todo = [c for c in actor.candidates if self.candidate_metrics(c) is None and np.isfinite(c.energy)]
        if not todo:
            return
        scene, prepared = self.scene, actor.prepared

        def job(report, cancelled):
            for done, candidate in enumerate(todo):
                if cancelled():
                    return
                report((candidate, self.placer.measure(scene, prepared, candidate.transform), done + 1))

        def progressed(payload: tuple[Candidate, Metrics, int]) -> None:
            candidate, metrics, done = payload
            self._keep_metrics(actor, candidate, metrics)
            self.taskProgress.emit(TaskKind.METRICS, done / len(todo), f"Measured {done} / {len(todo)} candidates")

        def over() -> None:
            if self._measuring is task:
                self._measuring = None

        task = self._start(TaskKind.METRICS, "Measuring the candidates", job, lambda result: over(),
                           "Cannot measure the candidates", slot="candidates", progressed=progressed,
                           cancelled=over)
        self._measuring = task

    def _measure_inter_actor(self) -> None:
        """``Session.inter_actor`` of the placed actors in a worker (on copies: the session may change meanwhile)."""
        placed = [dataclasses.replace(a) for a in self.session.actors if a.placed and a.prepared is not None]
        if len(placed) < 2:
            self._latest.pop("inter_actor", None)  # a measurement still running is out of date
            self.inter_actor = None
            self.interActorChanged.emit()
            return
        snapshot = Session(actors=placed)

        def measured(result: dict[str, float]) -> None:
            self.inter_actor = result
            self.interActorChanged.emit()

        self._start(TaskKind.METRICS, "Measuring between actors", lambda report, cancelled: snapshot.inter_actor(),
                    measured, "Cannot measure between actors", slot="inter_actor")

    # --- project and export ----------------------------------------------------------------------

    def set_session(self, session: Session, project_path: str | None = None) -> None:
        """Replace the session with one whose scene and actors' clips and weights are loaded (an opened project,
        or a new one): the first actor selected, the undo history and unsaved changes cleared."""
        self.cancel_placement()
        self.session, self.project_path = session, project_path
        self.actor = session.actors[0] if session.actors else None
        self.live, self.inter_actor, self.picked = None, None, None
        self.undo_stack.clear()
        self.sceneChanged.emit()
        self.pickedChanged.emit()
        self.exclusionsChanged.emit()
        self.actorsChanged.emit()
        self.selectionChanged.emit()
        self.timelineChanged.emit()
        self.placementChanged.emit(None)
        session.frame = int(min(max(session.frame, 0), max(self.timeline_frames - 1, 0)))
        self.frameChanged.emit(session.frame)
        self._send_to_placer()
        self._measured = {}
        # Placements that come with the session were searched with its excluded areas, as far as anyone knows.
        self._clear_of = {actor: tuple(session.exclude) for actor in session.actors if actor.placed}
        for actor in session.actors:
            if actor.placed and actor.metrics is None:  # saved while they were being measured
                self._measure(actor)
            elif actor.placed:
                self._keep_metrics(actor, actor.candidates[actor.chosen], actor.metrics)
        self._measure_candidates()
        self._measure_inter_actor()
        self._set_modified(False)

    def save_project(self, path: str | Path) -> bool:
        """Write the session as a project file atomically (small: done in the GUI thread)."""
        if self.session.scene_path is None:
            self.error.emit("Cannot save the project", "open a scene first")
            return False
        try:
            write_project(path, self.session)
        except OSError as error:
            self.error.emit("Cannot save the project", f"{path}: {error.strerror or error}")
            return False
        self.project_path = str(path)
        self._set_modified(False)
        self.projectSaved.emit(str(path))
        return True

    def open_project(self, path: str | Path, confirm: Callable[[], bool] = lambda: True) -> Task | None:
        """Read a project (version 2, or 1 as one actor) and load its scene and clips in a worker; the current
        session stays until that succeeds and ``confirm()`` (asked only then) agrees."""
        path = str(path)
        try:
            session = read_project(path)
        except InputError as error:
            self.error.emit("Cannot open project", describe(error))
            return None

        def job(report, cancelled):
            if session.scene_path is None:
                raise InputError(path, "the project names no scene")
            scene = load_scene(session.scene_path, labels=session.labels, up=session.up,
                               progress=lambda fraction, message: report((0.7 * fraction, message)))
            prepared: dict[str, PreparedClip] = {}
            weighed: dict[tuple, KeyframeWeights] = {}
            inputs = []
            for index, actor in enumerate(session.actors):  # actors of one clip share its posed body
                report((0.7 + 0.3 * index / len(session.actors), f"preparing {actor.name}"))
                if actor.clip_path not in prepared:
                    prepared[actor.clip_path] = prepare_clip(actor.clip_path)
                clip, key = prepared[actor.clip_path], (actor.clip_path, *_weighing(actor.config))
                if key not in weighed:
                    weighed[key] = weights_for(clip, actor.config)
                weights = weighed[key]
                if actor.used is not None and len(actor.used) != len(weights.used):
                    raise InputError(path, f"actor {actor.name!r} has {len(actor.used)} weights but its clip "
                                           f"{actor.clip_path} has {len(weights.used)} frames")
                inputs.append((clip, weights))
            return scene, inputs

        def loaded(result: tuple[Scene, list[tuple[PreparedClip, KeyframeWeights]]]) -> None:
            if not confirm():
                return
            session.scene = result[0]
            for actor, (prepared, weights) in zip(session.actors, result[1], strict=True):
                actor.prepared, actor.weights = prepared, weights
            self.set_session(session, path)
            self.fileOpened.emit(path)

        return self._start(TaskKind.PROJECT, f"Opening {Path(path).name}", job, loaded, "Cannot open project",
                           progressed=self._progress(TaskKind.PROJECT))

    def export_glb(self, path: str | Path) -> Task | None:
        """Write the scene with every actor at its chosen placement (or the clip frame) as GLB, in a worker: one
        animation, "populated", each actor in its colour from its start frame."""

        def write(meshes: list, bodies: list) -> None:
            from paak.io.gltf_export import export_glb  # SciPy, pygltflib

            export_glb(path, meshes, bodies, one_animation="populated")

        return self._export_scene(path, write, TaskKind.EXPORT)

    def export_usdz(self, path: str | Path) -> Task | None:
        """The same as ``export_glb`` as USDZ (or USDA, by the suffix), in a worker; its own slot, so a GLB and a
        USDZ export can run at once. Without usd-core the error dialog says how to install it."""

        def write(meshes: list, bodies: list) -> None:
            from paak.io.usd_export import export_usd  # pxr (usd-core, an optional extra): imported in the worker

            export_usd(path, meshes, bodies)

        return self._export_scene(path, write, "usd")

    def _export_scene(self, path: str | Path, write: Callable[[list, list], None], slot: Hashable) -> Task | None:
        """Run ``write(meshes, bodies)`` in a worker on the scene and every actor (chosen placement or clip frame, its
        colour, its start frame); ``exported`` gets the path."""
        actors = [a for a in self.session.actors if a.prepared is not None]
        if self.scene is None or not actors:
            self.error.emit("Cannot export", "open a scene and a clip first")
            return None
        path, mesh = str(path), self.scene.mesh
        placed = [(a.name, a.prepared.body, self.session.shown_transform(a), (*a.colour, 1.0), a.start_frame)
                  for a in actors]

        def job(report, cancelled):
            from paak.io.gltf_export import PlacedBody, scene_export_meshes

            write(scene_export_meshes(mesh), [PlacedBody(*body) for body in placed])
            return path

        return self._start(TaskKind.EXPORT, f"Exporting {Path(path).name}", job, self.exported.emit, "Cannot export",
                           slot=slot)

    def export_video(self, path: str | Path, requests: list[Frame], scene: SceneMesh | None,
                     bodies: dict[int, tuple[BodySequence, Interactions]], fps: float) -> Task | None:
        """Draw the view's requests (a turntable, the timeline played) in a worker and write them as an animated
        GIF or PNG (``app.video``), atomically; cancel with ``cancel_export``."""
        if scene is None or not requests:
            self.error.emit("Cannot export a video", "open a scene first")
            return None
        path = str(path)

        def job(report, cancelled):
            images = video.render(requests, SceneArrays.of(scene),
                                  {key: BodyArrays.of(*body) for key, body in bodies.items()},
                                  lambda payload: report((0.95 * payload[0], payload[1])), cancelled)
            if images is None:
                return None
            report((0.95, f"writing {Path(path).name}"))
            video.write_animation(path, images, fps)
            return path

        self._video = self._start(TaskKind.EXPORT, f"Exporting {Path(path).name}", job, self.exported.emit,
                                  "Cannot export a video", progressed=self._progress(TaskKind.EXPORT))
        return self._video

    def cancel_export(self) -> None:
        """Stop a video export at its next frame (nothing is written)."""
        if self._video is not None:
            self._video.cancel()

    def shutdown(self) -> bool:
        """Stop the timers, the background work and the placement process (before the application quits); False
        when a task did not finish within 30 s."""
        self._inter_timer.stop()
        self._drag_measure.stop()  # it would start a measurement after the placement process has gone
        self.cancel_placement()
        self.cancel_export()
        finished = self.runner.wait(30_000)
        self.placer.stop()
        return finished

    def _set_modified(self, modified: bool) -> None:
        if modified != self.modified:
            self.modified = modified
            self.modifiedChanged.emit(modified)
