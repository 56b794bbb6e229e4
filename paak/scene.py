"""Scene: the mesh plus a signed-distance grid, a class grid and a floor height map, cached on disk."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paak import grid_cache
from paak.errors import InputError
from paak.io.scenes import SceneMesh, load_scene_mesh
from paak.progress import ReportLoading
from paak.trilinear import interpolate_growing

SDF_CHUNK = 65_536  # points per trilinear lookup pass in Scene.sdf_at
BYTES_PER_CELL = 16  # a grid build's peak per cell, with a margin over the 11-12 measured (docs/architecture.md)
MEMORY_SHARE = 0.8  # of the free memory a build may take


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene mesh with its sdf, class and floor (cell i, j, k centred at origin + cell * (i, j, k))."""

    mesh: SceneMesh
    origin: np.ndarray  # [3] float64, world position of cell (0, 0, 0)
    cell: float
    sdf: np.ndarray  # [X, Y, Z] float32, metres, negative inside solids and below floors
    classes: np.ndarray  # [X, Y, Z] uint8, class of the nearest surface
    floor_height: np.ndarray  # [X, Y] float32, walkable floor top per column, NaN where none
    floor_nearest: np.ndarray  # [2, X, Y] int32, the nearest column with a floor (``paak.grids.nearest_floor``)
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
    """Grids for a scene mesh over its bounding box padded by `padding` metres, cached on disk (``paak.grid_cache``).

    Whether built or read from the cache, the grids are checked against exact queries near the surfaces
    (``paak.grid_check``). A cache file that cannot be read or fails is reported (in ``Scene.grid_warnings`` and the
    progress), removed and rebuilt; grids built here that fail are rebuilt with every sign near a surface its own
    (slower), and a failure after that is reported, not hidden. Another process building the same grids is waited
    for, and its result read."""
    report = progress or (lambda fraction, message: None)
    lo, shape = grid_box(mesh, cell, padding)
    check_grid_size(mesh, shape, cell)
    path = grid_cache.cache_path(mesh, cell, padding, cache_dir)
    said: list[str] = []

    def say(message: str) -> None:
        said.append(message)
        report(0.0, message)

    grids = _checked_cache(mesh, lo, cell, path, shape, say)
    if grids is None:
        with grid_cache.building(path, lambda: report(0.0, "waiting for another process building these grids")) \
                as lock:
            grids = _checked_cache(mesh, lo, cell, path, shape, say)  # the grids of the process waited for
            if grids is None:
                grids = _compute_checked(mesh, lo, cell, shape, report, say)
                grid_cache.write_behind(path, grids, lock)
                report(1.0, "grids built")
                return Scene(mesh, lo, cell, *grids[:3], grids[4], grid_warnings=tuple(said))
    report(1.0, "loaded grids from cache")
    return Scene(mesh, lo, cell, *grids[:3], grids[4], grid_warnings=tuple(said))


def _checked_cache(mesh: SceneMesh, lo: np.ndarray, cell: float, path: Path, shape: tuple[int, int, int],
                   say: Callable[[str], None]) -> grid_cache.Grids | None:
    """The cached grids if they are there, readable and pass their check; a problem is said and the file removed."""
    from paak.grid_check import check_grids  # libigl (0.2 s to import), which a cold build imports anyway

    grids, problem = grid_cache.read_cache(path, shape)
    if problem:
        say(problem)
    if grids is None:
        return None
    check = check_grids(mesh, lo, cell, grids[0], grids[3])
    if check.passed:
        return grids
    say(f"the cached grids {path} failed their check ({check}): removed and rebuilt")
    grid_cache.remove_entry(path)
    return None


def _compute_checked(mesh: SceneMesh, lo: np.ndarray, cell: float, shape: tuple[int, int, int],
                     report: ReportLoading, say: Callable[[str], None]) -> grid_cache.Grids:
    """Build the grids and check them; rebuilt with exact signs if they fail."""
    from paak.grid_check import check_grids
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
    return grids
