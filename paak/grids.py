"""The scene grids: signed distance with a sign right for non-watertight assets, classes, walkable floor.

Kept apart from ``paak.scene`` so that Open3D and libigl are imported only when grids are built, not
when they come from the cache (a saving of about 2 s on every command and at the application's start).

Built coarse to fine on a pyramid of grids (each level's cells twice the size of the next): exact
queries follow the surfaces, not the volume, so empty space costs little (docs/architecture.md, Scene).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.grid_distance import ExactDistance, GridLevel, PlanarTriangles, Triangles, raycasting_scene, triangle_groups
from paak.io.scene_mesh import SceneMesh
from paak.open3d_import import import_open3d
from paak.parallel import chunks, map_on_threads
from paak.progress import ReportLoading
from paak.winding import WindingObjects

import_open3d()  # without its machine-learning package and Plotly viewer (paak.open3d_import)
import open3d as o3d  # noqa: E402 (after import_open3d)

SLAB_CELLS = 1_000_000  # cells of a level searched for band nodes at a time: index arrays stay small
EXACT_BAND_CELLS = 4.0  # fine cells this many cells or less from a surface have their exact distance
COARSE_LEVELS = 2  # the coarsest grid's cells are 2**COARSE_LEVELS fine cells: exact distance everywhere
SIGN_BAND_CELLS = 1.75  # beyond this many cells (> sqrt 3) no surface lies between a cell and its parent node
CLEAR_MARGIN = 1e-5  # metres: a segment this much shorter than an end's distance to the surface needs no ray
# metres: a node this near a surface has no sign to give (its winding number is about a half, and a ray to it may
# or may not hit the surface it lies on, by rounding): far above float32 rounding of room coordinates (1e-6 m)
SURFACE_TOLERANCE = 1e-4
# |winding number| this near a half: the node lies on a surface or in the opening of an open shell (a box without its
# bottom, its rim on a node), and gives no sign to its neighbours either
DOUBTFUL_WINDING = 0.05
FARTHER_MARGIN = 1e-3  # metres: a group's bound must beat the nearest so far by this to skip its query (Open3D: 8e-5 m)
UP_NORMAL_Z = 0.5  # a floor triangle faces up when its unit normal has z above this (60 degrees)
FLOOR_SKIN = 0.04  # metres below a floor top where cells keep their exact distance and class (feet sink that far)
FLOOR_CLEARANCE = 0.1  # metres above a floor surface that must be free for it to count as walkable
FOOT_WIDTH = 0.1  # metres: a floor narrower than this in either direction is no place to stand
LEVEL_STEP = 0.02  # metres: neighbouring floor within this height of a cell's is the same floor
STOREY = 3.0  # metres: without stairs, a floor this far above the lowest is no floor to stand on
STAIRS = [CLASS_INDEX["stairs"]]
COARSEST_REACH = 2.0  # metres: the coarsest level's planar tables reach this far, Open3D answers beyond (demo: 0.2 %)


def _slabs(shape: tuple[int, ...]) -> list[slice]:
    """Consecutive row ranges along the first axis of about SLAB_CELLS cells, each starting on an even row."""
    per_row = int(np.prod(shape[1:]))
    rows = max(2, SLAB_CELLS // per_row // 2 * 2)
    return [slice(start, min(start + rows, shape[0])) for start in range(0, shape[0], rows)]


def _band(slab: np.ndarray, limit: float, deep: np.ndarray | None) -> np.ndarray:
    """The flat indices in a slab (starting on an even row) of the cells below ``limit``, without the nodes of the
    level above (even in all three axes: exact and signed there already) and the cells that ``deep`` marks."""
    chosen = slab < np.float64(limit)  # compared in float64: a limit rounded to float32 could move the band
    chosen[::2, ::2, ::2] = False
    if deep is not None:
        chosen &= ~deep
    return np.flatnonzero(chosen)



def compute_grids(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, int, int],
                  report: ReportLoading, exact_signs: bool = False
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sdf, classes, floor_height, floor_top, floor_nearest) of a mesh on a grid; see docs/architecture.md, section
    Scene, and ``nearest_floor``.

    ``exact_signs``: every node near a surface gets its own winding number instead of a sign copied from the
    level above (slower: the path taken when the grids fail their self-check, ``paak.grid_check``)."""
    start = time.perf_counter()
    raycaster = raycasting_scene(mesh.vertices, mesh.faces)  # for the signs' rays
    pyramid = [GridLevel(np.asarray(origin, np.float64), cell, shape)]
    for _ in range(COARSE_LEVELS):
        pyramid.append(pyramid[-1].coarser())
    floor_top = _floor_top(mesh, origin, cell, shape)
    below_floor = _BelowFloor(floor_top.astype(np.float64), origin[2] + cell * np.arange(shape[2], dtype=np.float32))
    report(0.05, "distances")
    distances, classes = _unsigned_distances(triangle_groups(mesh), pyramid, below_floor, report)
    report(0.6, "inside/outside by winding number")
    inside = _inside_objects(mesh, raycaster, pyramid, distances, below_floor, exact_signs)
    sdf = distances[0]
    del distances
    _negate_inside(sdf, inside)
    del inside
    report(0.9, "floor")
    below_floor.apply(sdf)
    floor = _walkable(sdf, standable(floor_top, cell, bool(np.isin(mesh.face_class, STAIRS).any())), origin, cell)
    report(0.99, f"grids computed in {time.perf_counter() - start:.1f} s")
    return sdf, classes, floor, floor_top, nearest_floor(floor)


