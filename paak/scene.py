"""Scene: the mesh plus a signed-distance grid, a class grid and a floor height map, cached on disk."""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak.errors import InputError
from paak.io.atomic import write_npz
from paak.io.scenes import SceneMesh, load_scene_mesh
from paak.trilinear import interpolate_growing

SDF_CHUNK = 65_536  # points per trilinear lookup pass in Scene.sdf_at
BYTES_PER_CELL = 16  # a grid build's peak per cell, with a margin over the 11-12 measured (docs/architecture.md)
MEMORY_SHARE = 0.8  # of the free memory a build may take
GRID_VERSION = 6  # bump whenever the grid computation changes: it is part of the cache key

ReportLoading = Callable[[float, str], None]  # (fraction done, what is being done) while grids are built


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene mesh with its sdf, class and floor (cell i, j, k centred at origin + cell * (i, j, k))."""

    mesh: SceneMesh
    origin: np.ndarray  # [3] float64, world position of cell (0, 0, 0)
    cell: float
    sdf: np.ndarray  # [X, Y, Z] float32, metres, negative inside solids and below floors
    classes: np.ndarray  # [X, Y, Z] uint8, class of the nearest surface
    floor_height: np.ndarray  # [X, Y] float32, walkable floor top per column, NaN where none
    grid_warnings: tuple[str, ...] = ()  # what the grids' self-check found at load (paak.grid_check)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape (X, Y, Z)."""
        nx, ny, nz = self.sdf.shape
        return nx, ny, nz

    @property
    def bounds(self) -> np.ndarray:
        """World bounds [[min xyz], [max xyz]] of the grid cell centres."""
        return np.stack([self.origin, self.origin + self.cell * (np.asarray(self.shape) - 1)])

    def sdf_at(self, points: np.ndarray) -> np.ndarray:
        """Signed distance [N] at world points [N, 3] by trilinear interpolation (grows outside the grid)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        # In chunks: the temporaries of a whole clip's body (a million points) are fresh pages every call,
        # which made it five times slower than the same work in cache-sized pieces (measured).
        return np.concatenate([self._sdf_chunk(points[start : start + SDF_CHUNK])
                               for start in range(0, len(points), SDF_CHUNK)] or [np.zeros(0)])

    def _sdf_chunk(self, points: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds
        return interpolate_growing(self.sdf.reshape(-1), points, self.origin, self.cell, (lo, hi), self.shape)

    def class_at(self, points: np.ndarray) -> np.ndarray:
        """Class [N] of the nearest surface at world points [N, 3] (nearest cell, clamped to the grid)."""
        i = self._nearest_cell(np.asarray(points, np.float64).reshape(-1, 3), 3)
        return self.classes[i[:, 0], i[:, 1], i[:, 2]]

    def floor_height_at(self, xy: np.ndarray) -> np.ndarray:
        """Walkable floor height [N] below world xy [N, 2] (nearest column; NaN off the floor or grid)."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        i = self._nearest_cell(xy, 2)
        heights = self.floor_height[i[:, 0], i[:, 1]].astype(np.float64)
        lo, hi = self.bounds
        off = ((xy < lo[:2] - self.cell / 2) | (xy > hi[:2] + self.cell / 2)).any(axis=1)
        heights[off] = np.nan
        return heights

    def _nearest_cell(self, coords: np.ndarray, dims: int) -> np.ndarray:
        """Index of the nearest cell centre in the first `dims` axes, clamped to the grid."""
        i = np.rint((coords - self.origin[:dims]) / self.cell).astype(np.int64)
        return np.clip(i, 0, np.asarray(self.shape[:dims]) - 1)


def load_scene(path: str | Path, scale: float | None = None, labels: dict[str, str] | None = None,
               cell: float = 0.02, padding: float = 0.3, cache_dir: str | Path | None = None,
               progress: ReportLoading | None = None, up: str | None = None) -> Scene:
    """Read a scene file and build (or load from the cache) its grids (``scale`` and ``up`` None: detected)."""
    mesh = load_scene_mesh(path, scale=scale, labels=labels, up=up)
    return build_scene(mesh, cell=cell, padding=padding, cache_dir=cache_dir, progress=progress)


def grid_box(mesh: SceneMesh, cell: float = 0.02, padding: float = 0.3) -> tuple[np.ndarray, tuple[int, int, int]]:
    """The grid over a mesh: origin [3] (its padded bounding box's low corner) and shape (X, Y, Z) in cells."""
    lo = mesh.vertices.min(axis=0).astype(np.float64) - padding
    nx, ny, nz = (int(n) for n in np.ceil((mesh.vertices.max(axis=0) + padding - lo) / cell).astype(int) + 1)
    return lo, (nx, ny, nz)


def grid_bytes(shape: tuple[int, int, int]) -> int:
    """What building grids of this shape holds at its peak (measured 11-12 bytes a cell on the demo rooms)."""
    return int(np.prod(np.asarray(shape, np.float64)) * BYTES_PER_CELL)


