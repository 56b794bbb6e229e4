"""Placement and measuring on the application's state: a Run, a Place all (one actor after another), Place On an
object, nudges by hand and Refine from here, the chosen candidate, and the metrics measured in the placement
process (the chosen candidate's, the other candidates' for their doubts, and between the placed actors).

Searches and measurements run in the placement process (``app.placement_process``) from a worker; their results
are applied here in the GUI thread if they still belong to the state they were started for (``app.staleness``).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QTimer

from app.commands import SetCandidate
from app.staleness import still_chosen, still_posed
from app.state import ModelState
from app.tasks import describe
from app.workers import Task, TaskKind, TaskRunner
from paak.keyframes.weights import with_overrides
from paak.metrics import Metrics
from paak.pipeline import PlacementOutcome
from paak.session import Actor, Session
from paak.transforms import transform_points

# paak.placement's search is imported by the placement process, not with the window: it shows and draws the room
# first.
if TYPE_CHECKING:
    from paak.placement import Candidate, Progress

INTER_ACTOR_DELAY_MS = 200  # a burst of edits (start-frame spin box steps) is measured once, after it
DRAG_MEASURE_MS = 150  # a dragged body's metrics are measured this long after it last moved


class PlacingModel(ModelState):
    """The placement searches and the measurements of the session's actors."""

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__(runner)
        self._measured: dict[int, tuple[Candidate, Metrics]] = {}  # candidates' metrics, by the candidate's id
        self._measuring: Task | None = None  # measuring the selected actor's other candidates
        self._dragging = False  # a nudge of a mouse gesture is being applied
        self.inter_actor: dict[str, float] | None = None  # Session.inter_actor of the placed actors
        self._inter_timer = QTimer(self, singleShot=True, interval=INTER_ACTOR_DELAY_MS,
                                   timeout=self._measure_inter_actor)
        # A body dragged with the mouse is measured once the pointer rests, not once per mouse move (a queue of
        # measurements would lag behind the hand).
        self._drag_measure = QTimer(self, singleShot=True, interval=DRAG_MEASURE_MS,
                                    timeout=lambda: self.actor is not None and self.actor.placed
                                    and self._measure(self.actor))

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
        others = [(self.display_clip(a).body, a.transform, a.start_frame) for a in self.session.actors
                  if a is not actor and a.placed and a.prepared is not None and a not in self.queue]

        def job(report, cancelled):
            from paak.placement import obstacle

            obstacles = [obstacle(*other) for other in others]
            return self.placer.place(scene, prepared, weights, settings, report, cancelled, obstacles, start_frame)

        def failed(error: Exception) -> None:
            self._placement_over(False)
            self.error.emit("Placement failed", describe(error))

        def placed(outcome: PlacementOutcome) -> None:
            if self.scene is scene and still_posed(self.session, actor, prepared):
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
        self.undo_stack.push(SetCandidate(self._set_candidate, actor, before, after, gesture))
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
            if still_chosen(actor, index, candidate):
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

    def select(self, actor: Actor | None) -> None:
        """Make an actor of the session (or none) the selected one, whose curves, candidates and metrics show."""
        if actor is self.actor or (actor is not None and actor not in self.session.actors):
            return
        self.actor = actor
        self.selectionChanged.emit()
        self._measure_candidates()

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

