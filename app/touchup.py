"""The touch-up in the application (issue 26): the per-actor toggle (undoable), the touched-up bodies computed in
the placement process from a worker, the rigid placement as a ghost to compare, and the Actors panel's box with the
report.

An actor's touch-up is asked for with ``Actor.touch_up`` (saved in the project) and kept as ``Actor.touched`` with
the clip and placement it was fitted from (``paak.session.TouchedUp``), so a new placement, a nudge or another
candidate makes it out of date at once and the view draws the rigid body until the new one arrives; the stage is
deterministic, so an opened project computes the same bodies again rather than storing them, and a placement that
comes back (an undone nudge, another candidate and back) gets the touch-up computed for it before at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtGui import QUndoCommand

from app.tasks import describe
from app.workers import TaskKind
from paak.metrics import Metrics
from paak.pipeline import PreparedClip
from paak.session import Actor, TouchedUp
from paak.touchup import TouchUpReport

if TYPE_CHECKING:
    from app.placing import PlacingModel  # the floor that holds what a touch-up needs (not app.model, its user)
    from paak.scene import Scene

REFRESH_MS = 300  # a burst of placement changes (a drag's nudges) is touched up once, after it
# The touch-ups of placements that may come back (an undone nudge, another candidate and back) are kept up to this
# many bytes of fitted vertices: about ten of the demo clip's.
RECENT_BYTES = 256 * 2**20
GHOST_COLOUR = (0.55, 0.62, 0.75)  # the rigid placement drawn beside the touched-up body
METRIC_NAMES = {"non_collision": "non-collision", "contact": "contact", "semantic_match": "semantic",
                "foot_floor": "foot-floor", "pass_through": "pass-through"}


class SetTouchUp(QUndoCommand):
    """An actor's touch-up turned on or off."""

    def __init__(self, touch_ups: TouchUps, actor: Actor, on: bool) -> None:
        super().__init__(f"Touch-up {'on' if on else 'off'} for {actor.name}")
        self.touch_ups, self.actor, self.on = touch_ups, actor, on

    def redo(self) -> None:
        self.touch_ups._apply(self.actor, self.on)

    def undo(self) -> None:
        self.touch_ups._apply(self.actor, not self.on)