def available_memory() -> int | None:
    """Bytes the system can give without swapping (Linux's MemAvailable), None where it does not say."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return None


def check_grid_size(mesh: SceneMesh, shape: tuple[int, int, int], cell: float) -> None:
    """InputError naming the scene when its grids would not fit in memory: before anything is allocated."""
    need, free = grid_bytes(shape), available_memory()
    if free is None or need <= MEMORY_SHARE * free:
        return
    size = np.asarray(shape, np.float64) * cell
    raise InputError(mesh.source or None, (
        f"its grids would need {need / 2**30:.1f} GB ({shape[0]} x {shape[1]} x {shape[2]} cells of {cell * 100:g} cm "
        f"over {size[0]:.0f} x {size[1]:.0f} x {size[2]:.0f} m) and {free / 2**30:.1f} GB are free; if the scene "
        "is not in metres give its unit with --scale (0.01 for centimetres), else a coarser cell"))


def build_scene(mesh: SceneMesh, cell: float = 0.02, padding: float = 0.3,
                cache_dir: str | Path | None = None, progress: ReportLoading | None = None) -> Scene:
    """Grids for a scene mesh over its bounding box padded by `padding` metres, cached on disk.

    Whether built or read from the cache, the grids are checked against exact queries near the surfaces
    (``paak.grid_check``). A cache file that fails is reported (in ``Scene.grid_warnings`` and the progress),
    removed and rebuilt; grids built here that fail are rebuilt with every sign near a surface its own (slower),
    and a failure after that is reported, not hidden."""
    from paak.grid_check import check_grids  # libigl (0.2 s to import), which a cold build imports anyway

    report = progress or (lambda fraction, message: None)
    lo, shape = grid_box(mesh, cell, padding)
    check_grid_size(mesh, shape, cell)
    path = cache_path(mesh, cell, padding, cache_dir)
    grids = _read_cache(path, shape)
    said: list[str] = []

    def say(message: str) -> None:
        said.append(message)
        report(0.0, message)

    if grids is not None:
        check = check_grids(mesh, lo, cell, grids[0], grids[3])
        if check.passed:
            report(1.0, "loaded grids from cache")
            return Scene(mesh, lo, cell, *grids[:3])
        say(f"the cached grids {path} failed their check ({check}): removed and rebuilt")
        _remove_cache(path)
    from paak.grids import compute_grids  # Open3D and libigl (about 2 s to import) only when grids are built

    grids = compute_grids(mesh, lo, cell, shape, report)
    check = check_grids(mesh, lo, cell, grids[0], grids[3])
    if not check.passed:
        say(f"the grids failed their check ({check}): rebuilt with exact signs")
        grids = compute_grids(mesh, lo, cell, shape, report, exact_signs=True)
        check = check_grids(mesh, lo, cell, grids[0], grids[3])
        if not check.passed:
            say(f"the grids rebuilt with exact signs still fail their check ({check}): "
                "placements in this scene may be wrong")
    _write_cache_behind(path, grids)
    report(1.0, "grids built")
    return Scene(mesh, lo, cell, *grids[:3], grid_warnings=tuple(said))


# ---------------------------------------------------------------- cache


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


Grids = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # sdf, classes, floor_height, floor_top
GRID_KEYS = ("sdf", "classes", "floor_height", "floor_top")


def _read_cache(path: Path, shape: tuple[int, int, int]) -> Grids | None:
    """Cached grids (``GRID_KEYS``), or None if missing, unreadable (damaged: then removed) or of another shape."""
    wait_for_cache_writes(path)
    try:
        with np.load(path) as data:
            grids = tuple(data[key] for key in GRID_KEYS)
    except FileNotFoundError:
        return None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError):  # damaged on disk: a copy, rebuilt
        _remove_cache(path)
        return None
    sdf, classes, floor_height, floor_top = grids
    return (sdf, classes, floor_height, floor_top) if sdf.shape == shape else None


_writing: dict[Path, threading.Thread] = {}  # cache files being written, by path
_writing_lock = threading.Lock()


def _write_cache_behind(path: Path, grids: Grids) -> None:
    """Write the cache in a thread of its own, so the grids are ready before the disk has them.

    The demo's 96 MB took 0.1-1.2 s to write into fresh page cache on this machine, up to a fifth of a cold
    load. The thread is not a daemon: the interpreter waits for it at exit, and the atomic write leaves no
    partial file."""

    def write() -> None:
        try:
            _write_cache(path, grids)
        finally:
            with _writing_lock:
                if _writing.get(path) is threading.current_thread():
                    del _writing[path]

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


def _write_cache(path: Path, grids: Grids) -> None:
    """Write the grids atomically; an unwritable cache only costs a rebuild next time."""
    sdf, classes, floor_height, floor_top = grids  # under GRID_KEYS
    with contextlib.suppress(OSError):
        write_npz(path, sdf=sdf, classes=classes, floor_height=floor_height, floor_top=floor_top)


def _remove_cache(path: Path) -> None:
    """Remove a damaged or wrong cache file; one that cannot be removed is rebuilt over (or read again) later."""
    with contextlib.suppress(OSError):
        path.unlink(missing_ok=True)
