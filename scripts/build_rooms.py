"""Compose the six validation rooms in paak/resources/rooms/ from the Kenney CC0 furniture (deterministic).

Run: .venv/bin/python scripts/build_rooms.py [NAME ...]   (default: all rooms)

Each room spans x 0..SX, y 0..SY (world frame z up, metres, floor top z = 0), with floor tiles, four
walls (centre lines 5 cm outside the room) with a doorway and windows, and furniture whose node names
the keyword table paak/resources/labels.json maps to the right class (see paak/resources/rooms/README.md).
Kenney models are scaled by 0.64 to metres and face -y at yaw 0; yaw 90 faces +x, -90 faces -x, 180 +y.
Where a model's height at that scale is off from real furniture it is stretched in z (STRETCH_* below).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scene_builder import (
    ROOT,
    WALL_OFFSET,
    Item,
    build_scene,
    door_run,
    floor_items,
    load_asset,
    ns_length,
    room_walls,
    windowed,
)

OUT_DIR = ROOT / "paak" / "resources" / "rooms"
GENERATOR = "paak scripts/build_rooms.py"
GAP = 0.05  # furniture backs stand this far inside the walls' inner line (window frames reach 4 cm in)
ONE = (1.0, 1.0, 1.0)
DESK_KNEE_X = 0.28  # the desk model's knee space is centred at local x 0.28 (its drawers are at x < -0.15)
CHAIR_PULLED_OUT = 0.4  # metres a seat left pulled out stands clear of its table: room to stand up in front of it

# z stretches to real-world heights (the Kenney models at scale 0.64 are low or high there)
STRETCH_BED = (1.0, 1.0, 1.1)  # bedDouble / bedSingle: mattress 0.42 -> 0.46 (blanket 0.46 -> 0.51)
STRETCH_COUNTER = (1.0, 1.0, 1.18)  # kitchen cabinets, sink, stove: worktop 0.78 -> 0.92 m
STRETCH_BAR = (1.0, 1.0, 1.25)  # kitchenBar: top 0.78 -> 0.975 m (worktop underside 0.905 m)
STRETCH_STOOL = (1.0, 1.0, 0.85)  # stoolBar: seat 0.81 -> 0.69 m (0.22 m under the bar's worktop)
BAR_BODY = ("wood", "woodDark")  # kitchenBar without its worktop ("metal")
BAR_OVERHANG = 0.35  # the bar worktop reaches this far out of the bar bodies on the stool side
STRETCH_TABLE_ROUND = (1.0, 1.0, 1.09)  # tableRound: top 0.68 -> 0.74 m (underside 0.64 m over 0.45 m seats)
STRETCH_BENCH = (1.0, 1.0, 1.2)  # benchCushionLow: seat 0.37 -> 0.445 m
STRETCH_BISTRO = (0.62, 0.62, 1.09)  # tableRound scaled down to a 0.80 x 0.92 m bistro table, top 0.74 m


# ---------------------------------------------------------------- placing helpers


def _box(asset: str, stretch: tuple[float, float, float],
         materials: tuple[str, ...] = ()) -> tuple[float, float, float, float]:
    """Local footprint (x0, x1, y0, y1) of an asset after stretching; its front is the y0 side."""
    v = load_asset(asset, materials).vertices
    return (float(v[:, 0].min()) * stretch[0], float(v[:, 0].max()) * stretch[0],
            float(v[:, 1].min()) * stretch[1], float(v[:, 1].max()) * stretch[1])


def _turn(yaw: float, x: float, y: float) -> tuple[float, float]:
    """A local offset turned by yaw (degrees) about z."""
    a = math.radians(yaw)
    return x * math.cos(a) - y * math.sin(a), x * math.sin(a) + y * math.cos(a)


def _anchored(name: str, asset: str, local: tuple[float, float], world: tuple[float, float], yaw: float,
              z: float, stretch: tuple[float, float, float]) -> Item:
    """The item whose local point (after stretch) lands on the world point; yaw is kept in (-180, 180]."""
    yaw = 180.0 - (180.0 - yaw) % 360.0
    ox, oy = _turn(yaw, *local)
    return Item(name, asset, round(world[0] - ox, 4), round(world[1] - oy, 4), yaw, z, stretch)


def centred(name: str, asset: str, cx: float, cy: float, yaw: float = 0.0, z: float = 0.0,
            stretch: tuple[float, float, float] = ONE, materials: tuple[str, ...] = ()) -> Item:
    """An item whose footprint centre is at (cx, cy)."""
    x0, x1, y0, y1 = _box(asset, stretch, materials)
    return replace(_anchored(name, asset, ((x0 + x1) / 2, (y0 + y1) / 2), (cx, cy), yaw, z, stretch),
                   materials=materials)


def front_at(name: str, asset: str, fx: float, fy: float, yaw: float, z: float = 0.0,
             stretch: tuple[float, float, float] = ONE) -> Item:
    """An item (a seat) whose front edge midpoint is at (fx, fy)."""
    x0, x1, y0, _ = _box(asset, stretch)
    return _anchored(name, asset, ((x0 + x1) / 2, y0), (fx, fy), yaw, z, stretch)


def facing(table: Item, name: str, asset: str, pull: float, local_x: float | None = None,
           stretch: tuple[float, float, float] = ONE) -> Item:
    """A seat facing a table's (desk's) front edge at the table's local x (default: its footprint centre),
    the seat's front edge `pull` outside that edge."""
    x0, x1, y0, _ = _box(table.asset, table.stretch)
    ex, ey = _turn(table.yaw, (x0 + x1) / 2 if local_x is None else local_x, y0)
    ox, oy = _turn(table.yaw, 0.0, -1.0)  # outward normal of the front edge
    return front_at(name, asset, round(table.x + ex + pull * ox, 4), round(table.y + ey + pull * oy, 4),
                    table.yaw + 180.0, stretch=stretch)


