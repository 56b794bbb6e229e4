"""The placement objective E(tau, theta) of paper sec. 3.4 and design 4.4, in torch on the CPU."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from paak.scene import Scene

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


@dataclass(frozen=True)
class ObjectiveTerms:
    """Body data the objective needs, per frame and point, as float32 tensors.

    The points are the downsampled body vertices followed by points along the bones (``clearance`` > 0:
    their capsule radius). Bone points carry no contact; vertices have zero clearance."""

    vertices: torch.Tensor  # [T, M, 3] clip coordinates: sampled vertices, then bone points
    contact: torch.Tensor  # [T, M] contact probability (0 on bone points)
    gap: torch.Tensor  # [T, M] metres a contact vertex is expected to lie above its support surface
    class_cost: torch.Tensor  # [T, M, C] -log p(class) relative to the most expected class, per contact
    weights: torch.Tensor  # [T] keyframe weights of the affordance terms, mean 1
    collision_weights: torch.Tensor  # [T] weights of the collision terms: max(weights, COLLISION_FLOOR)
    vertex_weights: torch.Tensor  # [M] how many points of the full set each one stands for
    clearance: torch.Tensor  # [M] metres a scene surface must stay away (bone capsule radius; 0 for vertices)
    collision_scale: torch.Tensor  # [M] cost per metre of intrusion: W_PEN for vertices, W_BONE for bone points

    @property
    def is_bone(self) -> torch.Tensor:
        """[M] which points lie on bones."""
        return self.clearance > 0

    def select(self, frames: np.ndarray, frame_weights: np.ndarray, collision_weights: np.ndarray, spread: int,
               contacts: int, bone_stride: int = 1) -> ObjectiveTerms:
        """A subset of frames (carrying the given affordance and collision weights) and of points: the first
        ``contacts`` vertices in contact in one of those frames, the first ``spread`` of the other vertices (the
        sample is in farthest-point order, so any prefix covers its region) and every ``bone_stride``-th bone
        point, weighted to stand for all of them."""
        f = torch.as_tensor(frames)
        bone = self.is_bone
        in_contact = (self.contact[f].amax(dim=0) > 0.05) & ~bone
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
        return ObjectiveTerms(
            vertices=self.vertices[f][:, v],
            contact=self.contact[f][:, v],
            gap=self.gap[f][:, v],
            class_cost=self.class_cost[f][:, v],
            weights=torch.as_tensor(frame_weights, dtype=torch.float32),
            collision_weights=torch.as_tensor(collision_weights, dtype=torch.float32),
            vertex_weights=vertex_weights[v],
            clearance=self.clearance[v],
            collision_scale=self.collision_scale[v],
        )


def make_terms(
    vertices: np.ndarray,
    contact: np.ndarray,
    gap: np.ndarray,
    class_probs: np.ndarray,
    weights: np.ndarray,
    bone_points: np.ndarray | None = None,
    bone_clearance: np.ndarray | None = None,
) -> ObjectiveTerms:
    """Objective inputs from the sampled body [T, M, 3], contact [T, M] and its expected gap [T, M], classes
    [T, M, C], weights [T], and optionally points along the bones [T, P, 3] with their capsule radii [P]."""
    weights = np.asarray(weights, np.float64)
    if weights.sum() <= 0:
        raise ValueError("keyframe weights are all zero")
    peak = class_probs.max(axis=-1, keepdims=True)
    relative = np.where(peak > 0, class_probs / np.maximum(peak, 1e-12), 1.0)
    class_cost = -np.log(np.maximum(relative, LOG_FLOOR)).astype(np.float32)
    frames, count = contact.shape
    clearance = np.zeros(count, np.float32)
    scale = np.full(count, W_PEN, np.float32)
    if bone_points is not None:
        bones = bone_points.shape[1]
        vertices = np.concatenate([vertices, bone_points], axis=1)
        contact = np.concatenate([contact, np.zeros((frames, bones), contact.dtype)], axis=1)
        gap = np.concatenate([gap, np.zeros((frames, bones), gap.dtype)], axis=1)
        class_cost = np.concatenate([class_cost, np.zeros((frames, bones, class_cost.shape[2]), np.float32)], axis=1)
        clearance = np.concatenate([clearance, np.asarray(bone_clearance, np.float32)])
        scale = np.concatenate([scale, np.full(bones, W_BONE, np.float32)])
    normalised = weights / weights.mean()
    return ObjectiveTerms(
        vertices=torch.as_tensor(vertices, dtype=torch.float32),
        contact=torch.as_tensor(contact, dtype=torch.float32),
        gap=torch.as_tensor(gap, dtype=torch.float32),
        class_cost=torch.as_tensor(class_cost),
        weights=torch.as_tensor(normalised, dtype=torch.float32),
        collision_weights=torch.as_tensor(np.maximum(normalised, COLLISION_FLOOR), dtype=torch.float32),
        vertex_weights=torch.ones(vertices.shape[1]),
        clearance=torch.as_tensor(clearance),
        collision_scale=torch.as_tensor(scale),
    )


class SceneField:
    """The scene's signed-distance and class grids as torch tensors with trilinear lookups."""

    def __init__(self, scene: Scene) -> None:
        self.origin = torch.as_tensor(np.asarray(scene.origin), dtype=torch.float32)
        self.cell = float(scene.cell)
        self.shape = torch.as_tensor(scene.sdf.shape)
        self.sdf = torch.as_tensor(scene.sdf, dtype=torch.float32).reshape(-1)
        self.classes = torch.as_tensor(scene.classes).reshape(-1)  # uint8, no copy: widened after lookup
        nx, ny, nz = scene.sdf.shape
        self.strides = torch.tensor([ny * nz, nz, 1])
        self.far = float(np.abs(scene.sdf).max())

    def _corners(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Linear indices [..., 8] of the enclosing cells, trilinear weights [..., 8], inside mask [...]."""
        u = (points - self.origin) / self.cell
        upper = (self.shape - 1).to(u.dtype)
        inside = ((u >= 0) & (u <= upper)).all(dim=-1)
        u = torch.minimum(torch.clamp(u, min=0.0), upper - 1e-4)
        base = torch.floor(u)
        frac = u - base
        base = base.long()
        indices, weights = [], []
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    offset = torch.tensor([dx, dy, dz])
                    indices.append(((base + offset) * self.strides).sum(dim=-1))
                    wx = frac[..., 0] if dx else 1 - frac[..., 0]
                    wy = frac[..., 1] if dy else 1 - frac[..., 1]
                    wz = frac[..., 2] if dz else 1 - frac[..., 2]
                    weights.append(wx * wy * wz)
        return torch.stack(indices, dim=-1), torch.stack(weights, dim=-1), inside

    def lookup(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Trilinear sdf [...], corner classes [..., 8] and corner weights [..., 8] at points [..., 3]."""
        indices, weights, inside = self._corners(points)
        sdf = (self.sdf[indices] * weights).sum(dim=-1)
        sdf = torch.where(inside, sdf, torch.full_like(sdf, self.far))
        return sdf, self.classes[indices].long(), weights

    def sdf_nearest(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest-cell sdf and class at points [..., 3]: the cheap lookup of the coarse pass."""
        u = torch.round((points - self.origin) / self.cell).long()
        inside = ((u >= 0) & (u < self.shape)).all(dim=-1)
        u = torch.minimum(torch.clamp(u, min=0), self.shape - 1)
        index = (u * self.strides).sum(dim=-1)
        sdf = torch.where(inside, self.sdf[index], torch.full(index.shape, self.far))
        return sdf, self.classes[index].long()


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
    semantic cost [..., T, M] -> [...]."""
    contact = terms.contact
    afford = W_CONTACT * contact * robust_square(sdf - terms.gap) + W_SEM * contact * class_cost_at_scene
    intrusion = torch.relu(terms.clearance - sdf)
    collision = terms.collision_scale * (intrusion + intrusion.square() / DEEP_INTRUSION)
    per_frame = ((afford * terms.vertex_weights).sum(dim=-1) * terms.weights
                 + (collision * terms.vertex_weights).sum(dim=-1) * terms.collision_weights)
    return per_frame.sum(dim=-1)


def energy(field: SceneField, terms: ObjectiveTerms, translation: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """E for a batch of placements: translation [B, 3], yaw [B] -> [B]; differentiable, trilinear."""
    rotation = rotation_z(yaw)  # [B, 3, 3]
    points = torch.einsum("bij,tmj->btmi", rotation, terms.vertices) + translation[:, None, None, :]
    sdf, corner_classes, corner_weights = field.lookup(points)
    cost = terms.class_cost  # [T, M, C]
    per_corner = torch.gather(
        cost.expand(points.shape[0], *cost.shape), -1, corner_classes
    )  # [B, T, M, 8]
    class_cost = (per_corner * corner_weights).sum(dim=-1)
    return frame_losses(sdf, class_cost, terms)


def energy_nearest(field: SceneField, terms: ObjectiveTerms, points: torch.Tensor) -> torch.Tensor:
    """E from already placed points [B, T, M, 3] with nearest-cell lookups (no gradient)."""
    sdf, classes = field.sdf_nearest(points)
    cost = terms.class_cost.expand(points.shape[0], *terms.class_cost.shape)
    class_cost = torch.gather(cost, -1, classes[..., None])[..., 0]
    return frame_losses(sdf, class_cost, terms)
