"""Compose resources/demo/living_room.glb from the Kenney CC0 furniture (deterministic, re-runnable).

World frame z up, metres; the floor top is z = 0 and the room spans x 0..7.5, y 0..5 with a bedroom
behind a partition wall (with a doorway) at x = 4.5. Kenney models are scaled by 0.64 to metres and
face -y (glTF +z) at yaw 0; yaw turns them about z (90 = facing +x).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pygltflib

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paak.io.scenes import SceneMesh, load_scene_mesh  # noqa: E402

ASSETS = Path("/work/shared/assets/kenney-furniture")
OUT = ROOT / "resources" / "demo" / "living_room.glb"
KENNEY_TO_METRES = 0.64
FLOOR_THICKNESS = 0.0928  # floorFull is this thick in metres: it is lowered so its top is z = 0
ROOM_X, ROOM_Y, PARTITION_X = 7.5, 5.0, 4.5
WALL_OFFSET = 0.05  # wall pieces are ~9 cm thick: their centre line sits this far outside the room


@dataclass(frozen=True)
class Item:
    """One placed model: node name, Kenney asset, position of its base centre, yaw, stretch in x/y/z."""

    name: str
    asset: str
    x: float
    y: float
    yaw: float = 0.0
    z: float = 0.0
    stretch: tuple[float, float, float] = (1.0, 1.0, 1.0)


def floor_items() -> list[Item]:
    """4 x 3 floorFull tiles stretched to cover the room exactly."""
    nx, ny, tile = 4, 3, 1.856
    return [Item(f"floor_{j * nx + i}", "floorFull", (i + 0.5) * ROOM_X / nx, (j + 0.5) * ROOM_Y / ny,
                 z=-FLOOR_THICKNESS, stretch=(ROOM_X / nx / tile, ROOM_Y / ny / tile, 1.0))
            for j in range(ny) for i in range(nx)]


def wall_run(prefix: str, start: np.ndarray, direction: np.ndarray, pieces: list[tuple[str, float]],
             yaw: float) -> list[Item]:
    """Wall pieces (asset, length in metres) laid end to end from start along direction."""
    items, at = [], 0.0
    for k, (asset, length) in enumerate(pieces):
        centre = start + direction * (at + length / 2)
        items.append(Item(f"{prefix}_{k}", asset, float(centre[0]), float(centre[1]), yaw,
                          stretch=(length / 1.856, 1.0, 1.0)))
        at += length
    return items


def wall_items() -> list[Item]:
    """Outer walls (with windows) and the partition with a doorway between living room and bedroom."""
    ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    long, side = ROOM_X / 4, ROOM_Y / 3
    door, rest = 1.856, (ROOM_Y - 1.856) / 2
    return (wall_run("wall_south", np.array([0.0, -WALL_OFFSET]), ex,
                     [("wall", long), ("wallWindow", long), ("wall", long), ("wall", long)], 0.0)
            + wall_run("wall_north", np.array([0.0, ROOM_Y + WALL_OFFSET]), ex,
                       [("wall", long), ("wallWindow", long), ("wall", long), ("wall", long)], 0.0)
            + wall_run("wall_west", np.array([-WALL_OFFSET, 0.0]), ey, [("wall", side)] * 3, 90.0)
            + wall_run("wall_east", np.array([ROOM_X + WALL_OFFSET, 0.0]), ey,
                       [("wallWindow", side), ("wall", side), ("wall", side)], 90.0)
            + wall_run("wall_partition", np.array([PARTITION_X, 0.0]), ey,
                       [("wallDoorway", door), ("wall", rest), ("wall", rest)], 90.0))


FURNITURE = [
    # living room
    Item("sofa", "loungeSofa", 0.45, 3.3, 90.0),
    Item("coffee_table", "tableCoffee", 1.75, 3.3, 90.0),
    Item("armchair", "loungeChair", 3.0, 4.45, 0.0),
    Item("tv_cabinet", "cabinetTelevision", 4.15, 3.3, -90.0),
    Item("television", "televisionModern", 4.2, 3.3, -90.0, z=0.575),
    Item("dining_table", "tableCross", 1.8, 1.1, 0.0),
    Item("dining_chair_1", "chair", 1.4, 1.79, 0.0),
    Item("dining_chair_2", "chair", 2.2, 1.79, 0.0),
    Item("dining_chair_3", "chair", 1.4, 0.42, 180.0),
    Item("dining_chair_4", "chair", 2.2, 0.42, 180.0),
    Item("plant", "pottedPlant", 0.3, 4.7),
    Item("floor_lamp", "lampRoundFloor", 0.25, 2.05),
    Item("bookcase", "bookcaseOpen", 0.26, 0.5, 90.0),
    # bedroom
    Item("bed", "bedDouble", 6.1, 3.95, 0.0),
    Item("nightstand_1", "cabinetBed", 4.95, 4.75, 0.0),
    Item("nightstand_2", "cabinetBed", 7.24, 4.75, 0.0),
    Item("desk", "desk", 7.12, 1.3, -90.0),
    Item("desk_chair", "chairDesk", 6.5, 1.3, 90.0),
]


def place(item: Item, mesh: SceneMesh) -> np.ndarray:
    """World vertices of an asset placed by an item (stretch, then yaw about z, then translate)."""
    a = np.radians(item.yaw)
    rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    local = mesh.vertices.astype(np.float64) * np.asarray(item.stretch)
    return local @ rz.T + np.array([item.x, item.y, item.z])


class GlbBuilder:
    """Accumulates nodes, meshes and materials and writes one GLB buffer."""

    def __init__(self) -> None:
        self.gltf = pygltflib.GLTF2(asset=pygltflib.Asset(generator="paak scripts/build_demo_scene.py"),
                                    scene=0, scenes=[pygltflib.Scene(nodes=[])])
        self.blob = bytearray()
        self.material_index: dict[tuple, int] = {}

    def _view(self, array: np.ndarray, target: int) -> int:
        """Append an array as a 4-byte aligned buffer view; return the view index."""
        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(self.blob),
                                                          byteLength=array.nbytes, target=target))
        self.blob += array.tobytes()
        return len(self.gltf.bufferViews) - 1

    def _material(self, name: str, color: tuple[float, ...]) -> int:
        """Index of a (deduplicated) material with this name and base colour."""
        key = (name, color)
        if key not in self.material_index:
            self.material_index[key] = len(self.gltf.materials)
            self.gltf.materials.append(pygltflib.Material(
                name=name, pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                    baseColorFactor=list(color), metallicFactor=0.0, roughnessFactor=1.0)))
        return self.material_index[key]

    def add_node(self, name: str, world: np.ndarray, mesh: SceneMesh) -> None:
        """A node holding one mesh with a primitive per material; world z-up vertices go to glTF y up."""
        primitives = []
        for m in np.unique(mesh.face_material):
            faces = mesh.faces[mesh.face_material == m]
            used, inverse = np.unique(faces, return_inverse=True)
            p = world[used]
            gltf_xyz = np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1).astype(np.float32)
            positions = self._view(gltf_xyz, pygltflib.ARRAY_BUFFER)
            indices = self._view(inverse.reshape(-1).astype(np.uint32), pygltflib.ELEMENT_ARRAY_BUFFER)
            self.gltf.accessors += [
                pygltflib.Accessor(bufferView=positions, componentType=pygltflib.FLOAT, count=len(gltf_xyz),
                                   type=pygltflib.VEC3, min=gltf_xyz.min(0).tolist(),
                                   max=gltf_xyz.max(0).tolist()),
                pygltflib.Accessor(bufferView=indices, componentType=pygltflib.UNSIGNED_INT,
                                   count=inverse.size, type=pygltflib.SCALAR),
            ]
            material = self._material(mesh.materials[m].name, mesh.materials[m].base_color)
            primitives.append(pygltflib.Primitive(
                attributes=pygltflib.Attributes(POSITION=len(self.gltf.accessors) - 2),
                indices=len(self.gltf.accessors) - 1, material=material))
        self.gltf.meshes.append(pygltflib.Mesh(name=name, primitives=primitives))
        self.gltf.nodes.append(pygltflib.Node(name=name, mesh=len(self.gltf.meshes) - 1))
        self.gltf.scenes[0].nodes.append(len(self.gltf.nodes) - 1)

    def write(self, path: Path) -> None:
        """Write the GLB file."""
        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.buffers = [pygltflib.Buffer(byteLength=len(self.blob))]
        self.gltf.set_binary_blob(bytes(self.blob))
        path.parent.mkdir(parents=True, exist_ok=True)
        self.gltf.save_binary(str(path))


def main() -> None:
    """Build the demo scene and print each item with its position and top height."""
    builder = GlbBuilder()
    assets: dict[str, SceneMesh] = {}
    for item in floor_items() + wall_items() + FURNITURE:
        if item.asset not in assets:
            assets[item.asset] = load_scene_mesh(ASSETS / f"{item.asset}.glb", scale=KENNEY_TO_METRES)
        world = place(item, assets[item.asset])
        builder.add_node(item.name, world, assets[item.asset])
        if not item.name.startswith(("floor_", "wall_")):
            print(f"{item.name:16s} {item.asset:18s} x={item.x:5.2f} y={item.y:5.2f} yaw={item.yaw:6.1f} "
                  f"top={world[:, 2].max():.3f}")
    builder.write(OUT)
    print(f"wrote {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
