"""The on-disk grid cache: one ``.npz`` per scene and grid parameters, verified on read, bounded in size (least
recently used evicted), locked while its grids are built so that concurrent builders build once (issue 28).

A cache entry is a copy: anything wrong with it (damaged, of another shape, or grids that fail their self-check in
``paak.scene.build_scene``) is reported in one line, removed and rebuilt. The files of a cache folder:

- ``<key>.npz``: an entry (``GRID_KEYS``, uncompressed; zip's CRC-32 of every member is checked as it is read);
- ``<key>.lock``: empty, ``flock``ed by the process building the entry's grids until the entry is on disk;
- ``.<key>.npz.<random>.npz``: a temporary being written (``paak.io.atomic``), renamed into the entry when whole;
  one older than ``paak.io.atomic.STALE_TEMPORARY_S`` (a day) was left by a killed writer and is removed.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import threading
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak.errors import InputError
from paak.io.atomic import remove_stale_temporaries, write_npz
from paak.io.scene_mesh import SceneMesh

GRID_VERSION = 7  # bump whenever the grid computation changes: it is part of the cache key
MAX_GB_ENV = "PAAK_CACHE_MAX_GB"
DEFAULT_MAX_GB = 4.0  # about 40 rooms of 60-100 MB
LOCK_SUFFIX = ".lock"

Grids = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # under GRID_KEYS
GRID_KEYS = ("sdf", "classes", "floor_height", "floor_top", "floor_nearest")


def cache_dir_default() -> Path:
    """`$PAAK_CACHE_DIR` if set, else ~/.cache/paak/grids."""
    env = os.environ.get("PAAK_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "paak" / "grids"


def cache_path(mesh: SceneMesh, cell: float, padding: float, cache_dir: str | Path | None = None) -> Path:
    """Cache file of a mesh's grids: keyed by file digest, mesh arrays, grid parameters and GRID_VERSION."""
    key = hashlib.sha256(f"{GRID_VERSION}|{float(cell)!r}|{float(padding)!r}|{mesh.digest}".encode())
    for array in (mesh.vertices, mesh.faces, mesh.face_class, mesh.face_object):
        key.update(np.ascontiguousarray(array).tobytes())
    root = Path(cache_dir) if cache_dir is not None else cache_dir_default()
    return root / f"{key.hexdigest()}.npz"


def max_bytes() -> int:
    """The cache folder's size bound: ``$PAAK_CACHE_MAX_GB`` gigabytes (10^9 bytes), default ``DEFAULT_MAX_GB``."""
    text = os.environ.get(MAX_GB_ENV, "").strip()
    if not text:
        return int(DEFAULT_MAX_GB * 1e9)
    try:
        gigabytes = float(text)
    except ValueError:
        gigabytes = -1.0
    if not gigabytes >= 0:  # also NaN
        raise InputError(None, f"{MAX_GB_ENV}={text!r}: expected a size in GB, a number 0 or more")
    return int(gigabytes * 1e9)


# ---------------------------------------------------------------- reading


def read_cache(path: Path, shape: tuple[int, int, int]) -> tuple[Grids | None, str]:
    """The cached grids and "", or None and why not: "" when there is no entry, else the one-line problem of a
    damaged entry or one of another shape (then removed). A hit marks the entry used (its mtime), for eviction."""
    wait_for_cache_writes(path)
    try:
        with np.load(path) as data:
            grids: Grids = (data["sdf"], data["classes"], data["floor_height"], data["floor_top"],
                            data["floor_nearest"])
    except FileNotFoundError:
        return None, ""
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as error:  # damaged on disk
        remove_entry(path)
        return None, f"the cached grids {path} cannot be read ({type(error).__name__}: {error}): removed and rebuilt"
    shapes = [grid.shape for grid in grids]
    if shapes != [shape, shape, shape[:2], shape[:2], (2, *shape[:2])]:
        remove_entry(path)
        return None, f"the cached grids {path} have shapes {shapes}, not {shape}: removed and rebuilt"
    with contextlib.suppress(OSError):  # a read-only cache still serves
        os.utime(path)
    return grids, ""


def remove_entry(path: Path) -> None:
    """Remove a cache entry (damaged, wrong, evicted); one that cannot be removed is rebuilt over later."""
    with contextlib.suppress(OSError):
        path.unlink(missing_ok=True)


# ---------------------------------------------------------------- the lock of an entry being built


class EntryLock:
    """The ``flock`` on ``<key>.lock`` held while an entry's grids are built and written (``building``)."""

    def __init__(self, fd: int | None) -> None:
        self._fd = fd
        self.handed_over = False  # to the thread writing the entry, which releases it once the file is on disk

    def release(self) -> None:
        """Let the next builder (or reader waiting for this one) go on."""
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases its flock
            self._fd = None


def lock_path(entry: Path) -> Path:
    """The lock file beside a cache entry."""
    return entry.with_suffix(LOCK_SUFFIX)


@contextlib.contextmanager
def building(entry: Path, waiting: Callable[[], None] = lambda: None) -> Iterator[EntryLock]:
    """Hold the entry's lock: another process (or thread) building the same grids holds it until its entry is on
    disk, so ``waiting`` is called and this blocks until then; read the cache again inside. Released at the end
    unless handed to ``write_behind``. A cache folder where no lock can be taken (read-only) builds unlocked."""
    lock = EntryLock(_acquire(lock_path(entry), waiting))
    try:
        yield lock
    finally:
        if not lock.handed_over:
            lock.release()


