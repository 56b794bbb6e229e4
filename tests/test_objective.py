"""The placement objective on the demo room's grids: the trilinear gradient, E's gradient against torch's autograd,
the scoring lattice."""

import dataclasses

import numpy as np
import pytest
import torch

from paak.body.bones import body_bone_radii, bone_fractions, bone_points, rest_joints
from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip
from paak.placement import objective
from paak.placement.objective import (
    SceneField,
    energy,
    energy_and_gradient,
    energy_on_lattice,
    frame_losses,
    lattice_body,
    make_terms,
    turn_points,
)
from paak.placement.obstacles import body_spheres
from paak.placement.search import with_obstacle_field
from paak.scene import load_scene

SEATED = (np.array([3.03, 3.94, 0.0]), np.radians(270.6))  # sit_down on the demo sofa (its uniform placement)


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEMO_SCENE)


@pytest.fixture(scope="module")
def field(scene):
    return SceneField(scene)


@pytest.fixture(scope="module")
def sit_down():
    return prepare_clip(RESOURCES / "clips" / "sit_down.npz")


def nearest_cell_energy(scene, terms, yaw, translation):
    """E by looking up each placed point's nearest cell one at a time, the sdf far beyond the grid."""
    points = turn_points(terms.vertices, yaw) + translation[:, None, None]
    cell = np.rint((points - scene.origin) / scene.cell).astype(int)
    inside = ((cell >= 0) & (cell < scene.shape)).all(axis=-1)
    cell = np.clip(cell, 0, np.array(scene.shape) - 1)
    sdf = np.where(inside, scene.sdf[cell[..., 0], cell[..., 1], cell[..., 2]], np.abs(scene.sdf).max())
    classes = scene.classes[cell[..., 0], cell[..., 1], cell[..., 2]][..., terms.carriers]
    cost = np.take_along_axis(np.broadcast_to(terms.class_cost, (*classes.shape, terms.class_cost.shape[-1])),
                              classes[..., None].astype(int), axis=-1)[..., 0]
    return frame_losses(sdf.astype(np.float32), cost, terms)


def test_the_lookups_gradient_is_the_derivative_of_its_values(field):
    rng = np.random.default_rng(3)
    lo = field.origin
    hi = lo + field.cell * (field.shape - 1)
    # near the furniture and walls, where the sdf and the classes change, and some beyond the grid
    points = rng.uniform(lo - 0.1, hi + 0.1, (1, 4000, 3)).astype(np.float32)
    cost = rng.uniform(0, 5, (1, 4000, int(field.classes.max()) + 1)).astype(np.float32)
    analytic = field.distance_and_gradient(points)[1][0] + field.semantic_and_gradient(points, cost)[1][0]
    step = 2e-4  # metres; the lookup is a polynomial within a cell, so skip points this close to a cell face
    u = ((points - field.origin) / field.cell)[0]
    interior = ((u - np.floor(u) > step / field.cell) & (np.ceil(u) - u > step / field.cell)).all(-1)
    inside = ((u > 0) & (u < field.shape - 1)).all(-1)
    assert interior.sum() > 3000 and (~inside).sum() > 100
    for axis in range(3):
        shift = np.zeros(3, np.float32)
        shift[axis] = step
        ahead, behind = points + shift, points - shift
        numeric = ((field.distance(ahead) - field.distance(behind)
                    + field.semantic(ahead, cost) - field.semantic(behind, cost)) / (2 * step))[0]
        assert np.allclose(analytic[interior, axis], numeric[interior], rtol=1e-2, atol=0.05)
    assert (analytic[~inside] != 0).any()  # semantic costs still steer a point beyond the grid
    assert np.abs(analytic[interior & inside]).max() > 1.0


