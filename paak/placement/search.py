"""The keyframe-weighted placement search of paper sec. 3.4 / 4.2 and design 4.4.

A grid of candidate positions over the scene's floor times 12 yaws, and candidates anchored on furniture,
screened roughly, the best quarter scored in vectorised passes on weight-preserving subsets of frames and
vertices; the 10 best distinct candidates are refined by gradient descent on (x, y, z, theta) with the full
objective; the lowest energy wins.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from paak.errors import InputError
from paak.placement.adam import Adam
from paak.placement.anchors import ContactTarget, support_points
from paak.placement.objective import (
    FieldLookup,
    ObjectiveTerms,
    SceneField,
    energy_and_gradient,
    energy_on_lattice,
    exact_energy,
    lattice_body,
)
from paak.placement.obstacles import obstacle_field
from paak.placement.records import Cancelled, Candidate, Progress, SearchResult, SearchSettings
from paak.scene import Scene

CHUNK_POINTS = 250_000  # points scored per chunk: cache-sized temporaries (2 M ran twice as slowly), quick cancel
FURNITURE_REACH = 1.2  # metres from free floor that a candidate may lie (a bed is 2 m across)
FOOTPRINT_CELL = 0.05  # metres: the body's floor footprint over the clip, for excluded areas, on cells this size


def with_obstacle_field(terms: ObjectiveTerms) -> ObjectiveTerms:
    """The terms with other actors also as a distance field over their frames (when there are any): a lookup
    per sphere of this body instead of a distance per pair of spheres."""
    if not terms.obstacle_radii.size:
        return terms
    field = obstacle_field(terms.obstacles, terms.obstacle_radii)
    return dataclasses.replace(terms, obstacle_field=FieldLookup.of(field))


def subset_terms(terms: ObjectiveTerms, frames: int, vertices: int, contacts: int, bone_stride: int,
                 sphere_stride: int) -> ObjectiveTerms:
    """The terms on ``frames`` frames (``frame_subset``) and a subset of points (``ObjectiveTerms.select``), with
    other actors as a distance field."""
    chosen, afford, collide, actor = frame_subset(terms, frames)
    return with_obstacle_field(terms.select(chosen, afford, collide, actor, vertices, contacts, bone_stride,
                                            sphere_stride))


def systematic_frames(weights: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames chosen at evenly spaced quantiles of the cumulative weight, with the weights they carry.

    The weighted sum over the chosen frames estimates the full weighted sum, so the coarse pass ranks
    candidates by (an estimate of) the same energy the refinement minimises.
    """
    if count >= len(weights):
        return np.arange(len(weights)), np.asarray(weights, np.float64)
    cumulative = np.cumsum(weights)
    quantiles = (np.arange(count) + 0.5) / count * cumulative[-1]
    frames = np.searchsorted(cumulative, quantiles)
    unique, repeats = np.unique(frames, return_counts=True)
    return unique, repeats * cumulative[-1] / count