def _acquire(path: Path, waiting: Callable[[], None]) -> int | None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                waiting()
                fcntl.flock(fd, fcntl.LOCK_EX)
            # The lock file may have been removed (evicted with its entry, `paak cache clear`) between the open and
            # the lock: a lock on a removed file excludes no one, so take the one now at the path.
            try:
                if os.stat(path).st_ino == os.fstat(fd).st_ino:
                    return fd
            except FileNotFoundError:
                pass
            os.close(fd)
    except OSError:
        return None


def _remove_lock_if_free(path: Path) -> bool:
    """Remove a lock file nobody holds (taken while it is removed, see ``_acquire``); whether it is gone."""
    try:
        fd = os.open(path, os.O_RDWR)
    except FileNotFoundError:
        return True
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        path.unlink(missing_ok=True)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


# ---------------------------------------------------------------- writing


_writing: dict[Path, threading.Thread] = {}  # cache files being written, by path
_writing_lock = threading.Lock()


def write_behind(path: Path, grids: Grids, lock: EntryLock | None = None) -> None:
    """Write the entry in a thread of its own, so the grids are ready before the disk has them; ``lock`` (the
    entry's, from ``building``) is released once the file is on disk, then the folder is brought under its bound.

    The demo's 96 MB took 0.1-1.2 s to write into fresh page cache on this machine, up to a fifth of a cold
    load. The thread is not a daemon: the interpreter waits for it at exit, and the atomic write leaves no
    partial file."""
    if lock is not None:
        lock.handed_over = True

    def write() -> None:
        try:
            write_cache(path, grids)
        finally:
            if lock is not None:
                lock.release()
            with _writing_lock:
                if _writing.get(path) is threading.current_thread():
                    del _writing[path]
        with contextlib.suppress(OSError, InputError):  # a bad bound is said by `paak cache info`, not here
            enforce_bound(path.parent, keep=path)

    thread = threading.Thread(target=write, name=f"paak cache {path.stem[:8]}")
    with _writing_lock:
        _writing[path] = thread
    thread.start()


def wait_for_cache_writes(path: Path | None = None) -> None:
    """Wait until the cache file at ``path`` (or every one this process is writing) is on disk."""
    with _writing_lock:
        threads = [thread for written, thread in _writing.items() if path in (None, written)]
    for thread in threads:
        thread.join()


def write_cache(path: Path, grids: Grids) -> None:
    """Write the grids atomically; an unwritable cache only costs a rebuild next time."""
    sdf, classes, floor_height, floor_top, floor_nearest = grids  # under GRID_KEYS
    with contextlib.suppress(OSError):
        write_npz(path, sdf=sdf, classes=classes, floor_height=floor_height, floor_top=floor_top,
                  floor_nearest=floor_nearest)


# ---------------------------------------------------------------- the folder: size bound, stale files, info, clear


@dataclass(frozen=True)
class CacheInfo:
    """What a cache folder holds."""

    folder: Path
    entries: int
    entry_bytes: int
    temporaries: int  # being written, or left by a killed writer and not yet stale
    temporary_bytes: int
    max_bytes: int


def _entries(folder: Path) -> list[tuple[Path, os.stat_result]]:
    """The folder's entries with their stat, least recently used first."""
    found = []
    for path in folder.glob("*.npz"):
        if not path.name.startswith("."):
            with contextlib.suppress(FileNotFoundError):
                found.append((path, path.stat()))
    return sorted(found, key=lambda item: item[1].st_mtime_ns)


def _temporaries(folder: Path) -> list[tuple[Path, os.stat_result]]:
    found = []
    for path in folder.glob(".*.npz"):
        with contextlib.suppress(FileNotFoundError):
            found.append((path, path.stat()))
    return found


def enforce_bound(folder: Path, keep: Path | None = None, limit: int | None = None) -> list[Path]:
    """Remove stale temporaries, then the least recently used entries (never ``keep``, the one just written) until
    the folder's entries fit ``limit`` (default ``max_bytes()``); the entries evicted."""
    limit = max_bytes() if limit is None else limit
    remove_stale_temporaries(folder, ".*.npz")
    entries = _entries(folder)
    total = sum(stat.st_size for _, stat in entries)
    evicted = []
    for path, stat in entries:
        if total <= limit:
            break
        if path == keep:
            continue
        remove_entry(path)
        _remove_lock_if_free(lock_path(path))
        total -= stat.st_size
        evicted.append(path)
    return evicted


def cache_info(folder: Path | None = None) -> CacheInfo:
    """What the cache folder (default ``cache_dir_default()``) holds, and its bound."""
    folder = cache_dir_default() if folder is None else folder
    entries, temporaries = _entries(folder), _temporaries(folder)
    return CacheInfo(folder, len(entries), sum(s.st_size for _, s in entries), len(temporaries),
                     sum(s.st_size for _, s in temporaries), max_bytes())


def clear_cache(folder: Path | None = None) -> tuple[int, int]:
    """Remove every entry, stale temporary and free lock file; (entries removed, bytes freed). A temporary being
    written and the lock of a build in progress are left to their process."""
    folder = cache_dir_default() if folder is None else folder
    entries = _entries(folder)
    for path, _ in entries:
        remove_entry(path)
    remove_stale_temporaries(folder, ".*.npz")
    for path in folder.glob(f"*{LOCK_SUFFIX}"):
        _remove_lock_if_free(path)
    return len(entries), sum(stat.st_size for _, stat in entries)
