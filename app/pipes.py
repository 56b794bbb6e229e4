"""Messages with big arrays over a multiprocessing pipe, shared by the render and placement processes."""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from multiprocessing.connection import Connection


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
