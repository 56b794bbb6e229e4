"""Rooms generated for the tests: boxes and open shells in metres, written as a user's OBJ file (issue 24)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh


@dataclass
class Room:
    """A generated room: named boxes and shells in metres, with what the exact answers need."""

    floor_top: float
    floor_extent: tuple[float, float, float, float]  # x0, y0, x1, y1 of the slab
    parts: list[tuple[str, trimesh.Trimesh]] = field(default_factory=list)
    solids: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)  # centre, half extents, yaw
    shells: list[trimesh.Trimesh] = field(default_factory=list)

    def add_box(self, name: str, centre: np.ndarray, size: np.ndarray, yaw: float = 0.0, open_bottom: bool = False
                ) -> None:
        box = trimesh.creation.box(extents=size)
        if open_bottom:  # the two triangles facing down
            box.update_faces(box.face_normals[:, 2] > -0.5)
        box.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
        box.apply_translation(centre)
        self.parts.append((name, box))
        if open_bottom:
            self.shells.append(box)
        else:
            self.solids.append((np.asarray(centre, np.float64), np.asarray(size, np.float64) / 2, yaw))

    def write_obj(self, path: Path, unit: float, mirror: bool) -> None:
        """The room as an OBJ in units of ``unit`` metres, mirrored in x if asked (the winding turned over)."""
        lines, offset = [], 1
        for index, (name, mesh) in enumerate(self.parts):
            vertices = mesh.vertices * np.array([-1.0 if mirror else 1.0, 1.0, 1.0]) / unit
            lines.append(f"o {name}_{index}")
            lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
            lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in mesh.faces]
            offset += len(vertices)
        path.write_text("\n".join(lines) + "\n")

    def mirrored(self, mirror: bool) -> Room:
        """The same room mirrored in x (for the exact answers)."""
        if not mirror:
            return self
        flip = np.array([-1.0, 1.0, 1.0])
        x0, y0, x1, y1 = self.floor_extent
        room = Room(self.floor_top, (-x1, y0, -x0, y1))
        room.solids = [(centre * flip, half, -yaw) for centre, half, yaw in self.solids]
        room.shells = [trimesh.Trimesh(shell.vertices * flip, shell.faces[:, ::-1]) for shell in self.shells]
        room.parts = [(name, trimesh.Trimesh(mesh.vertices * flip, mesh.faces[:, ::-1])) for name, mesh in self.parts]
        return room


def slab_room(thickness: float) -> Room:
    """Issue 24's room: a 5.2 x 6.2 m floor slab with its top at z = 0 and four walls 10 cm thick."""
    room = Room(0.0, (-2.6, -3.1, 2.6, 3.1))
    room.add_box("floor", np.array([0.0, 0.0, -thickness / 2]), np.array([5.2, 6.2, thickness]))
    for axis in (0, 1):
        for sign in (-1, 1):
            centre, size = np.zeros(3), np.array([5.2, 6.2, 2.5])
            centre[1 - axis] = sign * (size[1 - axis] / 2 - 0.05)
            centre[2], size[1 - axis] = 1.25, 0.1
            room.add_box("wall", centre, size)
    return room
