"""Inside or outside each object of a scene by libigl's generalized winding number of its own triangles: a sign
that holds for open, overlapping, non-watertight assets (docs/architecture.md, Scene)."""

from __future__ import annotations

from collections.abc import Iterable

import igl
import numpy as np

from paak.io.scene_mesh import SceneMesh
from paak.parallel import chunks, map_on_threads

WINDING_PAD = 0.05  # metres around each object's bounding box where its winding number is evaluated


class WindingObjects:
    """Each object's own triangles with its padded bounding box, for inside tests at points."""

    def __init__(self, mesh: SceneMesh, objects: Iterable[int] | None = None) -> None:
        """Every object of the mesh, or those of index in ``objects``."""
        self.vertices = mesh.vertices.astype(np.float64)
        self.objects: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for o in range(len(mesh.object_names)) if objects is None else objects:
            faces = mesh.object_faces(o)
            if len(faces):
                used = self.vertices[np.unique(faces)]
                self.objects.append((faces, used.min(axis=0) - WINDING_PAD, used.max(axis=0) + WINDING_PAD))

    def inside(self, points: np.ndarray) -> np.ndarray:
        """[N] bool: inside any object (|winding number| above a half)."""
        return self.winding(points) > 0.5

    def winding(self, points: np.ndarray) -> np.ndarray:
        """[N] the largest |winding number| of any object at each point, each object's evaluated only at the points
        within its padded box (0 where none is)."""
        by_x = np.argsort(points[:, 0], kind="stable")  # each box's points from a slice, not a test of all points
        sorted_points = points[by_x].astype(np.float64)
        starts = np.searchsorted(sorted_points[:, 0], [lo[0] for _, lo, _ in self.objects], "left")
        stops = np.searchsorted(sorted_points[:, 0], [hi[0] for _, _, hi in self.objects], "right")
        pieces = []
        for (faces, lo, hi), start, stop in zip(self.objects, starts, stops, strict=True):
            slab = sorted_points[start:stop]
            within = (slab[:, 1] >= lo[1]) & (slab[:, 1] <= hi[1]) & (slab[:, 2] >= lo[2]) & (slab[:, 2] <= hi[2])
            chosen = np.sort(by_x[start:stop][within])
            pieces += [(faces, chosen[part]) for part in chunks(len(chosen))]

        def of_object(piece: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
            faces, chosen = piece
            return np.abs(igl.fast_winding_number(self.vertices, faces, points[chosen].astype(np.float64)))

        largest = np.zeros(len(points))
        for (_, chosen), values in zip(pieces, map_on_threads(of_object, pieces), strict=True):
            largest[chosen] = np.maximum(largest[chosen], values)  # a piece's points are distinct
        return largest