def nearest_floor(floor_height: np.ndarray) -> np.ndarray:
    """[2, X, Y] int32: per column the indices of the nearest column with a walkable floor (its own when it has
    one), by scipy's exact Euclidean feature transform: what the search fills the columns under furniture from
    (``paak.placement.search.floor_under_furniture``). Built and cached with the grids, as importing scipy.ndimage
    costs a placement 0.2-0.3 s."""
    from scipy import ndimage

    return ndimage.distance_transform_edt(~np.isfinite(floor_height), return_distances=False, return_indices=True)


def _negate_inside(sdf: np.ndarray, inside: np.ndarray) -> None:
    """sdf = -sdf where ``inside``, in place, slab by slab on the threads."""
    map_on_threads(lambda rows: np.negative(sdf[rows], out=sdf[rows], where=inside[rows]), _slabs(sdf.shape))



def _unsigned_distances(groups: list[Triangles | PlanarTriangles], pyramid: list[GridLevel], below_floor: _BelowFloor,
                        report: ReportLoading) -> tuple[list[np.ndarray], np.ndarray]:
    """Distance to the nearest triangle on every level (fine first), and that triangle's class on the fine grid.

    Each group of triangles has its own distance field, exact (Open3D's queries, or a planar group's tables) on
    the coarsest level; each finer level is the coarser one upsampled trilinearly, then exact again on the cells
    whose estimate is below that level's band. The distance is 1-Lipschitz, so an estimate is off by at most
    sqrt(3) of the finer level's cells where the eight coarse nodes around it are exact: each band widens the
    finer one's by that much, and every fine cell within EXACT_BAND_CELLS of a group's triangles has its exact
    distance to them. The distance to the scene is the least of the groups'; it is exact where it is within the band
    (the nearest group's is, and the others' are exact or estimates beyond the band), elsewhere an
    interpolation (only its sign and rough size matter). The exact queries grow with the surface area, not
    with the volume, and each is over one group's triangles where only that group is near. Fine cells more
    than FLOOR_SKIN below a floor top are left out (0 there: the depth rule sets their sdf).
    """
    band = EXACT_BAND_CELLS * pyramid[0].cell
    bands = [band]
    for grid in pyramid[:-1]:
        band += np.sqrt(3.0) * grid.cell
        bands.append(band)
    coarsest = pyramid[-1]
    everywhere = np.arange(np.prod(coarsest.shape))
    exact_fields, classes_of = zip(*(group.exact(coarsest, COARSEST_REACH)(everywhere) for group in groups),
                                   strict=True)
    fields = [field.reshape(coarsest.shape) for field in exact_fields]
    nearest = np.argmin(np.stack(fields), axis=0)
    distances = [np.choose(nearest, fields)]
    classes = np.choose(nearest, [c.reshape(coarsest.shape) for c in classes_of])
    del nearest, exact_fields, classes_of
    for level in reversed(range(len(pyramid) - 1)):
        grid = pyramid[level]
        report(0.05 + 0.5 * (len(pyramid) - 1 - level) / len(pyramid), f"distances at {100 * grid.cell:.0f} cm")
        udf = np.empty(grid.shape, np.float32)  # upsampled from the level above slab by slab, on the threads
        classes = _repeat2(classes, grid.shape)
        # A limit of the band plus sqrt(k) cells for a node odd in k axes would be enough for the band, with 10 %
        # fewer queries, but it moved answers 8-11 cm from a surface and with them a placement of the quality
        # benchmark.
        exact = [group.exact(grid, bands[level + 1]) for group in groups]
        refined = _refine_level(grid, exact, distances[-1], fields, udf, classes, bands[level + 1],
                                None if level else below_floor, bool(level))
        distances.append(udf)
        fields = refined
    return distances[::-1], classes


