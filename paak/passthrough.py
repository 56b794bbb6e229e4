"""Bones through scene surfaces, tested exactly on the scene's triangles (design 4.5, ``pass_through``).

A bone passes through when it crosses a scene triangle and reaches at least ``PASS_MARGIN`` past it on
both sides: a shin through a chair's backrest, a forearm through an armrest, a thigh through a bed frame.
The grids cannot see a 2 cm board at 2 cm cells reliably, so this test crosses the bones with the triangles
themselves: each bone's inner part (``PASS_MARGIN`` in from both ends) against the triangles whose boxes meet its
box, by Moller and Trumbore's segment-triangle test in float64. In numpy rather than Open3D's ray casts: a few
thousand bones against a room's few thousand triangles take milliseconds, and importing Open3D for it took 0.5 s
of every ``paak place`` (issue 27).

A bone wholly inside a wall crosses none of its faces: a body standing in a thick wall or in the corner where
two walls meet passed for clear (issue 24). So a bone also passes through when a point of it (an end or the
middle) lies more than ``PASS_MARGIN`` inside a wall, column or beam (libigl's winding number of that object).
"""

from __future__ import annotations

import igl
import numpy as np

from paak.body.bones import bone_segments
from paak.classes import CLASS_INDEX
from paak.io.scene_mesh import SceneMesh
from paak.winding import WindingObjects

PASS_MARGIN = 0.025  # metres a bone must reach past a surface on both sides
SOLID_ARCHITECTURE = ("wall", "column", "beam")  # a bone inside one of these is through it

TRIANGLE_BLOCK = 2048  # triangles tested against all segments at a time: [segments, block] temporaries
PARALLEL = 1e-12  # |det| / (|d| |e1| |e2|) below this: a segment in the triangle's plane, which crosses nothing


def segments_through(mesh: SceneMesh, starts: np.ndarray, ends: np.ndarray, margin: float = PASS_MARGIN) -> np.ndarray:
    """Whether each segment (starts, ends [N, 3] world) crosses a triangle with ``margin`` to spare at both ends."""
    starts = np.asarray(starts, np.float64).reshape(-1, 3)
    ends = np.asarray(ends, np.float64).reshape(-1, 3)
    direction = ends - starts
    length = np.linalg.norm(direction, axis=1)
    through = np.zeros(len(starts), bool)
    long_enough = np.flatnonzero(length > 2 * margin)
    if len(long_enough) == 0 or len(mesh.faces) == 0:
        return through
    inset = margin * direction[long_enough] / length[long_enough, None]
    corners = mesh.vertices.astype(np.float64)[mesh.faces]
    through[long_enough] = segments_cross_triangles(starts[long_enough] + inset, ends[long_enough] - inset, corners)
    return through


def segments_cross_triangles(starts: np.ndarray, ends: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """[N] whether each segment (starts, ends [N, 3]) meets one of the triangles (corners [F, 3, 3]), ends and
    edges included; a segment lying in a triangle's plane meets nothing."""
    low, high = np.minimum(starts, ends), np.maximum(starts, ends)
    triangle_low, triangle_high = corners.min(axis=1), corners.max(axis=1)
    near = np.all((triangle_low <= high.max(axis=0)) & (triangle_high >= low.min(axis=0)), axis=1)
    corners, triangle_low, triangle_high = corners[near], triangle_low[near], triangle_high[near]
    crosses = np.zeros(len(starts), bool)
    for first in range(0, len(corners), TRIANGLE_BLOCK):
        block = slice(first, first + TRIANGLE_BLOCK)
        overlap = np.ones((len(starts), len(corners[block])), bool)
        for axis in range(3):
            overlap &= triangle_low[None, block, axis] <= high[:, None, axis]
            overlap &= triangle_high[None, block, axis] >= low[:, None, axis]
        segment, triangle = np.nonzero(overlap)
        met = _meets(starts[segment], ends[segment], corners[block][triangle])
        crosses[segment[met]] = True
    return crosses


def _meets(starts: np.ndarray, ends: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """[P] Moller-Trumbore for pairs of a segment (starts, ends [P, 3]) and a triangle (corners [P, 3, 3])."""
    direction = ends - starts
    edge1, edge2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    p = np.cross(direction, edge2)
    det = np.sum(edge1 * p, axis=1)
    scale = np.linalg.norm(direction, axis=1) * np.linalg.norm(edge1, axis=1) * np.linalg.norm(edge2, axis=1)
    upright = np.abs(det) > PARALLEL * scale
    det = np.where(upright, det, 1.0)
    offset = starts - corners[:, 0]
    u = np.sum(offset * p, axis=1) / det
    q = np.cross(offset, edge1)
    v = np.sum(direction * q, axis=1) / det
    t = np.sum(edge2 * q, axis=1) / det
    return upright & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def segments_inside_walls(mesh: SceneMesh, starts: np.ndarray, ends: np.ndarray,
                          margin: float = PASS_MARGIN) -> np.ndarray:
    """Whether each segment (starts, ends [N, 3] world) has an end or its middle more than ``margin`` inside a wall,
    column or beam."""
    starts, ends = np.asarray(starts, np.float64).reshape(-1, 3), np.asarray(ends, np.float64).reshape(-1, 3)
    walls = np.flatnonzero(np.isin(mesh.object_classes, [CLASS_INDEX[name] for name in SOLID_ARCHITECTURE]))
    inside = np.zeros(len(starts), bool)
    if not len(walls) or not len(starts):
        return inside
    points = np.concatenate([starts, (starts + ends) / 2, ends])
    within = np.flatnonzero(WindingObjects(mesh, walls).inside(points))
    if len(within):
        faces = mesh.faces[np.isin(mesh.face_object, walls)]
        squared = igl.point_mesh_squared_distance(points[within], mesh.vertices.astype(np.float64), faces)[0]
        deep = within[squared > margin * margin]
        inside[deep % len(starts)] = True
    return inside


def pass_through_frames(mesh: SceneMesh, joints: np.ndarray) -> np.ndarray:
    """[T] whether any bone of the posed skeleton (joints [T, 22, 3], world) passes through a surface or lies in a
    wall."""
    starts, ends = bone_segments(np.asarray(joints))
    frames, bones = starts.shape[:2]
    starts, ends = starts.reshape(-1, 3), ends.reshape(-1, 3)
    through = segments_through(mesh, starts, ends) | segments_inside_walls(mesh, starts, ends)
    return np.asarray(through.reshape(frames, bones).any(axis=1))
