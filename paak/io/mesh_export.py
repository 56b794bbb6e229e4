"""A scene's triangles written as OBJ (an object per scene object) or as one PLY mesh, y or z up, in any unit.

These are the files designers bring (Blender's OBJ is y up, scans are one mesh, Maya works in centimetres); the
validation builds its variants of the named rooms with them (issue 25). Written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paak.io.atomic import write_atomic
from paak.io.orientation import UP_TO_WORLD
from paak.io.scene_mesh import SceneMesh


def file_coordinates(mesh: SceneMesh, up: str, unit: float) -> np.ndarray:
    """[V, 3] float64 vertices in a file's frame: world (z up, metres) turned to ``up`` and divided by ``unit``."""
    return mesh.vertices.astype(np.float64) @ UP_TO_WORLD[up] / unit  # row vectors: the inverse rotation


def write_obj(path: str | Path, mesh: SceneMesh, up: str = "y", unit: float = 1.0,
              names: list[str] | None = None) -> None:
    """Every object as an 'o' block of its own vertices and triangles (``names`` replaces the object names)."""
    names = names if names is not None else mesh.object_names
    points = file_coordinates(mesh, up, unit)
    lines, offset = [], 1
    for index, name in enumerate(names):
        faces = mesh.object_faces(index)
        used, local = np.unique(faces, return_inverse=True)
        lines.append(f"o {name}")
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in points[used].tolist()]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in local.reshape(-1, 3).tolist()]
        offset += len(used)
    text = ("\n".join(lines) + "\n").encode()
    write_atomic(path, lambda out: out.write(text))


def write_ply(path: str | Path, mesh: SceneMesh, up: str = "y", unit: float = 1.0) -> None:
    """The whole scene as one binary PLY mesh with no objects and no labels, as a scanning app writes a room."""
    points = file_coordinates(mesh, up, unit).astype("<f4")
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(mesh.faces)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    rows = np.zeros(len(mesh.faces), [("n", "u1"), ("v", "<i4", (3,))])
    rows["n"], rows["v"] = 3, mesh.faces
    write_atomic(path, lambda out: out.write(header + points.tobytes() + rows.tobytes()))
