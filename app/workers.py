"""Background tasks on a thread pool: progress, result, error and cancellation delivered as Qt signals."""

from __future__ import annotations

import enum
import sys
import threading
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, QRunnable, QThreadPool, QTimer, Signal

# A job receives report(payload) and cancelled() -> bool, and returns its result.
Job = Callable[[Callable[[Any], None], Callable[[], bool]], Any]


class TaskKind(enum.StrEnum):
    """The kinds of background work; of several tasks of one kind only the last started one's result counts."""

    SCENE = "scene"
    CLIP = "clip"
    PROJECT = "project"
    WEIGH = "weigh"
    PLACE = "place"
    METRICS = "metrics"
    EXPORT = "export"
    TOUCH_UP = "touch_up"


LOADING = (TaskKind.SCENE, TaskKind.CLIP, TaskKind.PROJECT, TaskKind.WEIGH)  # what a fresh window waits for


class Task(QObject):
    """One job's handle in the GUI thread: its signals arrive queued from the worker."""

    progressed = Signal(object)
    succeeded = Signal(object)
    failed = Signal(object)  # the exception
    cancelled = Signal()
    ended = Signal()  # after any of the three above

    def __init__(self, kind: TaskKind) -> None:
        super().__init__()
        self.kind = kind
        self._cancel = threading.Event()

    def cancel(self) -> None:
        """Ask the job to stop at its next check."""
        self._cancel.set()

    def is_cancelled(self) -> bool:
        """Whether cancellation was asked for."""
        return self._cancel.is_set()


class _Runnable(QRunnable):
    def __init__(self, task: Task, job: Job) -> None:
        super().__init__()
        self.task, self.job = task, job

    def run(self) -> None:
        task, job = self.task, self.job
        # PySide's QThreadPool keeps every runnable it started (its Python object) for as long as the pool lives:
        # let go of the job and the task, and so of what the job holds (a scene, an opened project's session).
        del self.task, self.job
        try:
            result = job(task.progressed.emit, task.is_cancelled)
        except Exception as error:
            if _is_cancelled(error):
                task.cancelled.emit()
            else:
                task.failed.emit(error)
        else:
            if task.is_cancelled():
                task.cancelled.emit()
            else:
                task.succeeded.emit(result)
        task.ended.emit()


def _is_cancelled(error: Exception) -> bool:
    """Whether ``error`` is a search's ``paak.placement.Cancelled``. Only a job that imported paak.placement can
    have raised it, so this does not import it for the others."""
    records = sys.modules.get("paak.placement.records")
    return records is not None and isinstance(error, records.Cancelled)


def _disconnect(task: Task, signals: set[str]) -> None:
    """Drop an ended task's connections. Its callbacks close over the task itself (and over what they use: an opened
    project's session with its scene), a cycle through Qt's connections that Python's collector cannot see; kept,
    every task lived as long as the process (issue 28: 120-170 MB a project opened, measured)."""
    for name in signals:
        getattr(task, name).disconnect()


class TaskRunner(QObject):
    """Starts jobs on its own pool and keeps their handles alive until they end."""

    def __init__(self, threads: int = 2) -> None:
        super().__init__()
        self.pool = QThreadPool()
        self.pool.setMaxThreadCount(threads)
        self._running: set[Task] = set()

    def start(self, kind: TaskKind, job: Job, succeeded: Callable[[Any], None] | None = None,
              failed: Callable[[Exception], None] | None = None, progressed: Callable[[Any], None] | None = None,
              cancelled: Callable[[], None] | None = None, ended: Callable[[], None] | None = None) -> Task:
        """Run ``job`` in the pool with the callbacks (called in the GUI thread) connected first."""
        task = Task(kind)
        self._running.add(task)
        task.ended.connect(lambda: self._running.discard(task))  # first: an ``ended`` callback sees it gone
        connected = {"ended"}
        for name, slot in (("succeeded", succeeded), ("failed", failed), ("progressed", progressed),
                           ("cancelled", cancelled), ("ended", ended)):
            if slot is not None:
                getattr(task, name).connect(slot)
                connected.add(name)
        task.ended.connect(lambda: QTimer.singleShot(0, lambda: _disconnect(task, connected)))  # last, once it ran
        self.pool.start(_Runnable(task, job))
        return task

    def running(self, kind: TaskKind) -> list[Task]:
        """The tasks of that kind still running."""
        return [task for task in self._running if task.kind == kind]

    def wait(self, timeout_ms: int = -1) -> bool:
        """Block until every job has finished (for shutdown)."""
        for task in self._running:
            task.cancel()
        return self.pool.waitForDone(timeout_ms)