def row(prefix_items: list[tuple[str, str, tuple[float, float, float]]], room: Room, wall: str, start: float,
        spacing: float = 0.01) -> list[Item]:
    """Items side by side along a wall (west to east or south to north) from `start`, backs to the wall."""
    items, at = [], start
    for name, asset, stretch in prefix_items:
        x0, x1, _, _ = _box(asset, stretch)
        items.append(room.against(name, asset, wall, round(at + (x1 - x0) / 2, 4), stretch=stretch))
        at += x1 - x0 + spacing
    return items


@dataclass(frozen=True)
class Room:
    """A rectangular room x 0..sx, y 0..sy: its wall pieces per side and its furniture."""

    name: str
    sx: float
    sy: float
    walls: dict[str, list[tuple[str, float]]]
    furniture: Callable[[Room], list[Item]]

    def against(self, name: str, asset: str, wall: str, along: float, gap: float = GAP, z: float = 0.0,
                stretch: tuple[float, float, float] = ONE) -> Item:
        """An item with its back `gap` from a wall ('north', 'south', 'west', 'east'), facing into the
        room, its footprint centred at `along` (x for north/south walls, y for west/east walls)."""
        yaw = {"north": 0.0, "south": 180.0, "west": 90.0, "east": -90.0}[wall]
        x0, x1, _, y1 = _box(asset, stretch)
        point = {"north": (along, self.sy - gap), "south": (along, gap),
                 "west": (gap, along), "east": (self.sx - gap, along)}[wall]
        return _anchored(name, asset, ((x0 + x1) / 2, y1), point, yaw, z, stretch)

    def items(self) -> list[Item]:
        """Floor tiles, walls and furniture."""
        return (floor_items(self.sx, self.sy)
                + room_walls(self.sx, self.sy, **self.walls) + self.furniture(self))


def seats_around(prefix: str, asset: str, cx: float, cy: float, apothem: float, angles: list[float],
                 pull_outs: list[float], stretch: tuple[float, float, float] = ONE) -> list[Item]:
    """Chairs facing a table centre, each seat's front edge its `pull_outs` entry outside the table edge
    (`apothem` from the centre in each chair's direction)."""
    items = []
    for k, (phi, pull_out) in enumerate(zip(angles, pull_outs, strict=True)):
        a = math.radians(phi)
        r = apothem + pull_out
        items.append(front_at(f"{prefix}_{k + 1}", asset, round(cx + r * math.cos(a), 4),
                              round(cy + r * math.sin(a), 4), phi - 90.0, stretch=stretch))
    return items


# ---------------------------------------------------------------- rooms


def living(r: Room) -> list[Item]:
    """Sofa on the south wall facing the TV on the north wall across a coffee table, an armchair on the
    west wall facing the free floor, a side table and a floor lamp beside the sofa, a plant, a low bookcase."""
    cx = 1.9  # axis of the sofa, coffee table and TV
    return [
        r.against("sofa", "loungeSofa", "south", cx),
        centred("coffee_table", "tableCoffee", cx, GAP + 0.76 + 0.45 + 0.37),
        r.against("armchair", "loungeChair", "west", 2.75),
        r.against("side_table", "tableCoffeeSquare", "south", 0.55, stretch=(0.7, 0.7, 1.3)),
        r.against("floor_lamp", "lampRoundFloor", "south", cx + 0.91 + 0.25),
        r.against("tv_cabinet", "cabinetTelevision", "north", cx),
        r.against("television", "televisionModern", "north", cx, gap=GAP + 0.12, z=0.575),
        r.against("plant", "pottedPlant", "north", 0.35),
        r.against("bookcase", "bookcaseOpenLow", "east", 3.3),
    ]


