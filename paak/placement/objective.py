"""The placement objective E(tau, theta) of paper sec. 3.4 and design 4.4, in torch on the CPU."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from paak.scene import Scene

# Per-vertex costs in metres: a contact 1 cm off its surface costs 0.1, 3 cm 0.83, saturating towards
# W_CONTACT * CONTACT_SCALE**2 = 10 far away (Geman-McClure), so an estimated contact the scene cannot
# satisfy does not outweigh everything else; a free vertex 3 cm inside a solid costs 1.2 (penetration is
# what looks worst); a contact on a class it does not expect up to 0.5 * -log(LOG_FLOOR) = 3.5.
W_CONTACT = 1000.0
CONTACT_SCALE = 0.1
W_PEN = 40.0
W_SEM = 0.5
LOG_FLOOR = 1e-3  # probability given to a class the contact does not expect: -log is the worst cost


@dataclass(frozen=True)
class ObjectiveTerms:
    """Body data the objective needs, on the downsampled vertex set (tensors, float32)."""

    vertices: torch.Tensor  # [T, M, 3] clip coordinates
    contact: torch.Tensor  # [T, M]
    class_cost: torch.Tensor  # [T, M, C] -log p(class) relative to the most expected class, per contact
    weights: torch.Tensor  # [T] keyframe weights, mean 1
    vertex_weights: torch.Tensor  # [M] how many vertices of the full set each one stands for

    def select(self, frames: np.ndarray, frame_weights: np.ndarray, spread: int, contacts: int) -> ObjectiveTerms:
        """A subset of frames (carrying ``frame_weights``) and of vertices: the first ``contacts`` vertices
        in contact in one of those frames and the first ``spread`` of the others (the sample is in
        farthest-point order, so any prefix covers its region), weighted to stand for all of them."""
        f = torch.as_tensor(frames)
        in_contact = self.contact[f].amax(dim=0) > 0.05
        vertex_weights = torch.ones(len(self.vertex_weights))
        kept = []
        for group, limit in ((torch.nonzero(in_contact)[:, 0], contacts), (torch.nonzero(~in_contact)[:, 0], spread)):
            chosen = group[:limit]
            if len(chosen):
                vertex_weights[chosen] = len(group) / len(chosen)
            kept.append(chosen)
        v = torch.sort(torch.cat(kept)).values
        return ObjectiveTerms(
            vertices=self.vertices[f][:, v],
            contact=self.contact[f][:, v],
            class_cost=self.class_cost[f][:, v],
            weights=torch.as_tensor(frame_weights, dtype=torch.float32),
            vertex_weights=vertex_weights[v],
        )


def make_terms(
    vertices: np.ndarray, contact: np.ndarray, class_probs: np.ndarray, weights: np.ndarray
) -> ObjectiveTerms:
    """Objective inputs from the sampled body [T, M, 3], contact [T, M], classes [T, M, C], weights [T]."""
    weights = np.asarray(weights, np.float64)
    if weights.sum() <= 0:
        raise ValueError("keyframe weights are all zero")
    peak = class_probs.max(axis=-1, keepdims=True)
    relative = np.where(peak > 0, class_probs / np.maximum(peak, 1e-12), 1.0)
    class_cost = -np.log(np.maximum(relative, LOG_FLOOR))
    return ObjectiveTerms(
        vertices=torch.as_tensor(vertices, dtype=torch.float32),
        contact=torch.as_tensor(contact, dtype=torch.float32),
        class_cost=torch.as_tensor(class_cost, dtype=torch.float32),
        weights=torch.as_tensor(weights / weights.mean(), dtype=torch.float32),
        vertex_weights=torch.ones(vertices.shape[1]),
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
    """L_afford + L_pen per frame from per-vertex sdf [..., T, M] and semantic cost [..., T, M]."""
    contact = terms.contact
    per_vertex = (
        W_CONTACT * contact * robust_square(sdf)
        + W_SEM * contact * class_cost_at_scene
        + W_PEN * (1 - contact) * torch.relu(-sdf)
    )
    return (per_vertex * terms.vertex_weights).sum(dim=-1)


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
    return (frame_losses(sdf, class_cost, terms) * terms.weights).sum(dim=-1)


def energy_nearest(field: SceneField, terms: ObjectiveTerms, points: torch.Tensor) -> torch.Tensor:
    """E from already placed points [B, T, M, 3] with nearest-cell lookups (no gradient)."""
    sdf, classes = field.sdf_nearest(points)
    cost = terms.class_cost.expand(points.shape[0], *terms.class_cost.shape)
    class_cost = torch.gather(cost, -1, classes[..., None])[..., 0]
    return (frame_losses(sdf, class_cost, terms) * terms.weights).sum(dim=-1)
