"""Compose scenes from the Kenney CC0 furniture GLBs: placed items, floor tiles, wall runs, one GLB out.

World frame z up, metres; the floor top is z = 0. Kenney models are scaled by 0.64 to metres and face -y
(glTF +z) at yaw 0; yaw turns them about z (90 = facing +x, -90 = facing -x, 180 = facing +y). The GLB
written is y up, as glTF requires. Used by scripts/build_demo_scene.py and scripts/build_rooms.py.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pygltflib

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from paak.io.scene_mesh import SceneMesh  # noqa: E402 (after the sys.path insert)
from paak.io.scenes import load_scene_mesh  # noqa: E402

ASSETS = Path("/work/shared/assets/kenney-furniture")
KENNEY_TO_METRES = 0.64
FLOOR_THICKNESS = 0.0928  # floorFull is this thick in metres: it is lowered so its top is z = 0
TILE = 1.856  # floorFull and wall pieces are this long (m) before stretching
WALL_OFFSET = 0.05  # wall pieces are ~9 cm thick: their centre line sits this far outside the room
WALL_ASSETS = ("wall", "wallWindow", "wallDoorway", "wallHalf", "wallCorner")
FLOOR_ASSETS = ("floorFull", "floorHalf")


@dataclass(frozen=True)
class Item:
    """One placed model: node name, Kenney asset, position of its base centre, yaw, stretch in x/y/z and
    optionally only the asset's faces of some materials (e.g. a worktop without its cabinet)."""

    name: str
    asset: str
    x: float
    y: float
    yaw: float = 0.0
    z: float = 0.0
    stretch: tuple[float, float, float] = (1.0, 1.0, 1.0)
    materials: tuple[str, ...] = ()  # material names to keep; () keeps the whole model


# ---------------------------------------------------------------- floor and walls


def floor_items(size_x: float, size_y: float, nx: int | None = None, ny: int | None = None,
                prefix: str = "floor") -> list[Item]:
    """nx x ny floorFull tiles (default: as few as cover the room unstretched) stretched to x 0..size_x, y 0..size_y."""
    nx = nx or math.ceil(size_x / TILE - 1e-9)
    ny = ny or math.ceil(size_y / TILE - 1e-9)
    return [Item(f"{prefix}_{j * nx + i}", "floorFull", (i + 0.5) * size_x / nx, (j + 0.5) * size_y / ny,
                 z=-FLOOR_THICKNESS, stretch=(size_x / nx / TILE, size_y / ny / TILE, 1.0))
            for j in range(ny) for i in range(nx)]


def wall_run(prefix: str, start: np.ndarray, direction: np.ndarray, pieces: list[tuple[str, float]],
             yaw: float) -> list[Item]:
    """Wall pieces (asset, length in metres) laid end to end from start along direction."""
    items, at = [], 0.0
    for k, (asset, length) in enumerate(pieces):
        centre = start + direction * (at + length / 2)
        items.append(Item(f"{prefix}_{k}", asset, float(centre[0]), float(centre[1]), yaw,
                          stretch=(length / TILE, 1.0, 1.0)))
        at += length
    return items


def wall_pieces(length: float, openings: dict[int, str] | None = None, count: int | None = None,
                lengths: Sequence[float] | None = None) -> list[tuple[str, float]]:
    """A wall of the given length cut into pieces (explicit lengths, or count equal pieces, by default as
    few as keep each at most TILE long); openings maps a piece index to 'wallWindow' or 'wallDoorway'."""
    if lengths is None:
        count = count or math.ceil(length / TILE - 1e-9)
        lengths = [length / count] * count
    if abs(sum(lengths) - length) > 1e-6:
        raise ValueError(f"wall piece lengths {list(lengths)} do not add up to {length}")
    openings = openings or {}
    return [(openings.get(k, "wall"), float(piece)) for k, piece in enumerate(lengths)]