def dining(r: Room) -> list[Item]:
    """A hexagonal table with six chairs, one per side, a sideboard, a bookcase and a plant."""
    cx, cy = 2.05, 2.3
    return [
        centred("dining_table", "tableRound", cx, cy, 0.0, stretch=STRETCH_TABLE_ROUND),
        # two chairs left pulled out, as someone who just stood up leaves them (a tucked-in chair cannot be sat on
        # without pulling it out first)
        *seats_around("dining_chair", "chairModernCushion", cx, cy, 0.643, [0, 60, 120, 180, 240, 300],
                      [CHAIR_PULLED_OUT, 0.06, 0.06, CHAIR_PULLED_OUT, 0.06, 0.06]),
        r.against("sideboard_cabinet", "sideTableDrawers", "east", 2.3),
        r.against("bookcase", "bookcaseClosed", "north", 0.5),
        r.against("plant", "pottedPlant", "north", 4.2),
    ]


def bedroom(r: Room) -> list[Item]:
    """A double bed (head north) with nightstands, a wide bookcase, a desk with a desk chair."""
    bed_x = 1.75
    half = 0.887  # bedDouble half width
    desk = r.against("desk", "desk", "south", 0.75)
    return [
        r.against("bed", "bedDouble", "north", bed_x, stretch=STRETCH_BED),
        r.against("nightstand_1", "cabinetBed", "north", bed_x - half - 0.28),
        r.against("nightstand_2", "cabinetBed", "north", bed_x + half + 0.28),
        r.against("bookcase", "bookcaseClosedWide", "east", 1.05),
        desk,
        facing(desk, "desk_chair", "chairDesk", CHAIR_PULLED_OUT, local_x=DESK_KNEE_X),
    ]


def kitchen(r: Room) -> list[Item]:
    """A counter run on the north wall, a three-unit bar with stools, a small table with two chairs."""
    items = row([("fridge", "kitchenFridge", ONE), ("kitchen_counter_1", "kitchenCabinet", STRETCH_COUNTER),
                 ("kitchen_sink", "kitchenSink", STRETCH_COUNTER),
                 ("kitchen_counter_2", "kitchenCabinetDrawer", STRETCH_COUNTER),
                 ("kitchen_stove", "kitchenStove", STRETCH_COUNTER)], r, "north", GAP)
    # the breakfast bar: three kitchenBar bodies (without their worktops) under one worktop slab (the
    # kitchenBar worktop stretched) that overhangs the stool side by BAR_OVERHANG for the sitters' knees
    bar_x, bar_y, step = 1.3, 1.93, 0.805
    bars = [centred(f"kitchen_bar_{k + 1}", "kitchenBar", bar_x + step * k, bar_y, stretch=STRETCH_BAR,
                    materials=BAR_BODY) for k in range(3)]
    body_half, top_half = 0.158, 0.195  # kitchenBar body and worktop half depths
    top_y0, top_y1 = bar_y - body_half - BAR_OVERHANG, bar_y + top_half
    top_x0, top_x1 = bar_x - 0.42, bar_x + 2 * step + 0.42
    top = centred("kitchen_bar_top", "kitchenBar", (top_x0 + top_x1) / 2, (top_y0 + top_y1) / 2,
                  stretch=(round((top_x1 - top_x0) / 0.798, 4), round((top_y1 - top_y0) / 0.39, 4), STRETCH_BAR[2]),
                  materials=("metal",))
    # stools face the bar's south side, their seat front edge 8 cm under the worktop's edge; the first is
    # left pulled out (someone sat on it facing the room)
    stools = [front_at(f"bar_stool_{k + 1}", "stoolBar", bar.x,
                       round(top_y0 + 0.08 - (CHAIR_PULLED_OUT if k == 0 else 0.0), 4), 180.0,
                       stretch=STRETCH_STOOL) for k, bar in enumerate(bars)]
    # a small hexagonal bistro table (tableRound at 62 %), a pointed end to the east wall, flat sides north/south
    half = 0.742 * 0.62
    tx, ty = r.sx - GAP - half, 1.5
    return items + bars + [top] + stools + [
        centred("kitchen_table", "tableRound", tx, ty, 90.0, stretch=STRETCH_BISTRO),
        front_at("kitchen_chair_1", "chairCushion", tx, ty - 0.643 * 0.62 - 0.06, 180.0),
        front_at("kitchen_chair_2", "chairCushion", tx, ty + 0.643 * 0.62 + CHAIR_PULLED_OUT, 0.0),
        r.against("trashcan", "trashcan", "east", 3.55),
        r.against("plant", "pottedPlant", "south", 4.7),
    ]


