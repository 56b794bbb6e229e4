"""Compose paak/resources/demo/living_room.glb from the Kenney CC0 furniture (deterministic, re-runnable).

World frame z up, metres; the floor top is z = 0 and the room spans x 0..7.5, y 0..5 with a bedroom
behind a partition wall (with a doorway) at x = 4.5. Kenney models are scaled by 0.64 to metres and
face -y (glTF +z) at yaw 0; yaw turns them about z (90 = facing +x). The shared parts (Item, place,
GlbBuilder, floor tiles, wall runs) are in scripts/scene_builder.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scene_builder import ROOT, TILE, WALL_OFFSET, Item, build_scene, floor_items, wall_run

OUT = ROOT / "paak" / "resources" / "demo" / "living_room.glb"
ROOM_X, ROOM_Y, PARTITION_X = 7.5, 5.0, 4.5


def wall_items() -> list[Item]:
    """Outer walls (with windows) and the partition with a doorway between living room and bedroom."""
    ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    long, side = ROOM_X / 4, ROOM_Y / 3
    door, rest = TILE, (ROOM_Y - TILE) / 2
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


def main() -> None:
    """Build the demo scene and print each item with its position and top height."""
    build_scene(floor_items(ROOM_X, ROOM_Y, 4, 3) + wall_items() + FURNITURE, OUT,
                generator="paak scripts/build_demo_scene.py")


if __name__ == "__main__":
    main()
