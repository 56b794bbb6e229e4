"""Atomic writes: a temporary file (or folder) beside the target, then a rename, so no half-written output."""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

PARTIAL_SUFFIX = ".partial"  # the temporary folders of atomic_directory (what a killed writer leaves behind)
STALE_TEMPORARY_S = 24 * 3600  # a temporary file this old is no write in progress: its writer was killed


@contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it replaces ``path``.

    The temporary file is created with mode 0o666 less the user's umask, as any program's output is
    (``tempfile.mkstemp`` would leave the result readable by its owner only). A process killed while it writes
    leaves its temporary (hidden, never read as the target); the next write of the target removes those older than
    ``STALE_TEMPORARY_S``."""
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
    remove_stale_temporaries(target.parent, f".{glob.escape(target.name)}.*")


def remove_stale_temporaries(folder: Path, pattern: str, older_than_s: float = STALE_TEMPORARY_S) -> int:
    """Remove the files matching ``pattern`` in ``folder`` older than ``older_than_s`` (temporaries of killed
    writers); how many were removed."""
    removed = 0
    cutoff = time.time() - older_than_s
    for path in folder.glob(pattern):
        with contextlib.suppress(OSError):
            if path.is_file() and path.stat().st_mtime < cutoff:
                path.unlink()
                removed += 1
    return removed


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
