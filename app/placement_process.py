"""Placement searches in a child process, driven from a worker thread of the GUI process.

Two measurements put the search out of the GUI process. Torch's parallel CPU kernels run about twice
as slowly from a Python worker thread as from a process's main thread (the demo search: 4.8-5.2 s in a
thread, 2.3-2.5 s in a main thread, this 2-core machine); and the search's Python and numpy parts hold
the GIL, which the GUI thread needs. The child keeps the last scene and the actors' clips it was sent, so
a run only sends the weights, the settings and the other actors as obstacles (a few small arrays each).

Messages to the child: ``("scene", Scene)``, ``("clip", key, PreparedClip)``, ``("keep", keys)`` (forget the
other clips), ``("place", key, KeyframeWeights, SearchSettings, obstacles, start_frame)``, ``("measure", key,
transform)``, ``("touch_up", key, transform, metrics)``, ``("stop",)``; it answers a placement with
``("progress", Progress)`` messages and then one of ``("done", PlacementOutcome)``, ``("cancelled", None)`` or
``("failed", Exception)``, a measurement with ``("measured", Metrics)`` or ``("failed", Exception)``, and a touch-up
with ``("touched", (PreparedClip, TouchUpReport))`` (sent large: the fitted body) or ``("failed", Exception)``.
Metrics are measured here too: their pass-through test needs Open3D, whose import (about 1.5 s, mostly holding the
GIL) the GUI process is spared; the child imports it when it starts, before the first Run. The touch-up measures
the placement before and after, so it runs here for the same reason.
"""

from __future__ import annotations

import pickle
import threading
import weakref
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

import numpy as np

from app.pipes import SPAWN, messages, receive, send_large, start_child, stop_child
from paak.open3d_import import import_open3d

# The search's modules are imported where they are used: the child imports them when it starts, the GUI process
# not with its window (it draws the room first).
if TYPE_CHECKING:
    from paak.keyframes.weights import KeyframeWeights
    from paak.metrics import Metrics
    from paak.pipeline import PlacementOutcome, PreparedClip
    from paak.placement import Obstacle, Progress, SearchSettings
    from paak.scene import Scene
    from paak.touchup import TouchUpReport

POLL_S = 0.05  # how often the driving thread looks for messages and for a cancel request


def serve(connection: Connection, cancel: threading.Event) -> None:
    """The placement process's loop (its entry point)."""
    from paak.metrics import evaluate
    from paak.pipeline import run_placement, touch_up_placement
    from paak.placement import Cancelled

    import_open3d()  # the metrics' pass-through test needs it: imported now, not after the first Run
    # place() imports the search where it is used (the GUI process reads paak.placement without it); here it
    # is imported now, or the first Run would wait for it (0.2-0.3 s), and the obstacles' KD-tree (Place all).
    import scipy.spatial  # noqa: F401

    import paak.placement.search  # noqa: F401

    scene, clips = None, {}
    for message in messages(connection):
        kind = message[0]
        if kind == "scene":
            scene = message[1]
        elif kind == "clip":
            clips[message[1]] = message[2]
        elif kind == "keep":
            clips = {key: clips[key] for key in message[1] if key in clips}
        elif kind == "place":
            key, weights, settings, obstacles, start_frame = message[1:]
            try:
                outcome = run_placement(scene, clips[key], weights, settings,
                                        progress=lambda progress: connection.send(("progress", progress)),
                                        cancel=cancel.is_set, obstacles=obstacles, start_frame=start_frame)
            except Cancelled:
                connection.send(("cancelled", None))
            except Exception as error:
                connection.send(("failed", _picklable(error)))
            else:
                connection.send(("done", outcome))
        elif kind == "measure":
            try:
                prepared = clips[message[1]]
                connection.send(("measured", evaluate(scene, prepared.body, prepared.interactions, message[2])))
            except Exception as error:
                connection.send(("failed", _picklable(error)))
        elif kind == "touch_up":
            try:
                touched = touch_up_placement(scene, clips[message[1]], message[2], message[3])
            except Exception as error:
                connection.send(("failed", _picklable(error)))
            else:
                send_large(connection, ("touched", touched))