class TouchUps(QObject):
    """The actors' touch-ups over the model: what to draw and export, computed in the background when due."""

    changed = Signal(object)  # an actor's touch-up setting or result (None: any number of actors)
    compareChanged = Signal()

    def __init__(self, model: PlacingModel) -> None:
        super().__init__(model)
        self.model = model
        self.compare = False  # draw each touched-up actor's rigid placement as a ghost beside it
        self._computing: dict[Actor, tuple[PreparedClip, bytes]] = {}  # what each actor's running task fits
        self._recent: list[tuple[Scene, TouchedUp]] = []  # the latest first, with the scene each was fitted in
        self._refresh = QTimer(self, singleShot=True, interval=REFRESH_MS, timeout=self._start_due)
        for signal in (model.placementChanged, model.actorsChanged, model.sceneChanged):
            signal.connect(lambda *_: self._refresh.start())  # not QTimer.start(msec) with the signal's argument

    # --- what the views show ---------------------------------------------------------------------

    def ghost(self, actor: Actor) -> PreparedClip | None:
        """The rigid clip to draw beside an actor shown touched up, when comparing (else None)."""
        fit = actor.fit
        if not self.compare or fit is None or not fit.report.applied or self.model.display_clip(actor) is actor.ready:
            return None
        return actor.ready

    def describe(self, actor: Actor | None) -> str:
        """The touch-up box's text for an actor: off, waiting, or its report with the metrics before and after."""
        if actor is None or not actor.touch_up:
            return "Off: the body moves as recorded, placed as a whole."
        if not actor.placed:
            return "On: the body is touched up once it is placed."
        fit = actor.fit
        if fit is None:
            return "Touching up..."
        return describe_report(fit.report)

    # --- editing ---------------------------------------------------------------------------------

    def set_enabled(self, actor: Actor | None, on: bool) -> bool:
        """Turn an actor's touch-up on or off (undoable)."""
        if actor is None or actor.touch_up == on:
            return False
        self.model.undo_stack.push(SetTouchUp(self, actor, on))
        return True

    def set_compare(self, on: bool) -> None:
        """Draw (or not) each touched-up actor's rigid placement as a ghost."""
        if on != self.compare:
            self.compare = on
            self.compareChanged.emit()

    def _apply(self, actor: Actor, on: bool) -> None:
        actor.touch_up = on
        self.model.select(actor)
        self.model._set_modified(True)
        self.changed.emit(actor)
        self.model._inter_timer.start()  # the others meet its body as shown
        self._start_due()

    # --- computing -------------------------------------------------------------------------------

    def _start_due(self) -> None:
        """Start the touch-up of every actor that asks for one its placement does not have yet (each in a worker,
        through the placement process)."""
        model = self.model
        # Those of another scene are let go (with their scene's grids, a room's hundreds of megabytes).
        self._recent = [entry for entry in self._recent if entry[0] is model.scene]
        if model.scene is None:
            return
        for actor in model.session.actors:
            if not actor.touch_up_due or actor is model.placing_actor:
                continue
            recent = self._recent_fit(actor)
            if recent is not None:
                self._show(actor, recent)
                continue
            wanted = (actor.ready, actor.transform.tobytes())
            running = self._computing.get(actor)
            if running is not None and running[0] is wanted[0] and running[1] == wanted[1]:
                continue
            self._start(actor)

    def _start(self, actor: Actor) -> None:
        model, scene, prepared = self.model, self.model.scene, actor.ready
        transform, metrics = actor.transform.copy(), actor.metrics
        fitting = self._computing[actor] = (prepared, transform.tobytes())

        def job(report, cancelled) -> tuple[PreparedClip, TouchUpReport] | None:
            return None if cancelled() else model.placer.touch_up(scene, prepared, transform, metrics)

        def over() -> None:
            if self._computing.get(actor) is fitting:  # not a newer task's
                del self._computing[actor]
            self._refresh.start()  # a change that came while it ran

        def done(result: tuple[PreparedClip, TouchUpReport] | None) -> None:
            over()
            if result is not None and model.scene is scene and actor in model.session.actors:
                fit = TouchedUp(prepared, transform, *result)
                self._remember(scene, fit)
                self._show(actor, fit)

        def failed(error: Exception) -> None:
            over()
            model.error.emit("Cannot touch up", describe(error))

        model._start(TaskKind.TOUCH_UP, f"Touching up {actor.name}", job, done, "Cannot touch up",
                     slot=(TaskKind.TOUCH_UP, id(actor)), failed=failed, cancelled=over)
        self.changed.emit(actor)

    def _show(self, actor: Actor, fit: TouchedUp) -> None:
        """An actor's touch-up arrived: shown, and met by the other actors as shown."""
        actor.touched = fit
        self.changed.emit(actor)
        self.model._inter_timer.start()

    def _recent_fit(self, actor: Actor) -> TouchedUp | None:
        """A touch-up computed before for the actor's clip and placement in this scene (the stage is deterministic)."""
        return next((fit for scene, fit in self._recent
                     if scene is self.model.scene and fit.fits(actor.ready, actor.transform)), None)

    def _remember(self, scene: Scene, fit: TouchedUp) -> None:
        """Keep a computed touch-up, the latest first, within ``RECENT_BYTES``."""
        kept, size = [], 0
        for entry in [(scene, fit), *self._recent]:
            size += entry[1].prepared.body.vertices.nbytes
            if size > RECENT_BYTES:
                break
            kept.append(entry)
        self._recent = kept


def describe_report(report: TouchUpReport) -> str:
    """A touch-up report in plain words: applied or why not, what changed, the metrics before and after."""
    if not report.applied:
        head = (f"Left as placed: {report.reason}." if report.reason else
                "Nothing to fit: the body already rests on its furniture.")
    else:
        head = (f"Applied to {report.frames_touched} frames: the root moved up to "
                f"{100 * report.largest_root_offset_m:.1f} cm, joints turned up to "
                f"{report.largest_joint_change_deg:.0f}°; support gap {100 * report.support_gap_before_m:.1f} → "
                f"{100 * report.support_gap_after_m:.1f} cm, foot skating {100 * report.foot_skating_before_m:.1f} → "
                f"{100 * report.foot_skating_after_m:.1f} cm.")
    return head + "<br>" + _metrics_line(report.metrics_before, report.metrics_after)


def _metrics_line(before: Metrics, after: Metrics) -> str:
    """The metrics before → after, one pair per metric."""
    old, new = before.as_dict(), after.as_dict()
    return ", ".join(f"{METRIC_NAMES.get(name, name)} {old[name]:.3f} → {new[name]:.3f}" for name in old)