class _Looked(torch.autograd.Function):
    """A numpy lookup (values and gradient by the points) as a torch function of the points."""

    @staticmethod
    def forward(ctx, points, lookup):
        values, gradient = lookup(points.detach().numpy())
        ctx.save_for_backward(torch.from_numpy(np.asarray(gradient, np.float64)))
        return torch.from_numpy(np.asarray(values, np.float64))

    @staticmethod
    def backward(ctx, grad_values):
        (gradient,) = ctx.saved_tensors
        return grad_values[..., None] * gradient, None


def torch_energy(field, terms, translation, yaw):
    """E written out in torch (float64), the grids' lookups through ``_Looked``: autograd's gradient by the
    translation and the yaw is the reference for ``energy_and_gradient``'s closed form."""
    t = {f.name: torch.from_numpy(np.asarray(getattr(terms, f.name)))
         for f in dataclasses.fields(terms) if f.name != "obstacle_field"}
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(yaw), torch.ones_like(yaw)
    rotation = torch.stack([c, -s, zero, s, c, zero, zero, zero, one], dim=-1).reshape(-1, 3, 3)
    points = torch.einsum("bij,tmj->btmi", rotation, t["vertices"]) + translation[:, None, None]
    sdf = _Looked.apply(points, field.distance_and_gradient)
    cost = _Looked.apply(points[..., t["carriers"], :], lambda p: field.semantic_and_gradient(p, terms.class_cost))
    gap = sdf[..., t["carriers"]] - t["gap"]
    robust = gap**2 * objective.CONTACT_SCALE**2 / (gap**2 + objective.CONTACT_SCALE**2)
    afford = objective.W_CONTACT * t["contact"] * robust + objective.W_SEM * t["contact"] * cost
    intrusion = torch.relu(t["clearance"] - sdf)
    collision = t["collision_scale"] * (intrusion + intrusion**2 / objective.DEEP_INTRUSION)
    per_frame = ((afford * t["vertex_weights"][t["carriers"]]).sum(-1) * t["weights"]
                 + (collision * t["vertex_weights"]).sum(-1) * t["collision_weights"])
    centres = torch.einsum("bij,tsj->tbsi", rotation, t["spheres"]) + translation[None, :, None]
    distance = _Looked.apply(centres, terms.obstacle_field.trilinear)
    overlap = torch.relu(t["sphere_radii"] + objective.ACTOR_CLEARANCE - distance)
    actors = ((overlap + overlap**2 / objective.DEEP_INTRUSION).sum(-1) * t["actor_weights"][:, None]).sum(0)
    return per_frame.sum(-1) + objective.W_ACTOR * actors


def test_the_energys_gradient_is_torchs_autograd_gradient(field, sit_down):
    """The refinement's closed-form gradient by (x, y, z, yaw), with another actor's spheres beside the body and
    every term active, equals torch's autograd through the same E to 1e-6 (in float64 on both sides)."""
    body, interactions = sit_down.body, sit_down.interactions
    frames = np.arange(0, body.num_frames, 6)
    bone, fraction = bone_fractions(rest_joints(body))
    spheres = body_spheres(body)
    spheres = dataclasses.replace(spheres, centres=spheres.centres[frames], pelvis=spheres.pelvis[frames])
    other = (turn_points(spheres.centres, np.array([SEATED[1]]))[0] + SEATED[0] + [0.3, 0.2, 0.0]).astype(np.float32)
    terms = make_terms(body.sampled_vertices[frames], interactions.contact[frames], interactions.contact_gap[frames],
                       interactions.class_probs[frames], np.linspace(0.2, 2.0, len(frames)),
                       bone_points(body.joints, bone, fraction)[frames], body_bone_radii(body)[bone], spheres,
                       (other, spheres.radii))
    terms = with_obstacle_field(terms)
    wide = dataclasses.replace(terms, **{f.name: getattr(terms, f.name).astype(np.float64)
                                         for f in dataclasses.fields(terms)
                                         if isinstance(getattr(terms, f.name), np.ndarray)
                                         and getattr(terms, f.name).dtype == np.float32})
    rng = np.random.default_rng(7)
    translation = SEATED[0] + rng.normal(0.0, 0.04, (6, 3)) * [1, 1, 0.5]
    yaw = SEATED[1] + rng.normal(0.0, 0.1, 6)
    value, by_translation, by_yaw = energy_and_gradient(field, wide, translation, yaw)
    tracked_t = torch.tensor(translation, requires_grad=True)
    tracked_yaw = torch.tensor(yaw, requires_grad=True)
    reference = torch_energy(field, wide, tracked_t, tracked_yaw)
    reference.sum().backward()
    assert np.allclose(value, reference.detach().numpy(), rtol=1e-9)
    scale = np.abs(by_translation).max()
    assert np.abs(by_translation - tracked_t.grad.numpy()).max() <= 1e-6 * scale
    assert np.abs(by_yaw - tracked_yaw.grad.numpy()).max() <= 1e-6 * np.abs(by_yaw).max()
    # every part of E takes part: contacts, collisions, the other actor, and the gradient is not small
    overlap, _ = objective.actor_overlap(wide, yaw, translation)
    assert (overlap > 0).all() and scale > 100 and np.abs(by_yaw).min() > 1.0
    # the float32 objective the search runs is the same E
    assert np.allclose(energy_and_gradient(field, terms, translation.astype(np.float32), yaw.astype(np.float32))[0],
                       value, rtol=1e-4)


