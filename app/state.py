"""The application's state over ``paak.session.Session``: the selected actor, what the views ask of them, and the
signals that tell the views of every change.

The session (scene, actors, scene frame) is the one copy of the state; ``ModelState`` adds the selected actor (the
weights, settings, candidates and metrics the panels show are its), the settings for new actors, the undo stack, a
running placement's queue and live seed, the modified flag and the project path, and hands the scene and clips to
the placement process. The floors above it act on this state: ``app.placing`` (placement and measuring),
``app.project`` (project files, export) and ``app.model`` (the undoable edits).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import Signal
from PySide6.QtGui import QUndoStack

from app import staleness
from app.tasks import TaskHost
from app.workers import Task, TaskRunner
from paak.keyframes.weights import KeyframeWeights
from paak.metrics import Metrics
from paak.pipeline import PreparedClip
from paak.scene import Scene
from paak.session import Actor, Config, Session

# paak.placement's search is imported by the placement process, not with the window: it shows and draws the room
# first.
if TYPE_CHECKING:
    from paak.placement import Candidate


class ModelState(TaskHost):
    """The session, the selected actor and the undo stack, with signals for the views."""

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
    modifiedChanged = Signal(bool)
    projectSaved = Signal(str)
    fileOpened = Signal(str)  # a scene, clip or project loaded and in use (a recent file)
    exported = Signal(str)

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__(runner)
        self.undo_stack = QUndoStack(self)
        self.session = Session()
        self.actor: Actor | None = None  # the selected one
        self.defaults = Config()  # the settings a new actor gets: the last ones set
        self.live: Candidate | None = None
        self.picked: int | None = None  # the scene object picked in the view
        self._clear_of: dict[Actor, tuple] = {}  # the excluded areas each actor's placement was searched with
        self.placing_actor: Actor | None = None
        self.queue: list[Actor] = []  # the actors a Place all has still to place, in order
        self.batch_size = 0  # how many actors the running Run (1) or Place all places
        self.last_placed: list[Actor] = []  # the actors the last Run or Place all placed
        self.modified = False
        self.project_path: str | None = None
        self._placement: Task | None = None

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
        return staleness.placement_stale(actor, self._clear_of.get(actor), self.session.exclude)

    def display_transform(self, actor: Actor | None = None) -> np.ndarray:
        """Where an actor (default: the selected one) is drawn: the live seed while it is searched, else its
        chosen candidate, else on the floor in the middle of the room (``Session.shown_transform``)."""
        actor = self.actor if actor is None else actor
        if actor is None:
            return np.eye(4)
        if actor is self.placing_actor and self.live is not None:
            return self.live.transform
        return self.session.shown_transform(actor)

    def display_clip(self, actor: Actor) -> PreparedClip:
        """The clip an actor is drawn, exported and met by the others with: touched up once its touch-up is computed
        (``app.touchup``), the rigid one while its search shows live seeds (a touch-up belongs to its placement)."""
        if actor is self.placing_actor and self.live is not None:
            return actor.ready
        return actor.shown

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

    def _set_modified(self, modified: bool) -> None:
        if modified != self.modified:
            self.modified = modified
            self.modifiedChanged.emit(modified)
