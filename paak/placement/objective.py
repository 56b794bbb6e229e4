"""The placement objective E(tau, theta) of paper sec. 3.4 and design 4.4, in torch on the CPU."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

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
    """Body data the objective needs, per frame and point, as float32 tensors.

    The points are the downsampled body vertices followed by points along the bones (``clearance`` > 0:
    their capsule radius). Bone points carry no contact; vertices have zero clearance. Contact data is kept for
    the carriers only, the points with a contact in some frame (a tenth to a quarter of the vertices): the
    affordance terms are zero elsewhere, so they are looked up and summed over the carriers alone."""

    vertices: torch.Tensor  # [T, M, 3] clip coordinates: sampled vertices, then bone points
    carriers: torch.Tensor  # [K] indices into M of the points with a contact probability above 0 in some frame
    contact: torch.Tensor  # [T, K] contact probability of the carriers
    gap: torch.Tensor  # [T, K] metres a carrier is expected to lie above its support surface
    class_cost: torch.Tensor  # [T, K, C] -log p(class) relative to the most expected class, per carrier
    weights: torch.Tensor  # [T] keyframe weights of the affordance terms, mean 1
    collision_weights: torch.Tensor  # [T] weights of the collision terms: max(weights, COLLISION_FLOOR)
    actor_weights: torch.Tensor  # [T] weights of the body-to-body term: the collision weights, on held poses the floor
    vertex_weights: torch.Tensor  # [M] how many points of the full set each one stands for
    clearance: torch.Tensor  # [M] metres a scene surface must stay away (bone capsule radius; 0 for vertices)
    collision_scale: torch.Tensor  # [M] cost per metre of intrusion: W_PEN for vertices, W_BONE for bone points
    spheres: torch.Tensor  # [T, S, 3] clip coordinates: spheres covering the body, for other actors
    sphere_radii: torch.Tensor  # [S] metres
    obstacles: torch.Tensor  # [T, Q, 3] world: other actors' spheres at this actor's frames on the timeline
    obstacle_radii: torch.Tensor  # [Q] metres (Q = 0 without other actors)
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
    def is_bone(self) -> torch.Tensor:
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
        f = torch.as_tensor(frames)
        bone = self.is_bone
        in_contact = torch.zeros(len(bone), dtype=torch.bool)
        in_contact[self.carriers] = self.contact[f].amax(dim=0) > 0.05
        vertex_weights = torch.ones(len(self.vertex_weights))
        kept = []
        for group, limit in ((torch.nonzero(in_contact)[:, 0], contacts),
                             (torch.nonzero(~in_contact & ~bone)[:, 0], spread)):
            chosen = group[:limit]
            if len(chosen):
                vertex_weights[chosen] = len(group) / len(chosen)
            kept.append(chosen)
        bones = torch.nonzero(bone)[:, 0][::bone_stride]
        vertex_weights[bones] = float(bone_stride)
        kept.append(bones)
        v = torch.sort(torch.cat(kept)).values
        carrier_column = torch.full((len(bone),), -1, dtype=torch.long)  # where each point is among the carriers
        carrier_column[self.carriers] = torch.arange(len(self.carriers))
        contact = self.contact[f]
        columns = carrier_column[v]
        carries = (columns >= 0) & (contact[:, columns.clamp(min=0)] > 0).any(dim=0)
        columns = columns[carries]
        return ObjectiveTerms(
            vertices=self.vertices[f][:, v],
            carriers=torch.nonzero(carries)[:, 0],
            contact=contact[:, columns],
            gap=self.gap[f][:, columns],
            class_cost=self.class_cost[f][:, columns],
            weights=torch.as_tensor(frame_weights, dtype=torch.float32),
            collision_weights=torch.as_tensor(collision_weights, dtype=torch.float32),
            actor_weights=torch.as_tensor(actor_weights, dtype=torch.float32),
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
        vertices=torch.as_tensor(vertices, dtype=torch.float32),
        carriers=torch.as_tensor(carriers),
        contact=torch.as_tensor(contact[:, carriers], dtype=torch.float32),
        gap=torch.as_tensor(gap[:, carriers], dtype=torch.float32),
        class_cost=torch.as_tensor(class_cost[:, carriers]),
        weights=torch.as_tensor(np.concatenate([normalised, held]), dtype=torch.float32),
        collision_weights=torch.as_tensor(np.concatenate([collision_weights, held]), dtype=torch.float32),
        actor_weights=torch.as_tensor(np.concatenate([collision_weights, held + COLLISION_FLOOR]),
                                      dtype=torch.float32),
        vertex_weights=torch.ones(vertices.shape[1]),
        clearance=torch.as_tensor(clearance),
        collision_scale=torch.as_tensor(scale),
        spheres=torch.as_tensor(spheres.centres if spheres is not None else np.zeros((frames, 0, 3), np.float32)),
        sphere_radii=torch.as_tensor(spheres.radii if spheres is not None else np.zeros(0, np.float32)),
        obstacles=torch.as_tensor(obstacles[0] if obstacles is not None else np.zeros((frames, 0, 3), np.float32)),
        obstacle_radii=torch.as_tensor(obstacles[1] if obstacles is not None else np.zeros(0, np.float32)),
    )


class SceneField:
    """The scene's signed-distance and class grids as torch tensors with trilinear lookups (the scoring pass's
    nearest-cell lookups are ``energy_on_lattice``'s)."""

    def __init__(self, scene: Scene) -> None:
        self.origin = torch.as_tensor(np.asarray(scene.origin), dtype=torch.float32)
        self.cell = float(scene.cell)
        self.shape = torch.as_tensor(scene.sdf.shape)
        self.sdf = torch.as_tensor(scene.sdf, dtype=torch.float32).reshape(-1)
        self.classes = torch.as_tensor(scene.classes).reshape(-1)  # uint8, no copy: widened after lookup
        nx, ny, nz = scene.sdf.shape
        self.strides = torch.tensor([ny * nz, nz, 1])
        self.far = float(max(scene.sdf.max(), -scene.sdf.min()))  # the largest |sdf| without a grid-sized copy
        self.grid_shape = scene.shape
        self.upper = self.shape.to(torch.float32) - 1.0

    def distance(self, points: torch.Tensor) -> torch.Tensor:
        """Trilinear sdf [...] at points [..., 3] (the largest |sdf| outside the grid), differentiable."""
        return self._trilinear(points, lambda corner: torch.take(self.sdf, corner), beyond=self.far)

    def semantic(self, points: torch.Tensor, class_cost: torch.Tensor) -> torch.Tensor:
        """Trilinear semantic cost [..., T, K] at points [..., T, K, 3] from each point's cost of each class
        (``class_cost`` [T, K, C]) at the corner classes, differentiable."""
        def cost(corner: torch.Tensor) -> torch.Tensor:
            return torch.gather(class_cost.expand(*corner.shape[:-1], class_cost.shape[-1]), -1,
                                torch.take(self.classes, corner).long())
        return self._trilinear(points, cost)

    def _trilinear(self, points: torch.Tensor, corner_values: Callable[[torch.Tensor], torch.Tensor],
                   beyond: float | None = None) -> torch.Tensor:
        """Trilinear interpolation of ``corner_values(corner indices [..., 8])`` at points [..., 3] (``beyond``,
        if given, outside the grid), with its gradient worked out beside the value (autograd through the corner
        weights took half of a placement's refinement)."""
        u = (points.detach() - self.origin) / self.cell
        index, fraction = corners(u, self.grid_shape)
        values, *derivatives = blend(corner_values(index), fraction, points.requires_grad)
        inside = None
        if beyond is not None:
            inside = inside_grid(u, self.grid_shape)
            values = torch.where(inside, values, beyond)
        if not points.requires_grad:
            return values
        moves = (u >= 0) & (u <= self.upper - 1e-4)  # a clamped axis does not move the lookup
        if inside is not None:
            moves &= inside[..., None]
        gradient = torch.stack(derivatives, dim=-1) * moves / self.cell
        return _Linearised.apply(points, values, gradient)