def room_walls(size_x: float, size_y: float, south: list[tuple[str, float]] | None = None,
               north: list[tuple[str, float]] | None = None, west: list[tuple[str, float]] | None = None,
               east: list[tuple[str, float]] | None = None) -> list[Item]:
    """Four walls around x 0..size_x, y 0..size_y, their centre lines WALL_OFFSET outside the room.

    South and north runs go west to east and are 2 * WALL_OFFSET longer at each end so that they close
    the corners; west and east runs go south to north along the room's own length. Each side is a list
    of (asset, length) pieces (see wall_pieces) whose lengths add up to the run's length: size_x + 4 *
    WALL_OFFSET for south/north, size_y for west/east; None gives plain walls.
    """
    ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    long = size_x + 4 * WALL_OFFSET
    south = south or wall_pieces(long)
    north = north or wall_pieces(long)
    west = west or wall_pieces(size_y)
    east = east or wall_pieces(size_y)
    return (wall_run("wall_south", np.array([-2 * WALL_OFFSET, -WALL_OFFSET]), ex, south, 0.0)
            + wall_run("wall_north", np.array([-2 * WALL_OFFSET, size_y + WALL_OFFSET]), ex, north, 0.0)
            + wall_run("wall_west", np.array([-WALL_OFFSET, 0.0]), ey, west, 90.0)
            + wall_run("wall_east", np.array([size_x + WALL_OFFSET, 0.0]), ey, east, 90.0))


def run(length: float, pieces: list[tuple[str, float | None]]) -> list[tuple[str, float]]:
    """Wall pieces along a run of the given length: (asset, length), None lengths share what is left."""
    fixed = sum(p for _, p in pieces if p is not None)
    free = [a for a, p in pieces if p is None]
    share = (length - fixed) / len(free) if free else 0.0
    if free and share < 0.3:
        raise ValueError(f"wall run of {length} m: {share:.2f} m left for each free piece")
    return wall_pieces(length, {k: a for k, (a, _) in enumerate(pieces) if a != "wall"},
                       lengths=[share if p is None else p for _, p in pieces])


def door_run(length: float, door_centre: float, start: float = 0.0,
             windows: tuple[int, ...] = ()) -> list[tuple[str, float]]:
    """A run with an unstretched doorway piece whose 0.8 m opening is centred at door_centre (measured
    from the room's corner; the run itself starts at `start`, -2 * WALL_OFFSET for south/north runs of
    room_walls); the rest is cut into equal pieces of at most TILE on each side (each at least 0.3 m),
    and `windows` indexes pieces (the doorway counts) to make windows."""
    before = door_centre - start + 0.013 - TILE / 2  # the opening centre is 13 mm off the piece centre
    after = length - before - TILE
    if any(1e-6 < part < 0.3 or part < -1e-6 for part in (before, after)):
        raise ValueError(f"doorway at {door_centre} leaves wall pieces of {before:.3f} and {after:.3f} m")
    pieces: list[tuple[str, float | None]] = []
    for part, is_door in ((before, False), (TILE, True), (after, False)):
        if is_door:
            pieces.append(("wallDoorway", TILE))
        elif part > 1e-6:
            n = math.ceil(part / TILE - 1e-9)
            pieces += [("wall", part / n)] * n
    pieces = [("wallWindow" if k in windows and a == "wall" else a, p) for k, (a, p) in enumerate(pieces)]
    return run(length, pieces)


def windowed(length: float, windows: tuple[int, ...], count: int | None = None) -> list[tuple[str, float]]:
    """A plain run cut into equal pieces with windows at the given piece indexes."""
    return wall_pieces(length, {k: "wallWindow" for k in windows}, count=count)


def ns_length(size_x: float) -> float:
    """Length of a south or north run of room_walls (they overlap the west/east walls at the corners)."""
    return size_x + 4 * WALL_OFFSET


# ---------------------------------------------------------------- placing and writing


def place(item: Item, mesh: SceneMesh) -> np.ndarray:
    """World vertices of an asset placed by an item (stretch, then yaw about z, then translate)."""
    a = np.radians(item.yaw)
    rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    local = mesh.vertices.astype(np.float64) * np.asarray(item.stretch)
    return local @ rz.T + np.array([item.x, item.y, item.z])


_ASSET_CACHE: dict[tuple[str, tuple[str, ...]], SceneMesh] = {}


def load_asset(name: str, materials: tuple[str, ...] = ()) -> SceneMesh:
    """A Kenney model scaled to metres (z up), loaded once; with materials, only the faces of those."""
    key = (name, tuple(materials))
    if key not in _ASSET_CACHE:
        if not materials:
            _ASSET_CACHE[key] = load_scene_mesh(ASSETS / f"{name}.glb", scale=KENNEY_TO_METRES)
        else:
            _ASSET_CACHE[key] = _submesh(load_asset(name), materials, name)
    return _ASSET_CACHE[key]