def test_scoring_on_the_lattice_equals_nearest_cell_lookups(scene, field, sit_down):
    body, interactions = sit_down.body, sit_down.interactions
    frames = np.arange(0, body.num_frames, 10)
    terms = make_terms(body.sampled_vertices[frames], interactions.contact[frames],
                       interactions.contact_gap[frames], interactions.class_probs[frames], np.ones(len(frames)))
    assert (terms.contact > 0).any(axis=0).all() and len(terms.carriers) < terms.vertices.shape[1] / 2
    rng = np.random.default_rng(5)
    yaws = np.radians([0.0, 30.0, 135.0]).astype(np.float32)
    yaw_index = rng.integers(0, 3, 200)
    # over the room and across the grid's edges, where part of the body is beyond the grid
    columns = rng.integers(-40, field.shape[:2] + 40, (200, 2))
    heights = rng.uniform(-0.1, 0.4, (200, 1)).astype(np.float32)  # some below the grid
    translation = np.concatenate([field.origin[:2] + field.cell * columns.astype(np.float32), heights], axis=1)
    body_cells = lattice_body(field, terms, yaws)
    fast = energy_on_lattice(field, terms, body_cells, yaw_index, columns, yaws[yaw_index], translation)
    slow = nearest_cell_energy(scene, terms, yaws[yaw_index], translation)
    assert np.allclose(fast, slow, rtol=1e-5)
    beyond = ~((columns + body_cells.low[yaw_index] >= 0)
               & (columns + body_cells.high[yaw_index] < field.shape[:2])).all(-1)
    assert 20 < beyond.sum() < 180
    assert fast.std() > 1.0  # the candidates differ: some put the body through furniture
    assert energy(field, terms, translation, yaws[yaw_index]).std() > 1.0


def test_adam_on_selected_rows_goes_on_as_if_it_had_never_had_the_others():
    from paak.placement.adam import Adam

    target = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0], [2.0, 2.0, 2.0], [-1.0, 0.0, 4.0]], np.float32)

    def run(steps: int, select_at: int | None = None) -> np.ndarray:
        optimiser = Adam([np.zeros((4, 3), np.float32)], lr=0.05)
        rows = np.arange(4)
        for step in range(steps):
            if step == select_at:
                rows = np.array([2, 0])
                optimiser.select(rows)
            optimiser.step([4 * (optimiser.parameters[0] - target[rows]) ** 3])
        return optimiser.parameters[0]

    assert np.allclose(run(30, select_at=12), run(30)[[2, 0]])
    assert not np.allclose(run(30, select_at=12), run(12)[[2, 0]])