def frame_subset(terms: ObjectiveTerms, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Frames [F] for a cheaper pass with the affordance, collision and body-to-body weights [F] they carry.

    The frames are drawn systematically from the affordance weight plus the larger collision weight (every
    frame has at least the collision floor, keyframes more), and each term's weight is divided by that mixture
    (importance sampling), so every weighted sum is estimated from one set of ``count`` frames."""
    afford, collide, actor = (w.astype(np.float64)
                              for w in (terms.weights, terms.collision_weights, terms.actor_weights))
    mixture = afford + np.maximum(collide, actor)
    frames, carried = systematic_frames(mixture, count)
    share = carried / mixture[frames]
    return frames, afford[frames] * share, collide[frames] * share, actor[frames] * share


def floor_under_furniture(scene: Scene) -> np.ndarray:
    """Floor heights with columns under furniture (NaN there) filled from the nearest free floor within
    ``FURNITURE_REACH`` (``Scene.floor_nearest``).

    The anchor of a clip that lies on a bed or sits on a sofa is above furniture, not free floor.
    """
    ix, iy = scene.floor_nearest
    offset = (scene.floor_nearest - np.indices(ix.shape, np.int32)).astype(np.float64)
    distance = np.sqrt(np.add.reduce(offset * offset, axis=0))  # whole cells: exact, as scipy's distance transform
    return np.where(distance * scene.cell <= FURNITURE_REACH, scene.floor_height[ix, iy], np.nan)


def candidate_positions(heights: np.ndarray, scene: Scene, step: float, rng: np.random.Generator) -> np.ndarray:
    """[P, 3] positions over the floor (x, y, floor height) on a grid with a seeded phase; ``heights`` is
    ``floor_under_furniture`` of the scene."""
    valid = np.isfinite(heights)
    ix, iy = np.nonzero(valid)
    xy = scene.origin[:2] + np.stack([ix, iy], axis=-1) * scene.cell
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    phase = rng.uniform(0.0, step, size=2)
    gx = np.arange(lo[0] + phase[0], hi[0], step)
    gy = np.arange(lo[1] + phase[1], hi[1], step)
    grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    z = _height_at(heights, scene, grid)
    keep = np.isfinite(z)
    return np.concatenate([grid[keep], z[keep, None]], axis=-1)


def _height_at(heights: np.ndarray, scene: Scene, xy: np.ndarray) -> np.ndarray:
    """Nearest-column value [N] of a per-column map [X, Y] at world xy [N, 2] (NaN off the grid)."""
    cells = np.round((xy - scene.origin[:2]) / scene.cell).astype(int)
    off = ((cells < 0) | (cells >= np.array(heights.shape))).any(axis=1)
    cells = np.clip(cells, 0, np.array(heights.shape) - 1)
    return np.where(off, np.nan, heights[cells[:, 0], cells[:, 1]])


def anchored_candidates(scene: Scene, heights: np.ndarray, targets: list[ContactTarget], yaws: np.ndarray,
                        clip_floor: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Translations [A, 3] and yaws [A] that put each contact target's centroid on the support points of the
    objects that can carry it, at every yaw, with the clip floor on the floor those objects stand on."""
    translations, turns = [], []
    for target in targets:
        points = support_points(scene.mesh, target, lambda xy: _height_at(heights, scene, xy), rng)
        floor = _height_at(heights, scene, points[:, :2])
        points = points[np.isfinite(floor)]
        floor = floor[np.isfinite(floor)]
        yaw = np.tile(yaws, len(points))
        at = np.repeat(points[:, :2], len(yaws), axis=0)
        z = np.repeat(floor, len(yaws)) - clip_floor
        translations.append(np.concatenate([at - _rotate_xy(target.centroid, yaw), z[:, None]], axis=1))
        turns.append(yaw)
    if not translations:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(translations), np.concatenate(turns)


def _distinct(order: np.ndarray, xy: np.ndarray, yaw: np.ndarray, settings: SearchSettings, count: int) -> list[int]:
    """The first ``count`` candidates of ``order`` none of which is a duplicate of an earlier one (closer than
    ``duplicate_distance`` with a yaw within ``duplicate_yaw_deg``): each pick removes its duplicates."""
    xy, yaw = xy[order], yaw[order]
    limit = np.radians(settings.duplicate_yaw_deg)
    alive = np.ones(len(order), bool)
    chosen: list[int] = []
    while len(chosen) < count and alive.any():
        first = int(np.argmax(alive))
        chosen.append(int(order[first]))
        turn = np.abs((yaw - yaw[first] + np.pi) % (2 * np.pi) - np.pi)
        alive &= ~((np.linalg.norm(xy - xy[first], axis=1) < settings.duplicate_distance) & (turn < limit))
    return chosen


def search(
    scene: Scene,
    terms: ObjectiveTerms,
    anchor: np.ndarray,
    clip_floor: float,
    targets: list[ContactTarget] | None = None,
    settings: SearchSettings | None = None,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> SearchResult:
    """Place the body: ``anchor`` (clip xy) lands on grid positions, each contact target's centroid on the
    objects that can carry it, ``clip_floor`` on the floor; the best distinct candidates are refined."""
    settings = settings or SearchSettings()
    started = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    field_ = SceneField(scene)
    report = progress or (lambda _: None)
    cancelled = cancel or (lambda: False)

    if not np.isfinite(scene.floor_height).any():
        raise InputError(scene.mesh.source or None, "the scene has no walkable floor to place a clip on (no "
                         "up-facing surface of class floor or stairs with free space above it)")
    if settings.refine_from is not None:
        translation, yaw = settings.refine_from
        refined = refine(field_, terms, [(np.asarray(translation, np.float64), float(yaw))], settings, report,
                         cancelled, 1)
        return SearchResult(best=refined[0], candidates=refined,
                            timings_s={"search": 0.0, "refine": time.perf_counter() - started})
    heights = floor_under_furniture(scene)
    positions = candidate_positions(heights, scene, settings.grid_step, rng)
    yaws = np.arange(settings.yaws) * 2 * np.pi / settings.yaws
    screen = subset_terms(terms, settings.screen_frames, settings.screen_vertices, settings.screen_contacts,
                          settings.screen_bone_stride, settings.screen_sphere_stride)
    coarse = subset_terms(terms, settings.coarse_frames, settings.coarse_vertices, settings.coarse_contacts,
                          settings.coarse_bone_stride, settings.coarse_sphere_stride)
    grid_yaws = np.tile(yaws, len(positions))
    grid_positions = np.repeat(positions, len(yaws), axis=0)
    grid_translations = np.concatenate([grid_positions[:, :2] - _rotate_xy(anchor, grid_yaws),
                                        grid_positions[:, 2:] - clip_floor], axis=1)
    object_translations, object_yaws = anchored_candidates(scene, heights, targets or [], yaws, clip_floor, rng)
    first_translations = np.concatenate([grid_translations, object_translations])
    first_yaws = np.concatenate([grid_yaws, object_yaws])
    anchored = np.arange(len(first_yaws)) >= len(grid_yaws)
    if settings.region is not None:
        x_min, y_min, x_max, y_max = settings.region
        xy = first_translations[:, :2] + _rotate_xy(anchor, first_yaws)
        inside = (xy[:, 0] >= x_min) & (xy[:, 0] <= x_max) & (xy[:, 1] >= y_min) & (xy[:, 1] <= y_max)
        if not inside.any():
            raise InputError(None, "no place to try in the chosen area: pick a larger piece of furniture or area")
        first_translations, first_yaws, anchored = first_translations[inside], first_yaws[inside], anchored[inside]
    footprint = body_footprint(terms.vertices) if settings.exclude else np.zeros((0, 2))
    if settings.exclude:
        clear = ~enters(footprint, first_translations, first_yaws, settings.exclude)
        if not clear.any():
            raise InputError(None, "every place to try puts the body in an excluded area: exclude less")
        first_translations, first_yaws, anchored = first_translations[clear], first_yaws[clear], anchored[clear]
    # Around each leader, half a grid step and half a yaw step: a seat narrower than the grid step, or a
    # sofa whose front and back leave a 10 cm window, is found here rather than missed between nodes.
    step, turn = settings.grid_step / 2, np.pi / settings.yaws
    offsets = np.stack(np.meshgrid([-step, 0, step], [-step, 0, step], [-turn, 0, turn], indexing="ij"),
                       axis=-1).reshape(-1, 3)
    most_local = (settings.local_leaders + settings.anchored_leaders) * len(offsets)  # the local pass, at most
    # The screen: the best share of the grid candidates and, apart, of the object-anchored ones go on.
    groups = (np.flatnonzero(~anchored), np.flatnonzero(anchored))
    passing = [int(np.ceil(settings.screened_share * len(group))) for group in groups]
    expected = len(first_yaws) + sum(passing) + most_local
    rough = _score(field_, screen, first_translations, first_yaws, report, cancelled, 0, expected, rough=True)
    kept = np.concatenate([group[np.argsort(rough[group], kind="stable")[:count]]
                           for group, count in zip(groups, passing, strict=True)])
    kept = kept[np.argsort(rough[kept], kind="stable")]  # the screen's best first: the best shown starts near its end
    energies = np.full(len(first_yaws), np.inf)  # the candidates the screen dropped are never leaders or seeds
    energies[kept] = _score(field_, coarse, first_translations[kept], first_yaws[kept], report, cancelled,
                            len(first_yaws), expected)
    order = np.argsort(energies, kind="stable")[:len(kept)]
    pelvis_xy = first_translations[:, :2] + _rotate_xy(anchor, first_yaws)
    leaders = _distinct(order, pelvis_xy, first_yaws, settings, settings.local_leaders)
    anchored_order = order[anchored[order]]
    leaders = list(dict.fromkeys(leaders + _distinct(anchored_order, pelvis_xy, first_yaws, settings,
                                                      settings.anchored_leaders)))

    moves = np.pad(offsets[:, :2], ((0, 0), (0, 1)))
    local_translations = (first_translations[leaders][:, None, :] + moves[None]).reshape(-1, 3)
    local_yaws = (first_yaws[leaders][:, None] + offsets[None, :, 2]).reshape(-1)
    # A yaw change turns the anchor too: keep the anchor where the first pass put it.
    local_translations += _anchor_shift(anchor, np.repeat(first_yaws[leaders], len(offsets)), local_yaws)
    total = len(first_yaws) + len(kept) + len(local_yaws)
    coarse_best = int(np.argmin(energies))
    local_energies = _score(field_, coarse, local_translations, local_yaws, report, cancelled,
                            len(first_yaws) + len(kept), total,
                            best_before=Candidate(first_translations[coarse_best], float(first_yaws[coarse_best]),
                                                  float(energies[coarse_best])))
    if settings.exclude:  # a half step may move a leader into an excluded area: never a seed then
        local_energies[enters(footprint, local_translations, local_yaws, settings.exclude)] = np.inf
    all_translations = np.concatenate([first_translations, local_translations])
    all_yaws = np.concatenate([first_yaws, local_yaws])
    all_energies = np.concatenate([energies, local_energies])
    all_anchored = np.concatenate([anchored, np.repeat(anchored[leaders], len(offsets))])
    seeds = _seeds(all_translations[:, :2] + _rotate_xy(anchor, all_yaws), all_yaws, all_energies, all_anchored,
                   settings)
    initial = [(all_translations[i], float(all_yaws[i])) for i in seeds]
    scored = time.perf_counter()
    refined = refine(field_, terms, initial, settings, report, cancelled, total)
    if settings.exclude:
        inside = enters(footprint, np.array([c.translation for c in refined]), np.array([c.yaw for c in refined]),
                        settings.exclude)
        refined = [refined[i] for i in np.argsort(inside, kind="stable")]  # those that slid in last, by energy
    finished = time.perf_counter()
    return SearchResult(
        best=refined[0],
        candidates=refined,
        timings_s={"search": scored - started, "refine": finished - scored},
    )


def _seeds(xy: np.ndarray, yaws: np.ndarray, energies: np.ndarray, anchored: np.ndarray,
           settings: SearchSettings) -> list[int]:
    """The candidates to refine: the best distinct object-anchored ones (up to ``anchored_seeds``), then the
    best distinct of all. An anchored candidate may start worse than a grid one and refine better: a seat
    10 cm off costs more than an open floor before the refinement slides it onto the seat."""
    order = np.argsort(energies, kind="stable")
    order = order[np.isfinite(energies[order])]  # dropped by the screen or sliding into an excluded area
    reserved = _distinct(order[anchored[order]], xy, yaws, settings, settings.anchored_seeds)
    chosen = _distinct(np.concatenate([reserved, order]).astype(np.int64), xy, yaws, settings, settings.seeds)
    return chosen


def body_footprint(vertices: np.ndarray) -> np.ndarray:
    """The centres [P, 2] (clip xy) of the ``FOOTPRINT_CELL`` cells the body's points [T, M, 3] cover over
    the clip."""
    cells = np.unique(np.floor(vertices[..., :2].reshape(-1, 2) / FOOTPRINT_CELL).astype(np.int64), axis=0)
    return (cells + 0.5) * FOOTPRINT_CELL


def enters(footprint: np.ndarray, translations: np.ndarray, yaws: np.ndarray,
           boxes: tuple[tuple[float, float, float, float], ...]) -> np.ndarray:
    """[C] whether the body placed at each candidate (translation [C, 3], yaw [C]) covers part of a box
    (x_min, y_min, x_max, y_max); the boxes grow by half a footprint cell's diagonal, so no cell slips past."""
    grown = np.array(boxes, np.float64) + np.array([-1, -1, 1, 1]) * FOOTPRINT_CELL / np.sqrt(2)
    result = np.zeros(len(yaws), bool)
    chunk = max(1, 2_000_000 // max(len(footprint), 1))
    for start in range(0, len(yaws), chunk):
        c, s = np.cos(yaws[start:start + chunk]), np.sin(yaws[start:start + chunk])
        x = c[:, None] * footprint[:, 0] - s[:, None] * footprint[:, 1] + translations[start:start + chunk, :1]
        y = s[:, None] * footprint[:, 0] + c[:, None] * footprint[:, 1] + translations[start:start + chunk, 1:2]
        for x_min, y_min, x_max, y_max in grown:
            result[start:start + chunk] |= ((x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)).any(axis=1)
    return result


def _rotate_xy(anchor: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """The anchor's xy [N, 2] rotated by each yaw [N]."""
    c, s = np.cos(yaws), np.sin(yaws)
    return np.stack([c * anchor[0] - s * anchor[1], s * anchor[0] + c * anchor[1]], axis=-1)


def _anchor_shift(anchor: np.ndarray, old_yaws: np.ndarray, new_yaws: np.ndarray) -> np.ndarray:
    """Translation change [N, 3] that keeps the rotated anchor in place when the yaw changes."""
    shift = _rotate_xy(anchor, old_yaws) - _rotate_xy(anchor, new_yaws)
    return np.pad(shift, ((0, 0), (0, 1)))


def _score(
    field_: SceneField,
    terms: ObjectiveTerms,
    translations: np.ndarray,
    yaws: np.ndarray,
    report: Callable[[Progress], None],
    cancelled: Callable[[], bool],
    scored_before: int,
    expected_total: int,
    best_before: Candidate | None = None,
    rough: bool = False,
) -> np.ndarray:
    """Energies [C] of candidates (translation [C, 3], yaw [C]) in chunks, nearest-cell lookups, each scored
    with its x and y on the nearest whole number of grid cells from the grid's origin (at most half a cell
    off, as a nearest-cell lookup is), where a lookup is an addition.

    Progress counts continue from ``scored_before`` (the grid pass) towards ``expected_total``; the best reported
    is the best so far of these and ``best_before`` (of an earlier pass of the same terms), none for a ``rough``
    screen, whose energies are not those of the passes after it."""
    origin = field_.origin[:2].astype(np.float64)
    columns = np.round((translations[:, :2] - origin) / field_.cell)
    on_lattice = np.concatenate([origin + columns * field_.cell, translations[:, 2:]], axis=1)
    distinct_yaws, yaw_index = np.unique(yaws, return_inverse=True)
    body = lattice_body(field_, terms, distinct_yaws.astype(np.float32))
    columns, yaw_index = columns.astype(np.int64), yaw_index.reshape(-1)
    energies = np.empty(len(yaws))
    points_per_candidate = terms.vertices.shape[0] * (terms.vertices.shape[1] + terms.sphere_radii.size)
    chunk = max(1, CHUNK_POINTS // points_per_candidate)
    # The first chunk is small, so that the application has a candidate to show soon.
    bounds = [0, *range(max(1, chunk // 8), len(yaws), chunk), len(yaws)]
    best = best_before
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        if cancelled():
            raise Cancelled
        turn = yaws[start:stop].astype(np.float32)
        shift = on_lattice[start:stop].astype(np.float32)
        energies[start:stop] = energy_on_lattice(field_, terms, body, yaw_index[start:stop], columns[start:stop],
                                                 turn, shift)
        chunk_best = start + int(np.argmin(energies[start:stop]))
        if not rough and (best is None or energies[chunk_best] < best.energy):
            best = Candidate(translations[chunk_best].astype(np.float64), float(yaws[chunk_best]),
                             float(energies[chunk_best]))
        report(Progress("score", scored_before + stop, expected_total, -1, 0, best))
    return energies


def refine(
    field_: SceneField,
    terms: ObjectiveTerms,
    initial: list[tuple[np.ndarray, float]],
    settings: SearchSettings,
    report: Callable[[Progress], None],
    cancelled: Callable[[], bool],
    total: int,
) -> list[Candidate]:
    """Gradient descent on (x, y, z, theta) for all seeds at once; exact energies at the end."""
    subset = subset_terms(terms, settings.refine_frames, settings.refine_vertices, settings.refine_contacts, 1, 1)
    translation = np.array([t for t, _ in initial], np.float32)
    yaw = np.array([y for _, y in initial], np.float32)
    moving = np.arange(len(initial))  # the seeds still refined
    optimiser = Adam([translation.copy(), yaw.copy()], lr=settings.learning_rate)
    narrowing = dict(settings.narrowing)
    values = np.zeros(len(initial), np.float32)
    for iteration in range(settings.iterations):
        if cancelled():
            raise Cancelled
        if iteration in narrowing and narrowing[iteration] < len(moving):
            kept = np.argsort(values[moving], kind="stable")[:narrowing[iteration]]
            moving = moving[kept]
            optimiser.select(kept)
        shift, turn = optimiser.parameters
        moved, by_shift, by_turn = energy_and_gradient(field_, subset, shift, turn)
        optimiser.step([by_shift, by_turn])  # shift and turn are updated in place
        translation[moving], yaw[moving] = shift, turn
        values[moving] = moved
        if iteration % 5 == 0 or iteration == settings.iterations - 1:
            leader = int(moving[np.argmin(values[moving])])
            best = Candidate(translation[leader].astype(np.float64), float(yaw[leader]), float(values[leader]))
            report(Progress("refine", total, total, leader, iteration, best, settings.iterations))
    final = exact_energy(field_, terms, translation, yaw)
    candidates = [
        Candidate(translation[i].astype(np.float64), float(yaw[i]) % (2 * np.pi), float(final[i]))
        for i in range(len(initial))
    ]
    return sorted(candidates, key=lambda candidate: candidate.energy)