def _picklable(error: Exception) -> Exception:
    """The error itself if it survives pickling, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")
    return error


class PlacementProcess:
    """One child process running one search at a time; ``place`` is called from a worker thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._process = None
        self._connection: Connection | None = None
        self._cancel = SPAWN.Event()
        # The scene the child holds, by a weak reference: a strong one kept the last room's grids (100 MB) alive here
        # after a project or scene replaced it, until the next Run (a scene freed reads as None: sent again).
        self._scene: weakref.ref[Scene] | None = None
        # The clips the child holds, by key. Holding them here keeps each key (an id) from being reused.
        self._clips: dict[int, PreparedClip] = {}

    def start(self) -> None:
        """Start the child now (it imports Open3D and the core: seconds best spent before the first Run)."""
        with self._lock:
            self._ensure_started()

    @property
    def started(self) -> bool:
        """Whether the child was started (and has not stopped)."""
        return self._process is not None and self._process.is_alive()

    def _ensure_started(self) -> None:
        if self._process is not None and self._process.is_alive():
            return
        self._process, self._connection = start_child(serve, "paak-placement", self._cancel)
        self._scene, self._clips = None, {}

    def load(self, scene: Scene | None, clips: Sequence[PreparedClip]) -> None:
        """Send the scene and the actors' clips ahead of a run and let the child forget other clips (from a
        worker thread), so that Run only sends the weights and the obstacles."""
        with self._lock:
            connection = self._send_inputs(scene, *clips)
            keep = {id(prepared) for prepared in clips}
            if set(self._clips) - keep:
                try:
                    connection.send(("keep", sorted(keep)))
                except (EOFError, OSError) as error:
                    raise self._lost(error) from error
                self._clips = {key: self._clips[key] for key in keep}

    def _send_inputs(self, scene: Scene | None, *clips: PreparedClip) -> Connection:
        """Start the child if needed and send it the scene and clips it does not have yet; its connection."""
        self._ensure_started()
        connection = self._connection
        try:
            if scene is not None and (self._scene is None or scene is not self._scene()):
                send_large(connection, ("scene", scene))
                self._scene = weakref.ref(scene)
            for prepared in clips:
                if id(prepared) not in self._clips:
                    send_large(connection, ("clip", id(prepared), prepared))
                    self._clips[id(prepared)] = prepared
        except (EOFError, OSError) as error:
            raise self._lost(error) from error
        return connection

    def _lost(self, error: Exception) -> RuntimeError:
        self._process = None  # started afresh on the next run
        return RuntimeError(f"the placement process stopped ({type(error).__name__})")

    def place(
        self,
        scene: Scene,
        prepared: PreparedClip,
        weights: KeyframeWeights,
        settings: SearchSettings,
        report: Callable[[Progress], None],
        cancelled: Callable[[], bool],
        obstacles: Sequence[Obstacle] = (),
        start_frame: int = 0,
    ) -> PlacementOutcome:
        """``paak.pipeline.run_placement`` in the child, clear of ``obstacles`` (other actors): progress through
        ``report``, ``cancelled`` polled."""
        from paak.placement import Cancelled

        with self._lock:
            connection = self._send_inputs(scene, prepared)
            try:
                self._cancel.clear()
                connection.send(("place", id(prepared), weights, settings, list(obstacles), start_frame))
                while True:
                    if cancelled():
                        self._cancel.set()
                    if not connection.poll(POLL_S):
                        if not self._process.is_alive():
                            raise EOFError
                        continue
                    kind, payload = connection.recv()
                    if kind == "progress":
                        report(payload)
                    elif kind == "done":
                        return payload
                    elif kind == "cancelled":
                        raise Cancelled
                    else:
                        raise payload
            except (EOFError, OSError) as error:
                raise self._lost(error) from error

    def measure(self, scene: Scene, prepared: PreparedClip, transform: np.ndarray) -> Metrics:
        """``paak.metrics.evaluate`` of a placement in the child (called from a worker thread)."""
        return self._ask(scene, prepared, "measured", ("measure", id(prepared), transform))

    def touch_up(self, scene: Scene, prepared: PreparedClip, transform: np.ndarray,
                 metrics: Metrics | None) -> tuple[PreparedClip, TouchUpReport]:
        """``paak.pipeline.touch_up_placement`` of a placement in the child (called from a worker thread): the
        touched-up clip and the report."""
        return self._ask(scene, prepared, "touched", ("touch_up", id(prepared), transform, metrics))

    def _ask(self, scene: Scene, prepared: PreparedClip, answer: str, message: tuple) -> Any:
        """Send the child one request about a clip and wait for its answer (the payload of ``answer``)."""
        with self._lock:
            connection = self._send_inputs(scene, prepared)
            try:
                connection.send(message)
                while not connection.poll(POLL_S):
                    if not self._process.is_alive():
                        raise EOFError
                kind, payload = receive(connection)
            except (EOFError, OSError) as error:
                raise self._lost(error) from error
            if kind != answer:
                raise payload
            return payload

    def stop(self) -> None:
        """Cancel a running search and end the child."""
        self._cancel.set()
        with self._lock:
            stop_child(self._process, self._connection)
            self._process = None
