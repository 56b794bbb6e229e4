"""Bones through scene surfaces, tested exactly on the scene's triangles (design 4.5, ``pass_through``).

A bone passes through when it crosses a scene triangle and reaches at least ``PASS_MARGIN`` past it on
both sides: a shin through a chair's backrest, a forearm through an armrest, a thigh through a bed frame.
The grids cannot see a 2 cm board at 2 cm cells reliably, so this test casts rays along the bones
against the triangles themselves (Open3D, imported on first use without its unused parts: about 1 s).

A bone wholly inside a wall crosses none of its faces: a body standing in a thick wall or in the corner where
two walls meet passed for clear (issue 24). So a bone also passes through when a point of it (an end or the
middle) lies more than ``PASS_MARGIN`` inside a wall, column or beam (libigl's winding number of that object).
"""

from __future__ import annotations

from typing import Any

import igl
import numpy as np

from paak.body.bones import bone_segments
from paak.classes import CLASS_INDEX
from paak.io.scenes import SceneMesh
from paak.open3d_import import import_open3d
from paak.winding import WindingObjects

PASS_MARGIN = 0.025  # metres a bone must reach past a surface on both sides
SOLID_ARCHITECTURE = ("wall", "column", "beam")  # a bone inside one of these is through it

_raycasters: dict[str, Any] = {}  # mesh digest -> Open3D RaycastingScene


def _raycaster(mesh: SceneMesh) -> Any:  # an Open3D RaycastingScene (Open3D has no type stubs)
    """Open3D's ray queries over the scene's triangles, kept per mesh (one scene at a time in practice)."""
    key = mesh.digest
    if key not in _raycasters:
        import_open3d()
        import open3d as o3d

        raycaster = o3d.t.geometry.RaycastingScene()
        raycaster.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        _raycasters.clear()
        _raycasters[key] = raycaster
    return _raycasters[key]


def segments_through(mesh: SceneMesh, starts: np.ndarray, ends: np.ndarray, margin: float = PASS_MARGIN) -> np.ndarray:
    """Whether each segment (starts, ends [N, 3] world) crosses a triangle with ``margin`` to spare at both ends."""
    import_open3d()
    import open3d as o3d

    starts = np.asarray(starts, np.float64).reshape(-1, 3)
    direction = np.asarray(ends, np.float64).reshape(-1, 3) - starts
    length = np.linalg.norm(direction, axis=1)
    through = np.zeros(len(starts), bool)
    long_enough = np.flatnonzero(length > 2 * margin)
    if len(long_enough) == 0 or len(mesh.faces) == 0:
        return through
    unit = direction[long_enough] / length[long_enough, None]
    rays = np.concatenate([starts[long_enough], unit], axis=1).astype(np.float32)
    hits = _raycaster(mesh).list_intersections(o3d.core.Tensor(rays))
    ray = hits["ray_ids"].numpy().astype(np.int64)
    t = hits["t_hit"].numpy()
    inner = (t >= margin) & (t <= length[long_enough][ray] - margin)
    through[long_enough[np.unique(ray[inner])]] = True
    return through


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