class _Linearised(torch.autograd.Function):
    """Values computed without autograd, joined to the points they depend on through their known gradient."""

    @staticmethod
    def forward(ctx, points: torch.Tensor, values: torch.Tensor, gradient: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(gradient)
        return values

    @staticmethod
    def backward(ctx, grad_values: torch.Tensor) -> tuple[torch.Tensor, None, None]:
        (gradient,) = ctx.saved_tensors
        return grad_values[..., None] * gradient, None, None


def rotation_z(theta: torch.Tensor) -> torch.Tensor:
    """Rotation matrices [..., 3, 3] about z for angles [...]."""
    c, s = torch.cos(theta), torch.sin(theta)
    zero, one = torch.zeros_like(theta), torch.ones_like(theta)
    return torch.stack([c, -s, zero, s, c, zero, zero, zero, one], dim=-1).reshape(*theta.shape, 3, 3)


def robust_square(distance: torch.Tensor) -> torch.Tensor:
    """d^2 near zero, saturating at CONTACT_SCALE^2 (Geman-McClure)."""
    squared = distance.square()
    return squared * CONTACT_SCALE**2 / (squared + CONTACT_SCALE**2)


def frame_losses(sdf: torch.Tensor, class_cost_at_scene: torch.Tensor, terms: ObjectiveTerms) -> torch.Tensor:
    """E's frame sums: sum_t w_t L_afford[t] + wc_t (L_pen[t] + L_bone[t]) from per-point sdf [..., T, M] and
    the carriers' semantic cost [..., T, K] -> [...]."""
    contact = terms.contact
    carrier_sdf = sdf[..., terms.carriers]
    afford = W_CONTACT * contact * robust_square(carrier_sdf - terms.gap) + W_SEM * contact * class_cost_at_scene
    intrusion = torch.relu(terms.clearance - sdf)
    collision = terms.collision_scale * (intrusion + intrusion.square() / DEEP_INTRUSION)
    per_frame = ((afford * terms.vertex_weights[terms.carriers]).sum(dim=-1) * terms.weights
                 + (collision * terms.vertex_weights).sum(dim=-1) * terms.collision_weights)
    return per_frame.sum(dim=-1)


@dataclass(frozen=True)
class FieldLookup:
    """An ``ObstacleField`` as torch tensors, one flattened grid per frame of the terms."""

    distance: torch.Tensor  # [T, X * Y * Z]
    origin: torch.Tensor  # [3]
    cell: float
    shape: torch.Tensor  # [3] (X, Y, Z)

    @classmethod
    def of(cls, field: ObstacleField) -> FieldLookup:
        """Tensors of a field."""
        return cls(torch.as_tensor(field.distance.reshape(len(field.distance), -1)),
                   torch.as_tensor(field.origin, dtype=torch.float32), field.cell,
                   torch.as_tensor(field.distance.shape[1:]))

    def nearest(self, points: torch.Tensor) -> torch.Tensor:
        """Distance [T, B, S] to the obstacles at points [T, B, S, 3] (far outside the grid)."""
        u = torch.round((points - self.origin) / self.cell).long()
        inside = ((u >= 0) & (u < self.shape)).all(dim=-1)
        u = torch.minimum(torch.clamp(u, min=0), self.shape - 1)
        index = (u[..., 0] * self.shape[1] + u[..., 1]) * self.shape[2] + u[..., 2]
        values = torch.gather(self.distance, 1, index.reshape(len(index), -1)).reshape(index.shape)
        return torch.where(inside, values, torch.full_like(values, 1.0))

    def trilinear(self, points: torch.Tensor) -> torch.Tensor:
        """Distance [T, B, S] at points [T, B, S, 3] by trilinear interpolation (differentiable)."""
        u = (points - self.origin) / self.cell
        grid = (int(self.shape[0]), int(self.shape[1]), int(self.shape[2]))
        indices, fraction = corners(u, grid)  # [T, B, S, 8]
        frames = len(indices)
        values = torch.gather(self.distance, 1, indices.reshape(frames, -1)).reshape(indices.shape)
        return torch.where(inside_grid(u, grid), blend(values, fraction)[0], 1.0)


def actor_overlap(terms: ObjectiveTerms, rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """The body-to-body term [B]: sum_t wa_t * W_ACTOR * sum over sphere pairs of the overlap (of spheres grown
    by ACTOR_CLEARANCE) shaped as the other collisions (d + d^2 / DEEP_INTRUSION), for placements (rotation
    [B, 3, 3], translation [B, 3])."""
    if terms.obstacle_radii.numel() == 0 or terms.sphere_radii.numel() == 0:
        return torch.zeros(rotation.shape[0])
    centres = torch.einsum("bij,tsj->tbsi", rotation, terms.spheres) + translation[None, :, None, :]  # [T, B, S, 3]
    frames, batch, count = centres.shape[:3]
    if terms.obstacle_field is not None:
        lookup = terms.obstacle_field.trilinear if centres.requires_grad else terms.obstacle_field.nearest
        overlap = torch.relu(terms.sphere_radii + ACTOR_CLEARANCE - lookup(centres))  # [T, B, S]
    else:
        distance = torch.cdist(centres.reshape(frames, batch * count, 3), terms.obstacles)  # [T, B*S, Q]
        reach = (terms.sphere_radii[:, None] + terms.obstacle_radii[None] + ACTOR_CLEARANCE).repeat(batch, 1)
        overlap = torch.relu(reach - distance)
    per_frame = (overlap + overlap.square() / DEEP_INTRUSION).reshape(frames, batch, -1).sum(dim=-1)
    return W_ACTOR * (per_frame * terms.actor_weights[:, None]).sum(dim=0)


def energy(field: SceneField, terms: ObjectiveTerms, translation: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """E for a batch of placements: translation [B, 3], yaw [B] -> [B]; differentiable, trilinear."""
    rotation = rotation_z(yaw)  # [B, 3, 3]
    points = torch.einsum("bij,tmj->btmi", rotation, terms.vertices) + translation[:, None, None, :]
    class_cost = field.semantic(points[..., terms.carriers, :], terms.class_cost)
    return frame_losses(field.distance(points), class_cost, terms) + actor_overlap(terms, rotation, translation)


def exact_energy(field: SceneField, terms: ObjectiveTerms, translation: torch.Tensor, yaw: torch.Tensor,
                 frames_per_piece: int = 32) -> torch.Tensor:
    """E over all frames and points [B], in pieces of frames (a long clip's temporaries would not fit)."""
    total = len(terms.vertices)
    result = torch.zeros(len(yaw))
    with torch.no_grad():
        for start in range(0, total, frames_per_piece):
            result += energy(field, terms.frame_range(start, min(start + frames_per_piece, total)), translation, yaw)
    return result


@dataclass(frozen=True)
class LatticeBody:
    """The body of some terms turned by each of some yaws, on the grid's lattice: for a candidate whose x and y
    are a whole number of cells from the grid's origin, a point's nearest column is its column here plus the
    candidate's, so the scoring pass's lookup is an addition (and a rounding in z, which the yaw leaves alone)."""

    columns: torch.Tensor  # [Y, T, M, 2] each point's x and y cell relative to the candidate's
    offsets: torch.Tensor  # [Y, T, M] the same as linear indices
    heights: torch.Tensor  # [T, M] each point's z in cells
    low: torch.Tensor  # [Y, 2] the smallest column offset along x and y
    high: torch.Tensor  # [Y, 2] the largest


def lattice_body(field: SceneField, terms: ObjectiveTerms, yaws: torch.Tensor) -> LatticeBody:
    """The terms' body at each yaw [Y] on the field's lattice."""
    turned = torch.einsum("yij,tmj->ytmi", rotation_z(yaws)[:, :2, :2], terms.vertices[..., :2])
    columns = torch.round(turned / field.cell).long()
    return LatticeBody(columns, (columns * field.strides[:2]).sum(dim=-1), terms.vertices[..., 2] / field.cell,
                       columns.amin(dim=(1, 2)), columns.amax(dim=(1, 2)))


def energy_on_lattice(field: SceneField, terms: ObjectiveTerms, body: LatticeBody, yaw_index: torch.Tensor,
                      columns: torch.Tensor, rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """E [B] with nearest-cell lookups (no gradient) for placements (rotation [B, 3, 3], translation [B, 3])
    whose x and y are ``origin + cell * columns`` (columns [B, 2] integer), the rotation ``yaw_index`` [B]
    into the lattice body's yaws."""
    lift = (translation[:, 2] - field.origin[2]) / field.cell  # [B] cells
    levels = torch.round(body.heights + lift[:, None, None]).long()
    within = ((columns + body.low[yaw_index] >= 0) & (columns + body.high[yaw_index] < field.shape[:2])).all(dim=-1)
    within &= (torch.round(body.heights.min() + lift) >= 0) & (torch.round(body.heights.max() + lift) < field.shape[2])
    index = body.offsets[yaw_index] + levels + (columns * field.strides[:2]).sum(dim=-1)[:, None, None]
    beyond = torch.nonzero(~within)[:, 0]  # bodies reaching past the grid: cells clamped, the sdf far there
    cells = torch.cat([body.columns[yaw_index[beyond]] + columns[beyond][:, None, None, :], levels[beyond][..., None]],
                      dim=-1)
    index[beyond] = (torch.minimum(torch.clamp(cells, min=0), field.shape - 1) * field.strides).sum(dim=-1)
    sdf = torch.take(field.sdf, index)
    sdf[beyond] = torch.where(((cells >= 0) & (cells < field.shape)).all(dim=-1), sdf[beyond], field.far)
    classes = torch.take(field.classes, index[..., terms.carriers]).long()
    cost = terms.class_cost.expand(len(columns), *terms.class_cost.shape)
    class_cost = torch.gather(cost, -1, classes[..., None])[..., 0]
    return frame_losses(sdf, class_cost, terms) + actor_overlap(terms, rotation, translation)
