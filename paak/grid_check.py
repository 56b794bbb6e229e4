"""The grids' self-check: their values at a few thousand nodes near the surfaces against exact queries.

Run by ``paak.scene.build_scene`` after the grids are built or read from the cache (issue 24): a grid that
reads "inside" above a floor places every body wrong while every metric that reads the same grid agrees with
it. The nodes are chosen from the mesh, not from the grid (points on the triangles, area-weighted, moved up to
``CHECK_REACH`` in random directions, snapped to nodes), so a grid wrong everywhere is checked where it matters.
The truth is libigl's: exact closest-point distance over all triangles, and each object's generalized winding
number for the sign (the grids' own sign rule, evaluated at the node itself instead of copied from its
neighbours); below a floor's top the sdf is minus the depth (the grids' depth rule, ``paak.grids``). Signs are
compared only where the nearest object is closed (every edge shared by two triangles) or a floor: an open
shell's winding number varies away from it, so a sign copied from a neighbour may rightly differ from the node's
own there (distances are compared everywhere).
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np

from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.io.scene_mesh import SceneMesh
from paak.winding import WindingObjects

CHECK_NODES = 3000  # nodes near the surfaces compared with exact queries
CHECK_REACH = 0.08  # metres from a surface: within it the grids' distance is exact (docs/architecture.md)
DISTANCE_TOLERANCE = 1e-3  # metres: the planar tables and Open3D agree within 6e-6 m; corruption is far larger
SIGN_SURE = 2e-3  # metres: nearer a surface than this, either sign is right
AMBIGUOUS_WINDING = 0.1  # |winding number| within this of a half (open shells): either sign is right
MISMATCH_LIMIT = 0.001  # fraction of the checked nodes that may disagree (float rounding at a closed edge)
WELD = 1e-6  # metres: corners this close are one vertex when an object's edges are counted
FLOOR_IDS = [CLASS_INDEX[name] for name in FLOOR_CLASSES]
SEED = 20241  # the nodes checked are the same for a mesh on every run


@dataclass(frozen=True)
class GridCheck:
    """What the self-check found: how many nodes it compared, how many had the wrong sign or distance."""

    checked: int
    wrong_sign: int
    wrong_distance: int

    @property
    def passed(self) -> bool:
        """True when the mismatches are within MISMATCH_LIMIT of the checked nodes."""
        return self.wrong_sign + self.wrong_distance <= MISMATCH_LIMIT * self.checked

    def __str__(self) -> str:
        return (f"{self.wrong_sign} of {self.checked} nodes near surfaces with the wrong sign, "
                f"{self.wrong_distance} with the wrong distance")


def check_grids(mesh: SceneMesh, origin: np.ndarray, cell: float, sdf: np.ndarray, floor_top: np.ndarray,
                nodes: int = CHECK_NODES) -> GridCheck:
    """Compare the sdf grid (node (i, j, k) at origin + cell * (i, j, k)) with exact answers at ``nodes`` nodes
    near the mesh's surfaces; ``floor_top`` [X, Y] is the floor's top over each column (NaN: none)."""
    index = _nodes_near_surfaces(mesh, np.asarray(origin, np.float64), cell, sdf.shape, nodes)
    points = np.asarray(origin, np.float64) + cell * index
    vertices, faces = mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64)
    squared, nearest, _ = igl.point_mesh_squared_distance(points, vertices, faces)
    distance = np.sqrt(squared)
    closed = _closed_objects(mesh)[mesh.face_object[nearest]]
    winding = WindingObjects(mesh).winding(points)
    top = floor_top[index[:, 0], index[:, 1]].astype(np.float64)
    below = points[:, 2] < top  # NaN compares False: no floor there
    expected = np.where(winding > 0.5, -distance, distance)
    expected[below] = points[below, 2] - top[below]
    value = sdf[index[:, 0], index[:, 1], index[:, 2]].astype(np.float64)
    sure = (distance > SIGN_SURE) & (np.abs(winding - 0.5) > AMBIGUOUS_WINDING)
    # An open floor (a plane) has no inside, but above it is outside: the depth rule gives the sign below it.
    # (A node within SIGN_SURE of its column's floor top is within it of the floor too: ``distance`` leaves it out.)
    signed_sure = sure & (closed | below | np.isin(mesh.face_class[nearest], FLOOR_IDS))
    wrong_sign = signed_sure & (np.sign(value) != np.sign(expected))
    compared = sure & ~wrong_sign & ((distance < CHECK_REACH) | below)  # farther, the grids interpolate
    wrong_distance = compared & (np.abs(np.abs(value) - np.abs(expected)) > DISTANCE_TOLERANCE)
    return GridCheck(len(points), int(wrong_sign.sum()), int(wrong_distance.sum()))


def _nodes_near_surfaces(mesh: SceneMesh, origin: np.ndarray, cell: float, shape: tuple[int, ...],
                         count: int) -> np.ndarray:
    """[N, 3] distinct node indices near the triangles: area-weighted points on them, moved and snapped."""
    rng = np.random.default_rng(SEED)
    corners = mesh.vertices[mesh.faces].astype(np.float64)
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    if not area.sum() > 0:
        return np.zeros((0, 3), np.int64)
    triangle = rng.choice(len(corners), count, p=area / area.sum())
    u, v = rng.random((2, count))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    a, b, c = corners[triangle, 0], corners[triangle, 1], corners[triangle, 2]
    on_surface = a + u[:, None] * (b - a) + v[:, None] * (c - a)
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    moved = on_surface + direction * rng.uniform(0, CHECK_REACH, (count, 1))
    index = np.clip(np.rint((moved - origin) / cell).astype(np.int64), 0, np.asarray(shape) - 1)
    return np.unique(index, axis=0)


def _closed_objects(mesh: SceneMesh) -> np.ndarray:
    """[O] bool: whether each object's triangles are closed, every edge (corners welded) shared by exactly two."""
    welded = np.unique(np.rint(mesh.vertices.astype(np.float64) / WELD), axis=0, return_inverse=True)[1].reshape(-1)
    closed = np.zeros(len(mesh.object_names), bool)
    for o in range(len(mesh.object_names)):
        corners = welded[mesh.object_faces(o)]
        edges = np.sort(np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]], corners[:, [2, 0]]]), axis=1)
        if len(edges):
            closed[o] = bool(np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2))
    return closed
