"""Child processes and their pipes, shared by the render and placement processes: start, stop, messages
(big arrays sent out of band)."""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.process
import os
import pickle
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection

VERBOSE_ENV = "PAAK_VERBOSE"  # set: the child processes' own output reaches the terminal
SPAWN = multiprocessing.get_context("spawn")  # a fresh interpreter: no copy of the GUI's threads and Qt state


def start_child(target: Callable[..., None], name: str, *args: object) -> tuple[multiprocessing.process.BaseProcess,
                                                                               Connection]:
    """A spawned daemon process running ``target(connection, *args)``, and this side's end of the pipe."""
    ours, theirs = SPAWN.Pipe()
    process = SPAWN.Process(target=_run_quietly, args=(target, theirs, *args), name=name, daemon=True)
    process.start()
    theirs.close()  # the child's end: with it open here, a dead child would never read as end of file
    return process, ours


def _run_quietly(target: Callable[..., None], *args: object) -> None:
    """Run a child's ``target`` with its stdout and stderr on /dev/null unless $PAAK_VERBOSE is set: Open3D's
    renderer prints its engine and OpenGL versions at every start; a child's failure reaches the window through
    the pipe anyway (``paak-studio --verbose`` shows everything)."""
    if not os.environ.get(VERBOSE_ENV):
        with open(os.devnull, "wb") as devnull:
            for fd in (1, 2):
                os.dup2(devnull.fileno(), fd)
    target(*args)


def stop_child(process: multiprocessing.process.BaseProcess | None, connection: Connection | None) -> None:
    """Ask a child to end (``("stop",)``), and make sure it does."""
    if process is None:
        return
    with contextlib.suppress(OSError, ValueError):  # already gone
        connection.send(("stop",))
    process.join(5)
    if process.is_alive():
        process.terminate()
    connection.close()


def send_large(connection: Connection, message: tuple) -> None:
    """Send a message holding big arrays without copying them under the GIL.

    Pickle protocol 5 leaves the arrays' memory out of the pickle; each buffer is then written straight
    from the array (the writes release the GIL), so the GUI thread keeps running while a scene goes over.
    """
    buffers: list[pickle.PickleBuffer] = []
    header = pickle.dumps(message, protocol=5, buffer_callback=buffers.append)
    connection.send(("buffers", len(buffers)))
    connection.send_bytes(header)
    for buffer in buffers:
        connection.send_bytes(buffer.raw())


def receive(connection: Connection) -> tuple:
    """The next message, reassembling one sent by ``send_large``."""
    message = connection.recv()
    if message[0] != "buffers":
        return message
    header = connection.recv_bytes()
    buffers = [bytearray(connection.recv_bytes()) for _ in range(message[1])]  # writable arrays, as sent
    return pickle.loads(header, buffers=buffers)


def messages(connection: Connection) -> Iterator[tuple]:
    """A child process's incoming messages, until ``("stop",)`` or the parent's end closing."""
    while True:
        try:
            message = receive(connection)
        except EOFError:
            return
        if message[0] == "stop":
            return
        yield message
