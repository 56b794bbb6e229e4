"""Variants of the validation rooms as designers' files come (issue 24), written to paak/resources/rooms/.

Run: .venv/bin/python scripts/build_room_variants.py   (deterministic; after scripts/build_rooms.py)

Each variant takes one room of scripts/build_rooms.py and changes what the grids and the search must not
care about: its floor tiles replaced by one slab of a round thickness (10, 20, 5, 2 cm: what modelling tools
make, which puts the slab's top on or near grid nodes), the room raised, turned about z, mirrored (faces
turned over, as a modelling tool applies a negative scale), written in centimetres as an OBJ (loaded with
``scale`` 0.01), or its seats stretched to another height. The cases in paak/resources/validation/cases.json
that name a variant give its ``scale``; paak/resources/rooms/README.md lists the variants.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scene_builder import ROOT, top_surface

from paak.classes import CLASS_INDEX, FLOOR_CLASSES
from paak.io.gltf_export import ExportMesh, ExportPrimitive, export_glb, scene_export_meshes
from paak.io.scenes import load_scene_mesh

ROOMS = ROOT / "paak" / "resources" / "rooms"
SLAB_COLOUR = (0.62, 0.55, 0.47, 1.0)
SEATS = ("chair", "stool", "sofa")


@dataclass(frozen=True)
class Variant:
    """How a variant differs from its source room."""

    source: str
    slab: float  # the floor slab's thickness (metres); its top stays at the room's floor top
    lift: float = 0.0  # metres the whole room is raised
    yaw_deg: float = 0.0  # turned about z (about the room's centre)
    mirror: bool = False  # mirrored in x (faces turned over)
    unit: float = 1.0  # written in units of this many metres (0.01: centimetres, an OBJ)
    seat_height: float | None = None  # every seat stretched in z to this seat height (metres)


VARIANTS = {
    "living_slab10": Variant("living", 0.10),
    "bedroom_slab20_raised": Variant("bedroom", 0.20, lift=0.8),
    "kitchen_slab5_lifted": Variant("kitchen", 0.05, lift=0.013),
    "dining_turned_mirrored_cm": Variant("dining", 0.10, yaw_deg=37.0, mirror=True, unit=0.01),
    "office_seats48": Variant("office", 0.10, seat_height=0.48),
    "living_turned_cm": Variant("living", 0.02, yaw_deg=-110.0, unit=0.01),
}


def build(name: str, variant: Variant) -> Path:
    """Write one variant; returns its path."""
    mesh = load_scene_mesh(ROOMS / f"{variant.source}.glb")
    floor_ids = [CLASS_INDEX[c] for c in FLOOR_CLASSES]
    meshes = [m for m, c in zip(scene_export_meshes(mesh), mesh.object_classes, strict=True) if c not in floor_ids]
    seats = {mesh.object_names[o] for o, c in enumerate(mesh.object_classes)
             if c in [CLASS_INDEX[s] for s in SEATS]}
    if variant.seat_height is not None:
        meshes = [_stretched(m, variant.seat_height) if m.name in seats else m for m in meshes]
    on_floor = np.isin(mesh.face_class, floor_ids)
    floor = mesh.vertices[mesh.faces[on_floor].reshape(-1)].astype(np.float64)
    low, high = floor.min(axis=0), floor.max(axis=0)
    meshes.append(ExportMesh("floor_slab", [_slab(low[:2], high[:2], high[2], variant.slab)]))
    centre = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, 0.0])
    meshes = [_moved(m, variant, centre) for m in meshes]
    if variant.unit == 1.0:
        path = ROOMS / f"{name}.glb"
        export_glb(path, meshes, [])
    else:
        path = ROOMS / f"{name}.obj"
        _write_obj(path, meshes, variant.unit)
    return path


def _stretched(mesh: ExportMesh, seat_height: float) -> ExportMesh:
    """A seat stretched in z about its base so that its seat (the largest surface seen from above) is at
    ``seat_height``."""
    vertices = np.concatenate([p.vertices for p in mesh.primitives]).astype(np.float64)
    offsets = np.cumsum([0] + [len(p.vertices) for p in mesh.primitives])
    faces = np.concatenate([p.faces + o for p, o in zip(mesh.primitives, offsets, strict=False)])
    base = vertices[:, 2].min()
    factor = (seat_height - base) / (top_surface(vertices, faces) - base)
    return ExportMesh(mesh.name, [ExportPrimitive(np.column_stack([p.vertices[:, :2], base + (p.vertices[:, 2] - base)
                                                                   * factor]), p.faces, p.colour, p.material)
                                  for p in mesh.primitives])


def _slab(low: np.ndarray, high: np.ndarray, top: float, thickness: float) -> ExportPrimitive:
    """A box from the floor's xy bounds, ``thickness`` deep under ``top``, outward faces."""
    x = np.array([low[0], high[0]])
    y = np.array([low[1], high[1]])
    z = np.array([top - thickness, top])
    corners = np.array([[x[i], y[j], z[k]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))])
    return ExportPrimitive(corners, faces, SLAB_COLOUR, "floor_slab")


def _moved(mesh: ExportMesh, variant: Variant, centre: np.ndarray) -> ExportMesh:
    """Turned about ``centre``'s vertical, mirrored in x (faces turned over), lifted."""
    angle = math.radians(variant.yaw_deg)
    turn = np.array([[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0], [0, 0, 1.0]])
    if variant.mirror:
        turn = turn @ np.diag([-1.0, 1.0, 1.0])
    primitives = []
    for p in mesh.primitives:
        vertices = (p.vertices.astype(np.float64) - centre) @ turn.T + centre + [0.0, 0.0, variant.lift]
        faces = p.faces[:, ::-1] if variant.mirror else p.faces
        primitives.append(ExportPrimitive(vertices, faces, p.colour, p.material))
    return ExportMesh(mesh.name, primitives)


def _write_obj(path: Path, meshes: list[ExportMesh], unit: float) -> None:
    """The meshes as a Wavefront OBJ in units of ``unit`` metres, z up, one object each."""
    lines = [f"# {path.name}: paak scripts/build_room_variants.py, units of {unit} m, z up"]
    offset = 1
    for mesh in meshes:
        lines.append(f"o {mesh.name}")
        for p in mesh.primitives:
            lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in (p.vertices / unit).tolist()]
            lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in p.faces.tolist()]
            offset += len(p.vertices)
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    for name, variant in VARIANTS.items():
        print(build(name, variant))


if __name__ == "__main__":
    main()