def office(r: Room) -> list[Item]:
    """A desk with a desk chair and a laptop, two armchairs facing the room with a small table between
    them on the south wall, a bookcase, a plant."""
    desk = r.against("desk", "desk", "north", 3.6)
    chair = facing(desk, "desk_chair", "chairDesk", CHAIR_PULLED_OUT, local_x=DESK_KNEE_X)
    return [
        desk,
        chair,
        centred("laptop", "laptop", chair.x, r.sy - GAP - 0.3, 0.0, z=0.713),  # on the desk top (0.713 m)
        r.against("armchair_1", "loungeChair", "south", 0.65),
        r.against("small_table", "tableCoffeeSquare", "south", 1.5, gap=GAP + 0.1, stretch=(0.75, 0.75, 1.0)),
        r.against("armchair_2", "loungeChair", "south", 2.35),
        r.against("bookcase", "bookcaseClosedWide", "north", 1.4),
        r.against("plant", "pottedPlant", "north", 0.3),
    ]


def cluttered(r: Room) -> list[Item]:
    """A small crowded room: bookcases along the north wall, a writing table and chair on the west wall,
    a small table in the middle, a bench and a coat rack by the door, a lamp, a plant and a bin."""
    writing_table = r.against("writing_table", "sideTable", "west", 1.5)
    return [
        r.against("bookcase_1", "bookcaseOpen", "north", 0.43),
        r.against("bookcase_2", "bookcaseClosed", "north", 1.19),
        r.against("bookcase_3", "bookcaseOpenLow", "north", 1.96),
        r.against("plant", "pottedPlant", "north", 2.9),
        front_at("chair", "chairCushion", GAP + 0.41 + 0.05, 1.5, -90.0),
        r.against("floor_lamp", "lampSquareFloor", "west", 2.2),
        writing_table,
        centred("small_table", "tableCoffeeSquare", 2.0, 1.5, 0.0, stretch=(0.8, 0.8, 1.0)),
        r.against("bench", "benchCushionLow", "south", 1.0, stretch=STRETCH_BENCH),
        r.against("trashcan", "trashcan", "south", 0.3),
        centred("coat_rack", "coatRackStanding", r.sx - GAP - 0.26, GAP + 0.26 + 0.1),
    ]


ROOMS = [
    Room("living", 5.0, 4.0, dict(south=door_run(ns_length(5.0), 3.8, start=-2 * WALL_OFFSET),
                                  west=windowed(4.0, (1,), 3), east=windowed(4.0, (1,), 3)), living),
    Room("dining", 4.5, 4.0, dict(south=door_run(ns_length(4.5), 3.3, start=-2 * WALL_OFFSET),
                                  north=windowed(ns_length(4.5), (1,), 3), west=windowed(4.0, (1,), 3)), dining),
    Room("bedroom", 4.0, 4.0, dict(south=door_run(ns_length(4.0), 2.85, start=-2 * WALL_OFFSET),
                                   west=windowed(4.0, (1,), 3)), bedroom),
    Room("kitchen", 5.0, 4.0, dict(south=door_run(ns_length(5.0), 3.7, start=-2 * WALL_OFFSET, windows=(0,)),
                                   east=windowed(4.0, (1,), 3)), kitchen),
    Room("office", 4.5, 4.0, dict(south=door_run(ns_length(4.5), 3.3, start=-2 * WALL_OFFSET),
                                  north=windowed(ns_length(4.5), (2,), 3), west=windowed(4.0, (0,), 3)), office),
    Room("cluttered", 3.2, 3.0, dict(south=door_run(ns_length(3.2), 1.95, start=-2 * WALL_OFFSET),
                                     east=windowed(3.0, (1,), 2)), cluttered),
]


def main(names: list[str]) -> None:
    """Build the named rooms (all by default)."""
    unknown = set(names) - {r.name for r in ROOMS}
    if unknown:
        raise SystemExit(f"unknown room(s) {sorted(unknown)}; rooms: {', '.join(r.name for r in ROOMS)}")
    for room in ROOMS:
        if names and room.name not in names:
            continue
        print(f"== {room.name}: x 0..{room.sx}, y 0..{room.sy}")
        build_scene(room.items(), OUT_DIR / f"{room.name}.glb", generator=GENERATOR)


if __name__ == "__main__":
    main(sys.argv[1:])