def _refine_level(grid: GridLevel, exact: list[ExactDistance], coarse: np.ndarray, fields: list[np.ndarray],
                  udf: np.ndarray, classes: np.ndarray, limit: float, below_floor: _BelowFloor | None,
                  keep_fields: bool) -> list[np.ndarray]:
    """One level of ``_unsigned_distances``, in place on its ``udf`` (the level above's distances ``coarse``
    upsampled) and ``classes`` (upsampled from the level above): the band cells' distance is the least of the
    groups' (each upsampled from its coarser ``fields``, exact where below ``limit``) and its class; the
    groups' fields on this level if ``keep_fields`` (to estimate the next one). Cells deep below a floor top
    (``below_floor``) are left out, at 0.

    An asked cell's distance to a group is at least its estimate less sqrt(3) cells: either it is under the band,
    and the coarse nodes around it are exact (1-Lipschitz), or it is at least the band, which is more. On the fine
    level, whose fields are not kept, a group is not asked where an earlier group's distance is less than that
    (the least and its class are the same)."""
    refined = [np.empty(grid.shape, np.float32) for _ in fields] if keep_fields else []
    per_row = grid.shape[1] * grid.shape[2]

    def refine(rows: slice) -> None:
        slab_shape = (rows.stop - rows.start, *grid.shape[1:])
        coarse_rows = slice(rows.start // 2, rows.stop // 2 + 1)
        udf[rows] = _upsample2(coarse[coarse_rows], slab_shape)
        deep = None if below_floor is None else below_floor.deep(rows)
        near = _band(udf[rows], limit, deep)
        if deep is not None:
            udf[rows][deep] = 0.0
        slab_udf, slab_classes = udf[rows].reshape(-1), classes[rows].reshape(-1)
        least = np.full(len(near), np.inf, np.float32)
        coarse_class = slab_classes[near]
        least_class = coarse_class.copy()
        for g, coarse_field in enumerate(fields):
            field = _upsample2(coarse_field[coarse_rows], slab_shape).reshape(-1)
            estimate = field[near]
            asked = np.flatnonzero(estimate < np.float64(limit))
            if not refined:  # the fine level: where this group is certainly farther than one before, it cannot win
                asked = asked[~(least[asked] < estimate[asked] - (np.sqrt(3.0) * grid.cell + FARTHER_MARGIN))]
            estimate[asked], exact_class = exact[g](near[asked] + rows.start * per_row)
            if refined:
                field[near[asked]] = estimate[asked]
                refined[g][rows] = field.reshape(slab_shape)
            group_class = coarse_class.copy()
            group_class[asked] = exact_class
            nearer = estimate < least
            least[nearer], least_class[nearer] = estimate[nearer], group_class[nearer]
        slab_udf[near], slab_classes[near] = least, least_class

    map_on_threads(refine, _slabs(grid.shape))  # each slab writes rows of its own
    return refined


def _repeat2(coarse: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Nearest upsampling by 2: fine cell (i, j, k) takes coarse node (i // 2, j // 2, k // 2), no temporaries,
    slab by slab on the threads."""
    fine = np.empty(shape, coarse.dtype)

    def fill(rows: slice) -> None:
        for offset in np.ndindex(2, 2, 2):
            target = fine[rows][tuple(slice(o, None, 2) for o in offset)]
            start = rows.start // 2  # slabs start on even rows
            target[...] = coarse[start:start + target.shape[0], :target.shape[1], :target.shape[2]]

    map_on_threads(fill, _slabs(shape))
    return fine


def _upsample2(coarse: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Trilinear upsampling by 2 where fine index 2j is coarse node j, cropped to shape.

    Not a lookup at arbitrary points (``paak.trilinear``): at half-cell points trilinear interpolation
    separates into one averaging pass per axis over slices, ten times faster than
    ``scipy.ndimage.zoom(order=1)``, which it equals to 6e-8."""
    out = coarse
    for axis, n in enumerate(shape):

        def along(part: slice, axis: int = axis) -> tuple[slice, ...]:
            return tuple(part if a == axis else slice(None) for a in range(3))

        fine = np.empty(out.shape[:axis] + (n,) + out.shape[axis + 1:], np.float32)
        fine[along(slice(0, n, 2))] = out[along(slice(0, (n + 1) // 2))]
        odd = fine[along(slice(1, n, 2))]
        np.add(out[along(slice(0, n // 2))], out[along(slice(1, n // 2 + 1))], out=odd)
        odd *= 0.5
        out = fine
    return out


def _inside_objects(mesh: SceneMesh, raycaster: o3d.t.geometry.RaycastingScene, pyramid: list[GridLevel],
                    distances: list[np.ndarray], below_floor: _BelowFloor, exact_signs: bool) -> np.ndarray:
    """Fine cells inside any object: |generalized winding number| > 0.5 of that object's own triangles.

    The winding number is evaluated on every node of the coarsest level. A node of a finer level lies
    among up to eight nodes of the level above (one per odd index: the node before or after it); it takes
    the sign of the first of them with no triangle in between (tested by a ray, and only needed within
    sqrt(3) cells of a surface: farther, nothing lies between), and only a node walled off from all of them
    gets its own winding number. A node whose own winding number is within DOUBTFUL_WINDING of a half gives no
    sign (it is doubtful: the opening of an open shell); a node that keeps the repeated sign of the node before it
    keeps its doubt too, a node that copied a sign from a sure node is sure. Fine cells more than FLOOR_SKIN below
    a floor top are left out (the depth rule sets their sdf).
    """
    objects = WindingObjects(mesh)
    coarsest = pyramid[-1]
    winding = objects.winding(coarsest.centres(np.arange(np.prod(coarsest.shape)))).reshape(coarsest.shape)
    inside, doubtful = winding > 0.5, np.abs(winding - 0.5) < DOUBTFUL_WINDING
    del winding
    for level in reversed(range(len(pyramid) - 1)):
        grid, udf = pyramid[level], distances[level]
        above, above_doubtful = inside, doubtful
        inside, doubtful = _repeat2(above, grid.shape), _repeat2(above_doubtful, grid.shape)
        _copy_level_signs(raycaster, grid, udf, (above, above_doubtful), (inside, doubtful), objects,
                          None if level else below_floor, exact_signs)
    return inside


Signs = tuple[np.ndarray, np.ndarray]  # a level's (inside, doubtful) [X, Y, Z] bool, see _inside_objects


def _copy_level_signs(raycaster: o3d.t.geometry.RaycastingScene, grid: GridLevel, udf: np.ndarray, above: Signs,
                      signs: Signs, objects: WindingObjects, below_floor: _BelowFloor | None,
                      exact_signs: bool) -> None:
    """The signs of a level's nodes near a surface (``_copy_parity_signs``, ``signs``: ``above`` repeated), slab by
    slab on the threads; the nodes walled off from every node above get their own winding number, all at once
    (libigl holds the GIL and runs on one core for fewer than about 2,000 points). With ``exact_signs`` every node
    near a surface is taken as walled off."""

    def copy_signs(rows: slice) -> np.ndarray:
        deep = None if below_floor is None else below_floor.deep(rows)
        return np.concatenate([_copy_parity_signs(raycaster, grid, rows, parity, udf, above, signs, deep,
                                                  not exact_signs)
                               for parity in np.ndindex(2, 2, 2) if any(parity)])

    walled = np.concatenate(map_on_threads(copy_signs, _slabs(grid.shape)))  # each slab writes rows of its own
    winding = objects.winding(grid.centres(walled))
    signs[0].reshape(-1)[walled] = winding > 0.5
    signs[1].reshape(-1)[walled] = np.abs(winding - 0.5) < DOUBTFUL_WINDING


def _copy_parity_signs(raycaster: o3d.t.geometry.RaycastingScene, grid: GridLevel, rows: slice, parity: tuple[int, ...],
                       udf: np.ndarray, above: Signs, signs: Signs, deep: np.ndarray | None,
                       copy: bool = True) -> np.ndarray:
    """The signs of the nodes near a surface in slab ``rows`` (starting on an even row, ``deep`` [rows, Y, Z] left
    out) whose index has ``parity`` (odd along some axis): each from its first clear node ``above`` (one step
    before or after along each odd axis) that is not doubtful. Returns the flat indices of the nodes walled off
    from all of them (with ``copy`` False: of all the nodes near a surface, none copied).

    A segment shorter than the distance to the surface (``udf``, exact there) at either end lies in a ball free of
    triangles: clear without a ray (the margin keeps float rounding on the ray's side). A node farther from the
    surface than its segments are long is clear to the node before it in each odd axis, whose sign ``inside``
    holds already (``_repeat2``): it needs nothing, unless that node is doubtful."""
    odd = np.array(parity, bool)
    length = grid.cell * np.sqrt(odd.sum())
    of_parity = tuple(slice(p, None, 2) for p in parity)
    slab = udf[rows][of_parity]
    chosen = (slab < np.float64(SIGN_BAND_CELLS * grid.cell)) & (slab <= length + CLEAR_MARGIN)
    # Far from every surface too, a node whose node before is doubtful (in an open shell's opening) must not keep its
    # sign: an open shell's winding number changes away from its triangles.
    chosen |= signs[1][rows][of_parity]
    if deep is not None:
        chosen &= ~deep[of_parity]
    half = np.nonzero(chosen)  # the index halved, in the slab
    index = np.stack([2 * h + p for h, p in zip(half, parity, strict=True)]) + np.array([[rows.start], [0], [0]])
    above_inside, above_doubtful = (a.reshape(-1) for a in above)
    inside, doubtful = (a.reshape(-1) for a in signs)
    above_strides = _strides(above[0].shape)
    near, coarse, here = _strides(grid.shape) @ index, above_strides @ (index >> 1), slab[half]
    if not copy:
        return near
    for side in np.ndindex(2, 2, 2):
        after = np.array(side, bool)  # along each axis, True: the node after, False: the node before
        if np.any(after & ~odd):  # the node after along an even axis is the node before
            continue
        step = np.where(after, 1, -1) * odd
        outside = np.any(index[after] == np.array(grid.shape)[after, None] - 1, axis=0)  # after the grid's last node
        end = np.where(outside, near, near + _strides(grid.shape) @ step)
        source = np.where(outside, 0.0, udf.reshape(-1)[end])  # the node above's distance to the surface
        above_node = np.where(outside, coarse, coarse + above_strides @ after)
        # A node above on a surface (a floor's top on a node: round heights and thicknesses) must not give its sign:
        # whichever it has, the ray to it may end on that surface and be taken as clear (issue 24). Nor must one in
        # the opening of an open shell, whose winding number is a half there.
        gives = (source > SURFACE_TOLERANCE) & ~above_doubtful[above_node]
        clear = gives & (np.maximum(here, source) > length + CLEAR_MARGIN)
        unsure = np.flatnonzero(~clear & gives)
        clear[unsure] = _rays_clear(raycaster, grid, near[unsure], step, length)
        if any(side):  # the nodes before: inside holds their signs already
            inside[near[clear]] = above_inside[above_node[clear]]
            doubtful[near[clear]] = False
        near, coarse, here, index = near[~clear], coarse[~clear], here[~clear], index[:, ~clear]
    return near


def _strides(shape: tuple[int, ...]) -> np.ndarray:
    """[3] int64: the steps in a C-order flat index of one node along each axis."""
    return np.array([shape[1] * shape[2], shape[2], 1], np.int64)


def _rays_clear(raycaster: o3d.t.geometry.RaycastingScene, grid: GridLevel, near: np.ndarray, step: np.ndarray,
                length: float) -> np.ndarray:
    """[N] bool: no triangle within ``length`` of the nodes ``near`` (flat) along ``step`` [3] (cells)."""
    direction = step[None].astype(np.float32)
    direction /= np.linalg.norm(direction, axis=1)[:, None]

    def cast(part: slice) -> np.ndarray:
        chosen = near[part]
        rays = np.empty((len(chosen), 6), np.float32)
        rays[:, :3], rays[:, 3:] = grid.centres(chosen), direction
        return raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy() > length + SURFACE_TOLERANCE

    return np.concatenate([np.zeros(0, bool), *map_on_threads(cast, chunks(len(near)))])


def _floor_top(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, int, int]) -> np.ndarray:
    """Height [X, Y] of the highest up-facing floor-class surface over each column centre (NaN: none)."""
    floor_ids = [CLASS_INDEX[name] for name in FLOOR_CLASSES]
    v = mesh.vertices.astype(np.float64)
    tri = v[mesh.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1)
    up = np.isin(mesh.face_class, floor_ids) & (normals[:, 2] > UP_NORMAL_Z * np.maximum(length, 1e-30))
    top = np.full(shape[:2], np.nan, np.float32)
    if not up.any():
        return top
    raycaster = raycasting_scene(mesh.vertices, mesh.faces[up])
    start_z = origin[2] + cell * shape[2]
    ix, iy = np.indices(shape[:2]).reshape(2, -1)
    rays = np.zeros((len(ix), 6), np.float32)
    rays[:, 0] = origin[0] + cell * ix
    rays[:, 1] = origin[1] + cell * iy
    rays[:, 2] = start_z
    rays[:, 5] = -1.0
    hit = raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    top[ix, iy] = np.where(np.isfinite(hit), start_z - hit, np.nan)
    return top


@dataclass(frozen=True)
class _BelowFloor:
    """The fine cells below a floor top: inside, their sdf minus the depth (the distance there is never more,
    since the floor top right above the cell is a point of the mesh)."""

    top: np.ndarray  # [X, Y] float64, NaN where there is no floor: comparisons with it are False
    heights: np.ndarray  # [Z] float64, the fine cells' z

    def deep(self, rows: slice) -> np.ndarray:
        """[rows, Y, Z] bool: the cells of these rows more than FLOOR_SKIN below a floor top."""
        return self.top[rows, :, None] > self.heights + FLOOR_SKIN

    def apply(self, sdf: np.ndarray) -> None:
        """sdf = -depth below the floor tops, in place, a layer at a time."""
        if not np.isfinite(self.top).any():
            return
        layers = int(np.searchsorted(self.heights, np.nanmax(self.top)))  # the layers with a cell below a top

        def apply_layer(k: int) -> None:
            depth = self.top - self.heights[k]
            below = depth > 0
            sdf[:, :, k][below] = -depth[below]

        map_on_threads(apply_layer, range(layers))


def standable(floor_top: np.ndarray, cell: float, stairs: bool = False) -> np.ndarray:
    """The floor top [X, Y] where a person could stand (else NaN): where the floor runs on, level, for FOOT_WIDTH
    in both directions (not a wall's top nor a strip narrower than a foot, issue 25), and, in a scene without
    stairs, not more than STOREY above the lowest floor (a surface up there that names or shapes call floor is
    nobody's floor)."""
    reach = max(1, int(np.ceil(FOOT_WIDTH / 2 / cell - 1e-9)))
    top = floor_top.astype(np.float64)
    padded = np.pad(top, reach, constant_values=np.nan)
    level = np.isfinite(top)
    for dx in range(-reach, reach + 1):
        for dy in range(-reach, reach + 1):
            near = padded[reach + dx:reach + dx + top.shape[0], reach + dy:reach + dy + top.shape[1]]
            level &= np.abs(near - top) <= LEVEL_STEP  # NaN (no floor) compares False
    if not stairs and level.any():
        level &= top <= np.nanmin(np.where(level, top, np.nan)) + STOREY
    return np.where(level, floor_top, np.nan).astype(np.float32)


def _walkable(sdf: np.ndarray, floor_top: np.ndarray, origin: np.ndarray, cell: float) -> np.ndarray:
    """Floor top where the first cell at least FLOOR_CLEARANCE above it is free space, else NaN."""
    top = np.nan_to_num(floor_top, nan=origin[2])
    k = np.ceil((top + FLOOR_CLEARANCE - origin[2]) / cell).astype(np.int64)
    k = np.clip(k, 0, sdf.shape[2] - 1)
    ix, iy = np.indices(floor_top.shape)
    free = sdf[ix, iy, k] > 0
    return np.where(free & np.isfinite(floor_top), floor_top, np.nan).astype(np.float32)
