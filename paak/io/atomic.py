"""Atomic writes: a temporary file (or folder) beside the target, then a rename, so no half-written output."""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

PARTIAL_SUFFIX = ".partial"  # the temporary folders of atomic_directory (what a killed writer leaves behind)


@contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it replaces ``path``.

    The temporary file is created with mode 0o666 less the user's umask, as any program's output is
    (``tempfile.mkstemp`` would leave the result readable by its owner only)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.parent / f".{target.name}.{uuid.uuid4().hex[:12]}{suffix or target.suffix}"
    os.close(os.open(temporary, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    try:
        yield Path(temporary)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` to fill; on success it becomes ``path`` by a rename, so the folder
    appears complete or not at all. A folder already at ``path`` is renamed aside first, then removed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.parent / f".{target.name}.{uuid.uuid4().hex[:12]}{PARTIAL_SUFFIX}"
    temporary.mkdir()
    try:
        yield temporary
        if target.exists():
            replaced = temporary.with_name(f".{target.name}.{uuid.uuid4().hex[:12]}.old")
            os.replace(target, replaced)
            os.replace(temporary, target)
            shutil.rmtree(replaced, ignore_errors=True)
        else:
            os.replace(temporary, target)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], Any]) -> None:
    """Call ``write`` on a binary file object that becomes ``path`` only if it returns."""
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        write(stream)


def write_json(path: str | Path, data: Any) -> None:
    """Write JSON atomically, converting numpy arrays and scalars."""
    text = json.dumps(data, indent=2, default=_plain)
    write_atomic(path, lambda stream: stream.write(text.encode()))


def write_npz(path: str | Path, compressed: bool = False, **arrays: Any) -> None:
    """Write an npz atomically (uncompressed unless ``compressed``)."""
    if compressed:
        write_atomic(path, lambda stream: np.savez_compressed(stream, **arrays))
    else:
        write_atomic(path, lambda stream: np.savez(stream, **arrays))


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")
