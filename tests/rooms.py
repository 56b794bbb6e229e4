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


# ---------------------------------------------------------------- furnished rooms for the labels from geometry


def _boxes(parts: list[tuple[tuple[float, float, float], tuple[float, float, float]]]) -> trimesh.Trimesh:
    """One piece of furniture from boxes given as (centre, size), in its own frame (floor at z = 0)."""
    return trimesh.util.concatenate([trimesh.creation.box(extents=size, transform=trimesh.transformations
                                                          .translation_matrix(centre)) for centre, size in parts])


def _legs(width: float, depth: float, height: float) -> list:
    leg = 0.04
    return [((sx * (width / 2 - leg), sy * (depth / 2 - leg), height / 2), (leg, leg, height))
            for sx in (-1, 1) for sy in (-1, 1)]


def furniture(kind: str, seat: float = 0.45, table: float = 0.75) -> trimesh.Trimesh:
    """A chair, sofa, bed, table, cabinet, counter or stool as a designer models it, standing on z = 0."""
    top = 0.04
    if kind == "chair":
        return _boxes([*_legs(0.45, 0.45, seat - top), ((0, 0, seat - top / 2), (0.45, 0.45, top)),
                       ((0, -0.205, seat + 0.4), (0.45, 0.04, 0.8))])
    if kind == "sofa":
        return _boxes([((0, 0, (seat - 0.1) / 2), (1.8, 0.8, seat - 0.1)), ((0, 0.05, seat - 0.05), (1.8, 0.7, 0.1)),
                       ((0, -0.35, seat + 0.2), (1.8, 0.1, 0.6))])
    if kind == "bed":
        return _boxes([((0, 0, 0.25), (1.6, 2.0, 0.5)), ((0, -1.0, 0.5), (1.6, 0.06, 1.0))])
    if kind == "table":
        return _boxes([*_legs(1.2, 0.8, table - top), ((0, 0, table - top / 2), (1.2, 0.8, top))])
    if kind == "cabinet":
        return _boxes([((0, 0, 0.4), (0.9, 0.42, 0.8))])
    if kind == "counter":
        return _boxes([((0, 0, 0.45), (1.8, 0.62, 0.9))])
    if kind == "stool":
        return _boxes([*_legs(0.35, 0.35, seat - top), ((0, 0, seat - top / 2), (0.35, 0.35, top))])
    raise ValueError(kind)


FURNITURE = ("chair", "sofa", "bed", "table", "cabinet", "counter", "stool")


def furnished_room(kinds: list[str], yaws: list[float], floor_top: float = 0.0, slab: float = 0.1
                   ) -> list[tuple[str, str, trimesh.Trimesh]]:
    """(class, name, mesh) of a 7 x 6 m room: a floor slab, four walls and the furniture in a row of cells, each
    turned by its yaw about its centre; metres, z up."""
    objects = []
    floor = trimesh.creation.box(extents=(7.0, 6.0, slab))
    floor.apply_translation((0, 0, floor_top - slab / 2))
    objects.append(("floor", "floor", floor))
    for axis in (0, 1):
        for sign in (-1, 1):
            size = [7.0, 6.0, 2.6]
            centre = [0.0, 0.0, floor_top + 1.3]
            centre[1 - axis] = sign * ((6.0, 7.0)[axis] / 2 - 0.06)
            size[1 - axis] = 0.12
            wall = trimesh.creation.box(extents=size)
            wall.apply_translation(centre)
            objects.append(("wall", "wall", wall))
    for index, (kind, yaw) in enumerate(zip(kinds, yaws, strict=True)):
        piece = furniture(kind)
        piece.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
        column, row = index % 3, index // 3
        piece.apply_translation((-2.2 + 2.2 * column, -1.6 + 3.0 * row, floor_top))
        objects.append((kind, kind, piece))
    return objects


def write_scene(path: Path, objects: list[tuple[str, str, trimesh.Trimesh]], up: str, unit: float,
                names: bool) -> None:
    """The objects as an OBJ (one 'o' per object; 'Mesh.001' names unless ``names``) or, for a .ply path, one mesh
    with no objects; turned to ``up`` and in units of ``unit`` metres, as a modelling tool or a scanner writes."""
    from paak.io.orientation import UP_TO_WORLD

    turn = UP_TO_WORLD[up]
    if path.suffix == ".ply":
        merged = trimesh.util.concatenate([mesh for _, _, mesh in objects])
        trimesh.Trimesh(merged.vertices @ turn / unit, merged.faces, process=False).export(path)
        return
    lines, offset = [], 1
    for index, (_, name, mesh) in enumerate(objects):
        lines.append(f"o {name}_{index}" if names else f"o Mesh.{index:03d}")
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in (mesh.vertices @ turn / unit).tolist()]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in mesh.faces]
        offset += len(mesh.vertices)
    path.write_text("\n".join(lines) + "\n")
