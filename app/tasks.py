"""The lifecycle of the model's background work: tasks on the worker threads and the placement process.

``TaskHost`` is the lowest floor of the application's model (``app.model.StudioModel`` builds on it): it starts
each task in a slot, of which only the last started task's result counts, reports the task's start, progress and end
to the status bar and its failure as one line for a dialog, and owns the placement process.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from PySide6.QtCore import QObject, Signal

from app.placement_process import PlacementProcess
from app.workers import Job, Task, TaskKind, TaskRunner
from paak.errors import InputError


def describe(error: Exception) -> str:
    """One line for a dialog: ``path: problem`` for bad input, the type and message otherwise."""
    return str(error) if isinstance(error, InputError) else f"{type(error).__name__}: {error}"


class TaskHost(QObject):
    """The worker threads, the placement process and the last started task of each slot."""

    taskStarted = Signal(str, str)  # TaskKind, label
    taskProgress = Signal(str, float, str)  # TaskKind, fraction, message
    taskEnded = Signal(str)  # TaskKind
    error = Signal(str, str)  # title, message

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__()
        self.runner = runner if runner is not None else TaskRunner()
        # Started by ``start_placer`` once the room is drawn (its imports would take a core from the first frame),
        # or by the first Run or measurement before that.
        self.placer = PlacementProcess()
        self._latest: dict[Hashable, Task] = {}  # the last started task of each slot

    def busy(self, kind: TaskKind) -> bool:
        """Whether a task of that kind is running."""
        return bool(self.runner.running(kind))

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
