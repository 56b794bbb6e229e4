"""The placement objective E(tau, theta) of paper sec. 3.4 and design 4.4, in numpy (float32), with its gradient.

The refinement moves a few degrees of freedom per seed (translation and yaw), so the gradient is worked out in
closed form from the grids' trilinear gradients (``energy_and_gradient``) rather than by autograd: a placement
never imports torch (issue 27: its import alone took 3.4 s of a 10-12 s ``paak place``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from paak.placement.obstacles import SPHERE_SPACING, TOUCH_GAP, BodySpheres, ObstacleField
from paak.scene import Scene
from paak.trilinear import blend, corners, inside_grid

# Per-point costs in metres: a contact 1 cm off its surface costs 0.1, 3 cm 0.83, saturating towards
# W_CONTACT * CONTACT_SCALE**2 = 10 far away (Geman-McClure), so an estimated contact the scene cannot
# satisfy does not outweigh everything else; any vertex 3 cm inside a solid costs 1.2 (penetration is
# what looks worst); a contact on a class it does not expect up to 0.5 * -log(LOG_FLOOR) = 3.5.
W_CONTACT = 1000.0
CONTACT_SCALE = 0.1
W_PEN = 40.0
W_SEM = 0.5
LOG_FLOOR = 1e-3  # probability given to a class the contact does not expect: -log is the worst cost
# A scene surface inside a bone's capsule (a board through a shin, an armrest through a thigh) costs
# W_BONE per metre of intrusion at each bone point, 2.5 cm apart: a 2 cm board through a shin (capsule
# radius 2.6 cm) costs about 40 per bone and frame, as much as a hundred vertices 1 cm deep, so a bone
# through furniture is all but ruled out (a weaker 100 let a thigh through an armrest beat a deep armchair).
W_BONE = 1000.0
# Every frame counts for collisions: penetration and pass-through are weighted by max(k_t, COLLISION_FLOOR)
# with k normalised to mean 1, so a frame of low keyframe weight (walking away after standing up, the run-up
# of a jump) collides as expensively as an average frame, and a keyframe more so.
COLLISION_FLOOR = 1.0
# Intrusion d costs d + d^2 / DEEP_INTRUSION: a graze (a heel on a mattress) stays cheap, a hand 4 cm into a
# table edge costs three times its depth; a few deep points are what a designer sees.
DEEP_INTRUSION = 0.02
# Another actor's body costs like the scene's furniture does to bones: bodies never pass through each other.
W_ACTOR = W_BONE
# Bodies keep this far apart (metres), twice the gap at which the inter-actor metric calls two bodies touching,
# so a placement the objective is content with never reads as touching.
ACTOR_CLEARANCE = 2 * TOUCH_GAP


@dataclass(frozen=True)
class ObjectiveTerms:
    """Body data the objective needs, per frame and point, as float32 arrays.

    The points are the downsampled body vertices followed by points along the bones (``clearance`` > 0:
    their capsule radius). Bone points carry no contact; vertices have zero clearance. Contact data is kept for
    the carriers only, the points with a contact in some frame (a tenth to a quarter of the vertices): the
    affordance terms are zero elsewhere, so they are looked up and summed over the carriers alone."""

    vertices: np.ndarray  # [T, M, 3] clip coordinates: sampled vertices, then bone points
    carriers: np.ndarray  # [K] int64 indices into M of the points with a contact probability above 0 in some frame
    contact: np.ndarray  # [T, K] contact probability of the carriers
    gap: np.ndarray  # [T, K] metres a carrier is expected to lie above its support surface
    class_cost: np.ndarray  # [T, K, C] -log p(class) relative to the most expected class, per carrier
    weights: np.ndarray  # [T] keyframe weights of the affordance terms, mean 1
    collision_weights: np.ndarray  # [T] weights of the collision terms: max(weights, COLLISION_FLOOR)
    actor_weights: np.ndarray  # [T] weights of the body-to-body term: the collision weights, on held poses the floor
    vertex_weights: np.ndarray  # [M] how many points of the full set each one stands for
    clearance: np.ndarray  # [M] metres a scene surface must stay away (bone capsule radius; 0 for vertices)
    collision_scale: np.ndarray  # [M] cost per metre of intrusion: W_PEN for vertices, W_BONE for bone points
    spheres: np.ndarray  # [T, S, 3] clip coordinates: spheres covering the body, for other actors
    sphere_radii: np.ndarray  # [S] metres
    obstacles: np.ndarray  # [T, Q, 3] world: other actors' spheres at this actor's frames on the timeline
    obstacle_radii: np.ndarray  # [Q] metres (Q = 0 without other actors)
    obstacle_field: FieldLookup | None = None  # the same obstacles as a grid, for nearest-cell lookups

    def frame_range(self, start: int, stop: int) -> ObjectiveTerms:
        """The terms of frames start..stop-1, every point and weight kept (to evaluate E in pieces)."""
        frames = slice(start, stop)
        return dataclasses.replace(
            self, vertices=self.vertices[frames], contact=self.contact[frames], gap=self.gap[frames],
            class_cost=self.class_cost[frames], weights=self.weights[frames],
            collision_weights=self.collision_weights[frames], actor_weights=self.actor_weights[frames],
            spheres=self.spheres[frames],
            obstacles=self.obstacles[frames], obstacle_field=None)

    @property
    def is_bone(self) -> np.ndarray:
        """[M] which points lie on bones."""
        return self.clearance > 0

    def select(self, frames: np.ndarray, frame_weights: np.ndarray, collision_weights: np.ndarray,
               actor_weights: np.ndarray, spread: int, contacts: int, bone_stride: int = 1,
               sphere_stride: int = 1) -> ObjectiveTerms:
        """A subset of frames (carrying the given affordance, collision and body-to-body weights) and of points:
        the first ``contacts`` vertices in contact in one of those frames, the first ``spread`` of the other
        vertices (the sample is in farthest-point order, so any prefix covers its region) and every
        ``bone_stride``-th bone point (and every ``sphere_stride``-th body sphere, each a little larger to keep
        covering the body), weighted to stand for all of them."""
        f = np.asarray(frames)
        bone = self.is_bone
        in_contact = np.zeros(len(bone), bool)
        in_contact[self.carriers] = self.contact[f].max(axis=0) > 0.05
        vertex_weights = np.ones(len(self.vertex_weights), np.float32)
        kept = []
        for group, limit in ((np.flatnonzero(in_contact), contacts), (np.flatnonzero(~in_contact & ~bone), spread)):
            chosen = group[:limit]
            if len(chosen):
                vertex_weights[chosen] = len(group) / len(chosen)
            kept.append(chosen)
        bones = np.flatnonzero(bone)[::bone_stride]
        vertex_weights[bones] = float(bone_stride)
        kept.append(bones)
        v = np.sort(np.concatenate(kept))
        carrier_column = np.full(len(bone), -1, np.int64)  # where each point is among the carriers
        carrier_column[self.carriers] = np.arange(len(self.carriers))
        contact = self.contact[f]
        columns = carrier_column[v]
        carries = (columns >= 0) & (contact[:, np.maximum(columns, 0)] > 0).any(axis=0)
        columns = columns[carries]
        return ObjectiveTerms(
            vertices=self.vertices[f][:, v],
            carriers=np.flatnonzero(carries),
            contact=contact[:, columns],
            gap=self.gap[f][:, columns],
            class_cost=self.class_cost[f][:, columns],
            weights=np.asarray(frame_weights, np.float32),
            collision_weights=np.asarray(collision_weights, np.float32),
            actor_weights=np.asarray(actor_weights, np.float32),
            vertex_weights=vertex_weights[v],
            clearance=self.clearance[v],
            collision_scale=self.collision_scale[v],
            spheres=self.spheres[f][:, ::sphere_stride],
            sphere_radii=self.sphere_radii[::sphere_stride] + (sphere_stride - 1) * SPHERE_SPACING / 2,
            obstacles=self.obstacles[f],
            obstacle_radii=self.obstacle_radii,
        )


def make_terms(
    vertices: np.ndarray,
    contact: np.ndarray,
    gap: np.ndarray,
    class_probs: np.ndarray,
    weights: np.ndarray,
    bone_points: np.ndarray | None = None,
    bone_clearance: np.ndarray | None = None,
    spheres: BodySpheres | None = None,
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
    held_frames: int = 0,
) -> ObjectiveTerms:
    """Objective inputs from the sampled body [T, M, 3], contact [T, M] and its expected gap [T, M], classes
    [T, M, C], weights [T - held_frames], and optionally points along the bones [T, P, 3] with their capsule
    radii [P], the body's spheres and other actors' spheres at the body's frames on the scene timeline (centres
    [T, Q, 3], radii [Q]).

    The last ``held_frames`` frames are poses the body holds before its clip starts or after it ends while
    another actor moves (``paak.placement.obstacles.held_poses``): only the body-to-body term counts them."""
    weights = np.asarray(weights, np.float64)  # checked by paak.placement.place: one per frame, sum > 0
    peak = class_probs.max(axis=-1, keepdims=True)
    relative = np.where(peak > 0, class_probs / np.maximum(peak, 1e-12), 1.0)
    class_cost = -np.log(np.maximum(relative, LOG_FLOOR)).astype(np.float32)
    frames, count = contact.shape
    carriers = np.flatnonzero((contact > 0).any(axis=0))  # bone points, appended below, carry none
    clearance = np.zeros(count, np.float32)
    scale = np.full(count, W_PEN, np.float32)
    if bone_points is not None:
        vertices = np.concatenate([vertices, bone_points], axis=1)
        clearance = np.concatenate([clearance, np.asarray(bone_clearance, np.float32)])
        scale = np.concatenate([scale, np.full(bone_points.shape[1], W_BONE, np.float32)])
    normalised = weights / weights.mean()
    collision_weights = np.maximum(normalised, COLLISION_FLOOR)
    held = np.zeros(held_frames)
    return ObjectiveTerms(
        vertices=np.asarray(vertices, np.float32),
        carriers=carriers,
        contact=np.asarray(contact[:, carriers], np.float32),
        gap=np.asarray(gap[:, carriers], np.float32),
        class_cost=class_cost[:, carriers],
        weights=np.concatenate([normalised, held]).astype(np.float32),
        collision_weights=np.concatenate([collision_weights, held]).astype(np.float32),
        actor_weights=np.concatenate([collision_weights, held + COLLISION_FLOOR]).astype(np.float32),
        vertex_weights=np.ones(vertices.shape[1], np.float32),
        clearance=clearance,
        collision_scale=scale,
        spheres=spheres.centres if spheres is not None else np.zeros((frames, 0, 3), np.float32),
        sphere_radii=spheres.radii if spheres is not None else np.zeros(0, np.float32),
        obstacles=obstacles[0] if obstacles is not None else np.zeros((frames, 0, 3), np.float32),
        obstacle_radii=obstacles[1] if obstacles is not None else np.zeros(0, np.float32),
    )


def _cost_rows(class_cost: np.ndarray) -> np.ndarray:
    """[T, K] where each carrier's costs start in ``class_cost`` [T, K, C] flattened: row + class is its cost."""
    frames, carriers, classes = class_cost.shape
    return (np.arange(frames)[:, None] * carriers + np.arange(carriers)) * classes


