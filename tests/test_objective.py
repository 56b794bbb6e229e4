"""The placement objective's lookups on the demo room's grids: the trilinear gradient, the scoring lattice."""

import numpy as np
import pytest
import torch

from paak.pipeline import DEMO_SCENE, RESOURCES, prepare_clip
from paak.placement.objective import (
    SceneField,
    energy_on_lattice,
    frame_losses,
    lattice_body,
    make_terms,
    rotation_z,
)
from paak.scene import load_scene


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEMO_SCENE)


@pytest.fixture(scope="module")
def field(scene):
    return SceneField(scene)


def nearest_cell_energy(scene, terms, rotation, translation):
    """E by looking up each placed point's nearest cell one at a time (numpy), the sdf far beyond the grid."""
    points = np.einsum("bij,tmj->btmi", rotation.numpy(), terms.vertices.numpy()) + translation.numpy()[:, None, None]
    cell = np.rint((points - scene.origin) / scene.cell).astype(int)
    inside = ((cell >= 0) & (cell < scene.shape)).all(axis=-1)
    cell = np.clip(cell, 0, np.array(scene.shape) - 1)
    sdf = np.where(inside, scene.sdf[cell[..., 0], cell[..., 1], cell[..., 2]], np.abs(scene.sdf).max())
    classes = scene.classes[cell[..., 0], cell[..., 1], cell[..., 2]][..., terms.carriers.numpy()]
    cost = np.take_along_axis(np.broadcast_to(terms.class_cost.numpy(), (*classes.shape, terms.class_cost.shape[-1])),
                              classes[..., None].astype(int), axis=-1)[..., 0]
    return frame_losses(torch.as_tensor(sdf, dtype=torch.float32), torch.as_tensor(cost), terms)


def test_the_lookups_gradient_is_the_derivative_of_its_values(field):
    rng = np.random.default_rng(3)
    lo = field.origin.numpy()
    hi = lo + field.cell * (field.shape.numpy() - 1)
    # near the furniture and walls, where the sdf and the classes change, and some beyond the grid
    points = torch.as_tensor(rng.uniform(lo - 0.1, hi + 0.1, (1, 4000, 3)), dtype=torch.float32)
    cost = torch.as_tensor(rng.uniform(0, 5, (1, 4000, int(field.classes.max()) + 1)), dtype=torch.float32)
    tracked = points.clone().requires_grad_(True)
    (field.distance(tracked).sum() + field.semantic(tracked, cost).sum()).backward()
    step = 2e-4  # metres; the lookup is a polynomial within a cell, so skip points this close to a cell face
    u = ((points - field.origin) / field.cell)[0]
    interior = ((u - torch.floor(u) > step / field.cell) & (torch.ceil(u) - u > step / field.cell)).all(-1)
    inside = ((u > 0) & (u < field.shape - 1)).all(-1)
    assert interior.sum() > 3000 and (~inside).sum() > 100
    for axis in range(3):
        shift = torch.zeros(3)
        shift[axis] = step
        ahead, behind = points + shift, points - shift
        numeric = ((field.distance(ahead) - field.distance(behind)
                    + field.semantic(ahead, cost) - field.semantic(behind, cost)) / (2 * step))[0]
        analytic = tracked.grad[0, :, axis]
        assert torch.allclose(analytic[interior], numeric[interior], rtol=1e-2, atol=0.05)
    assert (tracked.grad[0, ~inside] != 0).any()  # semantic costs still steer a point beyond the grid
    assert analytic[interior & inside].abs().max() > 1.0


def test_scoring_on_the_lattice_equals_nearest_cell_lookups(scene, field):
    prepared = prepare_clip(RESOURCES / "clips" / "sit_down.npz")
    body, interactions = prepared.body, prepared.interactions
    frames = np.arange(0, body.num_frames, 10)
    terms = make_terms(body.sampled_vertices[frames], interactions.contact[frames],
                       interactions.contact_gap[frames], interactions.class_probs[frames], np.ones(len(frames)))
    assert (terms.contact > 0).any(dim=0).all() and len(terms.carriers) < terms.vertices.shape[1] / 2
    rng = np.random.default_rng(5)
    yaws = torch.as_tensor(np.radians([0.0, 30.0, 135.0]), dtype=torch.float32)
    yaw_index = torch.as_tensor(rng.integers(0, 3, 200))
    # over the room and across the grid's edges, where part of the body is beyond the grid
    columns = torch.as_tensor(rng.integers(-40, field.shape[:2].numpy() + 40, (200, 2)))
    heights = torch.as_tensor(rng.uniform(-0.1, 0.4, (200, 1)), dtype=torch.float32)  # some below the grid
    translation = torch.cat([field.origin[:2] + field.cell * columns.to(torch.float32), heights], dim=1)
    rotation = rotation_z(yaws[yaw_index])
    body_cells = lattice_body(field, terms, yaws)
    fast = energy_on_lattice(field, terms, body_cells, yaw_index, columns, rotation, translation)
    slow = nearest_cell_energy(scene, terms, rotation, translation)
    assert torch.allclose(fast, slow, rtol=1e-5)
    beyond = ~((columns + body_cells.low[yaw_index] >= 0)
               & (columns + body_cells.high[yaw_index] < field.shape[:2])).all(-1)
    assert 20 < beyond.sum() < 180
    assert fast.std() > 1.0  # the candidates differ: some put the body through furniture


def test_adam_on_selected_rows_goes_on_as_if_it_had_never_had_the_others():
    from paak.placement.adam import Adam

    target = torch.tensor([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0], [2.0, 2.0, 2.0], [-1.0, 0.0, 4.0]])

    def run(steps: int, select_at: int | None = None) -> torch.Tensor:
        optimiser = Adam([torch.zeros(4, 3, requires_grad=True)], lr=0.05)
        rows = torch.arange(4)
        for step in range(steps):
            if step == select_at:
                rows = torch.tensor([2, 0])
                optimiser.select(rows)
            optimiser.zero_grad()
            ((optimiser.parameters[0] - target[rows]) ** 4).sum().backward()
            optimiser.step()
        return optimiser.parameters[0].detach()

    assert torch.allclose(run(30, select_at=12), run(30)[[2, 0]])
    assert not torch.allclose(run(30, select_at=12), run(12)[[2, 0]])