def _submesh(mesh: SceneMesh, materials: tuple[str, ...], name: str) -> SceneMesh:
    """The faces of a mesh whose material is one of the named ones, with only the vertices they use."""
    names = [m.name for m in mesh.materials]
    missing = set(materials) - set(names)
    if missing:
        raise ValueError(f"{name} has no material(s) {sorted(missing)}; it has {names}")
    keep = np.isin(mesh.face_material, [i for i, n in enumerate(names) if n in materials])
    used, inverse = np.unique(mesh.faces[keep], return_inverse=True)
    return replace(mesh, vertices=mesh.vertices[used], faces=inverse.reshape(-1, 3).astype(mesh.faces.dtype),
                   face_class=mesh.face_class[keep], face_object=mesh.face_object[keep],
                   face_material=mesh.face_material[keep],
                   vertex_colors=None if mesh.vertex_colors is None else mesh.vertex_colors[used])


def item_mesh(item: Item) -> SceneMesh:
    """The (part of the) asset an item places."""
    return load_asset(item.asset, item.materials)


def top_surface(world: np.ndarray, faces: np.ndarray, cell: float = 0.01) -> float:
    """Height of the largest surface seen from above (a seat, a mattress, a table top): the most common
    centimetre of the highest point over each cell of an xy grid (a z-buffer of the triangles)."""
    tri = world[faces]
    per_edge = np.maximum(12, (np.ptp(tri[:, :, :2], axis=1).max(axis=1) / (cell / 2)).astype(int) + 2)
    keys, zs = [], []
    for n in np.unique(per_edge):  # triangles with the same number of barycentric samples per edge
        u, v = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n))
        inside = u + v <= 1.0
        u, v = u[inside], v[inside]
        t = tri[per_edge == n]
        p = t[:, None, 0] + u[None, :, None] * (t[:, None, 1] - t[:, None, 0]) \
            + v[None, :, None] * (t[:, None, 2] - t[:, None, 0])
        p = p.reshape(-1, 3)
        keys.append(np.floor(p[:, :2] / cell).astype(np.int64))
        zs.append(p[:, 2])
    cells, z = np.concatenate(keys), np.concatenate(zs)
    cells -= cells.min(axis=0)
    flat = cells[:, 0] * (cells[:, 1].max() + 1) + cells[:, 1]
    top = np.full(flat.max() + 1, -np.inf)
    np.maximum.at(top, flat, z)
    top = top[np.isfinite(top)]
    levels, counts = np.unique(np.round(top, 2), return_counts=True)
    return float(levels[counts.argmax()])


class GlbBuilder:
    """Accumulates nodes, meshes and materials and writes one GLB buffer."""

    def __init__(self, generator: str = "paak scripts/scene_builder.py") -> None:
        self.gltf = pygltflib.GLTF2(asset=pygltflib.Asset(generator=generator),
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


def is_structure(item: Item) -> bool:
    """Floor tiles and wall pieces (not furniture)."""
    return item.asset in FLOOR_ASSETS + WALL_ASSETS


def build_scene(items: Iterable[Item], out: Path, generator: str = "paak scripts/scene_builder.py",
                verbose: bool = True) -> None:
    """Place every item into one GLB at out; print each furniture item with its position and heights
    (top = highest vertex, surface = height of the largest surface seen from above, e.g. a seat or table top)."""
    names: set[str] = set()
    builder = GlbBuilder(generator)
    for item in items:
        if item.name in names:
            raise ValueError(f"node name {item.name!r} is used twice")
        names.add(item.name)
        mesh = item_mesh(item)
        world = place(item, mesh)
        builder.add_node(item.name, world, mesh)
        if verbose and not is_structure(item):
            print(f"{item.name:18s} {item.asset:24s} x={item.x:5.2f} y={item.y:5.2f} yaw={item.yaw:6.1f} "
                  f"top={world[:, 2].max():.3f} surface={top_surface(world, mesh.faces):.2f}")
    builder.write(out)
    if verbose:
        print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