class SceneField:
    """The scene's signed-distance and class grids, flat, with trilinear lookups and their gradients (the
    scoring pass's nearest-cell lookups are ``energy_on_lattice``'s)."""

    def __init__(self, scene: Scene) -> None:
        self.origin = np.asarray(scene.origin, np.float32)
        self.cell = float(scene.cell)
        self.shape = np.asarray(scene.sdf.shape)
        self.sdf = np.asarray(scene.sdf, np.float32).reshape(-1)
        self.classes = np.asarray(scene.classes).reshape(-1)  # uint8
        nx, ny, nz = scene.sdf.shape
        self.strides = np.array([ny * nz, nz, 1])
        self.far = np.float32(max(scene.sdf.max(), -scene.sdf.min()))  # the largest |sdf| without a grid-sized copy
        self.grid_shape = scene.shape
        self.upper = self.shape.astype(np.float32) - 1.0

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Trilinear sdf [...] at points [..., 3] (the largest |sdf| outside the grid)."""
        return self._trilinear(points, self.sdf.__getitem__, beyond=self.far)[0]

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``distance`` and its gradient [..., 3] by the points."""
        values, gradient = self._trilinear(points, self.sdf.__getitem__, beyond=self.far, gradient=True)
        assert gradient is not None
        return values, gradient

    def semantic(self, points: np.ndarray, class_cost: np.ndarray) -> np.ndarray:
        """Trilinear semantic cost [..., T, K] at points [..., T, K, 3] from each point's cost of each class
        (``class_cost`` [T, K, C]) at the corner classes."""
        return self._trilinear(points, self._corner_costs(class_cost))[0]

    def semantic_and_gradient(self, points: np.ndarray, class_cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``semantic`` and its gradient [..., T, K, 3] by the points."""
        values, gradient = self._trilinear(points, self._corner_costs(class_cost), gradient=True)
        assert gradient is not None
        return values, gradient

    def _corner_costs(self, class_cost: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        rows, flat = _cost_rows(class_cost), class_cost.reshape(-1)
        return lambda corner: flat[rows + self.classes[corner]]

    def _trilinear(self, points: np.ndarray, corner_values: Callable[[np.ndarray], np.ndarray],
                   beyond: np.float32 | None = None, gradient: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Trilinear interpolation of ``corner_values(corner indices [8, ...])`` at points [..., 3] (``beyond``,
        if given, outside the grid), and if asked its gradient [..., 3] (zero along an axis the grid clamps)."""
        u = (points - self.origin) / self.cell
        index, fraction = corners(u, self.grid_shape)
        values, *derivatives = blend(corner_values(index), fraction, gradient)
        inside = None
        if beyond is not None:
            inside = inside_grid(u, self.grid_shape)
            values = np.where(inside, values, beyond)
        if not gradient:
            return values, None
        moves = (u >= 0) & (u <= self.upper - 1e-4)  # a clamped axis does not move the lookup
        if inside is not None:
            moves &= inside[..., None]
        return values, np.stack(derivatives, axis=-1) * moves / self.cell


def robust_square(distance: np.ndarray) -> np.ndarray:
    """d^2 near zero, saturating at CONTACT_SCALE^2 (Geman-McClure)."""
    squared = np.square(distance)
    return squared * CONTACT_SCALE**2 / (squared + CONTACT_SCALE**2)


def robust_square_slope(distance: np.ndarray) -> np.ndarray:
    """The derivative of ``robust_square``: 2 d s^4 / (d^2 + s^2)^2."""
    return 2 * distance * CONTACT_SCALE**4 / np.square(np.square(distance) + CONTACT_SCALE**2)


def frame_losses(sdf: np.ndarray, class_cost_at_scene: np.ndarray, terms: ObjectiveTerms) -> np.ndarray:
    """E's frame sums: sum_t w_t L_afford[t] + wc_t (L_pen[t] + L_bone[t]) from per-point sdf [..., T, M] and
    the carriers' semantic cost [..., T, K] -> [...]."""
    contact = terms.contact
    carrier_sdf = sdf[..., terms.carriers]
    afford = W_CONTACT * contact * robust_square(carrier_sdf - terms.gap) + W_SEM * contact * class_cost_at_scene
    intrusion = np.maximum(terms.clearance - sdf, 0)
    collision = terms.collision_scale * (intrusion + np.square(intrusion) / DEEP_INTRUSION)
    per_frame = ((afford * terms.vertex_weights[terms.carriers]).sum(axis=-1) * terms.weights
                 + (collision * terms.vertex_weights).sum(axis=-1) * terms.collision_weights)
    return per_frame.sum(axis=-1)


def frame_loss_slopes(sdf: np.ndarray, terms: ObjectiveTerms) -> tuple[np.ndarray, np.ndarray]:
    """``frame_losses``' derivatives by each point's sdf [..., T, M] and by each carrier's semantic cost
    [T, K] (the same for every placement: E is linear in it). The ReLU's slope is 0 at 0, as torch's."""
    carrier_weights = terms.vertex_weights[terms.carriers] * terms.weights[:, None]  # [T, K]
    intrusion = terms.clearance - sdf
    by_sdf = -(terms.collision_scale * (1 + 2 * intrusion / DEEP_INTRUSION) * (intrusion > 0)
               * terms.vertex_weights * terms.collision_weights[:, None])
    contact_slope = robust_square_slope(sdf[..., terms.carriers] - terms.gap)
    by_sdf[..., terms.carriers] += W_CONTACT * terms.contact * contact_slope * carrier_weights
    return by_sdf, W_SEM * terms.contact * carrier_weights


@dataclass(frozen=True)
class FieldLookup:
    """An ``ObstacleField`` flat, one grid per frame of the terms."""

    distance: np.ndarray  # [T, X * Y * Z]
    origin: np.ndarray  # [3] float32
    cell: float
    shape: np.ndarray  # [3] (X, Y, Z)

    @classmethod
    def of(cls, field: ObstacleField) -> FieldLookup:
        """The flat form of a field."""
        return cls(field.distance.reshape(len(field.distance), -1), np.asarray(field.origin, np.float32), field.cell,
                   np.asarray(field.distance.shape[1:]))

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """Distance [T, B, S] to the obstacles at points [T, B, S, 3] (far outside the grid)."""
        u = np.round((points - self.origin) / self.cell).astype(np.int64)
        inside = ((u >= 0) & (u < self.shape)).all(axis=-1)
        u = np.minimum(np.maximum(u, 0), self.shape - 1)
        index = (u[..., 0] * self.shape[1] + u[..., 1]) * self.shape[2] + u[..., 2]
        values = np.take_along_axis(self.distance, index.reshape(len(index), -1), axis=1).reshape(index.shape)
        return np.where(inside, values, np.float32(1.0))

    def trilinear(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance [T, B, S] at points [T, B, S, 3] by trilinear interpolation, and its gradient [T, B, S, 3]."""
        u = (points - self.origin) / self.cell
        grid = (int(self.shape[0]), int(self.shape[1]), int(self.shape[2]))
        indices, fraction = corners(u, grid)  # [8, T, B, S]
        frame_start = np.arange(len(u)).reshape(-1, *[1] * (u.ndim - 2)) * self.distance.shape[1]
        value, *derivatives = blend(self.distance.reshape(-1)[indices + frame_start], fraction, True)
        inside = inside_grid(u, grid)
        moves = (u >= 0) & (u <= self.shape.astype(np.float32) - 1 - 1e-4) & inside[..., None]
        return np.where(inside, value, np.float32(1.0)), np.stack(derivatives, axis=-1) * moves / self.cell


def through_placement(by_points: np.ndarray, turned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dE by the translation [B, 3] and by the yaw [B] of placements p = Rz(yaw) v + t, from dE by each placed
    point [B, T, N, 3] and the turned points Rz(yaw) v [B, T, N, 3]: d p / d t is the identity and d p / d yaw
    is Rz(yaw) v turned a quarter about z, (-y, x, 0)."""
    moment = by_points[..., 1] * turned[..., 0] - by_points[..., 0] * turned[..., 1]
    return by_points.sum(axis=(1, 2)), moment.sum(axis=(1, 2))


def actor_overlap(terms: ObjectiveTerms, yaw: np.ndarray, translation: np.ndarray,
                  gradient: bool = False) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """The body-to-body term [B]: sum_t wa_t * W_ACTOR * sum over sphere pairs of the overlap (of spheres grown
    by ACTOR_CLEARANCE) shaped as the other collisions (d + d^2 / DEEP_INTRUSION), for placements (yaw [B],
    translation [B, 3]); with ``gradient``, its gradient by the translation [B, 3] and by the yaw [B] too (the
    obstacle field looked up trilinearly then, by nearest cell otherwise)."""
    batch = len(yaw)
    none = (np.zeros((batch, 3), np.float32), np.zeros(batch, np.float32)) if gradient else None
    if terms.obstacle_radii.size == 0 or terms.sphere_radii.size == 0:
        return np.zeros(batch, np.float32), none
    turned = turn_points(terms.spheres, yaw)  # [B, T, S, 3]
    centres = np.moveaxis(turned + translation[:, None, None, :], 0, 1)  # [T, B, S, 3]
    frames, count = centres.shape[0], centres.shape[2]
    if terms.obstacle_field is not None:
        if gradient:
            distance, distance_gradient = terms.obstacle_field.trilinear(centres)
        else:
            distance = terms.obstacle_field.nearest(centres)
        overlap = np.maximum(terms.sphere_radii + ACTOR_CLEARANCE - distance, 0)  # [T, B, S]
    else:
        step = centres.reshape(frames, batch * count, 1, 3) - terms.obstacles[:, None]  # [T, B*S, Q, 3]
        distance = np.sqrt(np.square(step).sum(axis=-1))
        reach = np.tile(terms.sphere_radii[:, None] + terms.obstacle_radii[None] + ACTOR_CLEARANCE, (batch, 1))
        overlap = np.maximum(reach - distance, 0)  # [T, B*S, Q]
    per_frame = (overlap + np.square(overlap) / DEEP_INTRUSION).reshape(frames, batch, -1).sum(axis=-1)
    value = W_ACTOR * (per_frame * terms.actor_weights[:, None]).sum(axis=0)
    if none is None:
        return value, None
    # d value / d distance: the overlap shrinks as the distance grows
    slope = -W_ACTOR * terms.actor_weights[:, None, None] * (1 + 2 * overlap / DEEP_INTRUSION) * (overlap > 0)
    if terms.obstacle_field is not None:
        by_centre = slope[..., None] * distance_gradient
    else:
        away = step / np.maximum(distance, 1e-12)[..., None]
        by_centre = (slope[..., None] * away).sum(axis=2).reshape(frames, batch, count, 3)
    return value, through_placement(np.moveaxis(by_centre, 1, 0), turned)


def turn_points(points: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Points [T, N, 3] turned by each yaw [B] about z: [B, T, N, 3] (float32 as the inputs)."""
    c, s = np.cos(yaw)[:, None, None], np.sin(yaw)[:, None, None]
    x, y = points[..., 0], points[..., 1]
    turned = np.empty((len(yaw), *points.shape), points.dtype)
    turned[..., 0] = c * x - s * y
    turned[..., 1] = s * x + c * y
    turned[..., 2] = points[..., 2]
    return turned


def energy(field: SceneField, terms: ObjectiveTerms, translation: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """E for a batch of placements: translation [B, 3], yaw [B] (float32) -> [B], trilinear."""
    points = turn_points(terms.vertices, yaw) + translation[:, None, None, :]
    class_cost = field.semantic(points[..., terms.carriers, :], terms.class_cost)
    return frame_losses(field.distance(points), class_cost, terms) + actor_overlap(terms, yaw, translation)[0]


def energy_and_gradient(field: SceneField, terms: ObjectiveTerms, translation: np.ndarray,
                        yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``energy`` [B] and its gradient by the translation [B, 3] and by the yaw [B], in closed form: dE by each
    placed point from the grids' trilinear gradients, carried to (x, y, z, yaw) through p = Rz(yaw) v + t (the
    other actors' term through the body's spheres as well)."""
    turned = turn_points(terms.vertices, yaw)
    points = turned + translation[:, None, None, :]
    sdf, sdf_gradient = field.distance_and_gradient(points)
    class_cost, class_gradient = field.semantic_and_gradient(points[..., terms.carriers, :], terms.class_cost)
    by_sdf, by_class_cost = frame_loss_slopes(sdf, terms)
    by_points = by_sdf[..., None] * sdf_gradient  # [B, T, M, 3]
    by_points[..., terms.carriers, :] += by_class_cost[..., None] * class_gradient
    overlap, actors = actor_overlap(terms, yaw, translation, gradient=True)
    assert actors is not None
    by_translation, by_yaw = through_placement(by_points, turned)
    return frame_losses(sdf, class_cost, terms) + overlap, by_translation + actors[0], by_yaw + actors[1]


def exact_energy(field: SceneField, terms: ObjectiveTerms, translation: np.ndarray, yaw: np.ndarray,
                 frames_per_piece: int = 32) -> np.ndarray:
    """E over all frames and points [B], in pieces of frames (a long clip's temporaries would not fit)."""
    total = len(terms.vertices)
    result = np.zeros(len(yaw), np.float32)
    for start in range(0, total, frames_per_piece):
        result += energy(field, terms.frame_range(start, min(start + frames_per_piece, total)), translation, yaw)
    return result


@dataclass(frozen=True)
class LatticeBody:
    """The body of some terms turned by each of some yaws, on the grid's lattice: for a candidate whose x and y
    are a whole number of cells from the grid's origin, a point's nearest column is its column here plus the
    candidate's, so the scoring pass's lookup is an addition (and a rounding in z, which the yaw leaves alone)."""

    columns: np.ndarray  # [Y, T, M, 2] each point's x and y cell relative to the candidate's
    offsets: np.ndarray  # [Y, T, M] the same as linear indices
    heights: np.ndarray  # [T, M] each point's z in cells
    low: np.ndarray  # [Y, 2] the smallest column offset along x and y
    high: np.ndarray  # [Y, 2] the largest


def lattice_body(field: SceneField, terms: ObjectiveTerms, yaws: np.ndarray) -> LatticeBody:
    """The terms' body at each yaw [Y] (float32) on the field's lattice."""
    columns = np.round(turn_points(terms.vertices, yaws)[..., :2] / field.cell).astype(np.int64)
    return LatticeBody(columns, (columns * field.strides[:2]).sum(axis=-1), terms.vertices[..., 2] / field.cell,
                       columns.min(axis=(1, 2)), columns.max(axis=(1, 2)))


def energy_on_lattice(field: SceneField, terms: ObjectiveTerms, body: LatticeBody, yaw_index: np.ndarray,
                      columns: np.ndarray, yaw: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """E [B] with nearest-cell lookups for placements (yaw [B], translation [B, 3]) whose x and y are
    ``origin + cell * columns`` (columns [B, 2] integer), the yaw ``yaw_index`` [B] into the lattice body's
    yaws."""
    lift = (translation[:, 2] - field.origin[2]) / field.cell  # [B] cells
    levels = np.round(body.heights + lift[:, None, None]).astype(np.int64)
    within = ((columns + body.low[yaw_index] >= 0) & (columns + body.high[yaw_index] < field.shape[:2])).all(axis=-1)
    within &= (np.round(body.heights.min() + lift) >= 0) & (np.round(body.heights.max() + lift) < field.shape[2])
    index = body.offsets[yaw_index] + levels + (columns * field.strides[:2]).sum(axis=-1)[:, None, None]
    beyond = np.flatnonzero(~within)  # bodies reaching past the grid: cells clamped, the sdf far there
    cells = np.concatenate([body.columns[yaw_index[beyond]] + columns[beyond][:, None, None, :],
                            levels[beyond][..., None]], axis=-1)
    index[beyond] = (np.minimum(np.maximum(cells, 0), field.shape - 1) * field.strides).sum(axis=-1)
    sdf = field.sdf[index]
    sdf[beyond] = np.where(((cells >= 0) & (cells < field.shape)).all(axis=-1), sdf[beyond], field.far)
    class_cost = terms.class_cost.reshape(-1)[_cost_rows(terms.class_cost) + field.classes[index[..., terms.carriers]]]
    return frame_losses(sdf, class_cost, terms) + actor_overlap(terms, yaw, translation)[0]
