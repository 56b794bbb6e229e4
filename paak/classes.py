"""The mpcat40 semantic label space shared by scenes and interaction estimates (design section 2)."""

from __future__ import annotations

CLASS_NAMES: tuple[str, ...] = (
    "void", "wall", "floor", "chair", "door", "table", "picture", "cabinet", "cushion", "window",
    "sofa", "bed", "curtain", "chest_of_drawers", "plant", "sink", "stairs", "ceiling", "toilet",
    "stool", "towel", "mirror", "tv_monitor", "shower", "column", "bathtub", "counter", "fireplace",
    "lighting", "beam", "railing", "shelving", "blinds", "gym_equipment", "seating", "board_panel",
    "furniture", "appliances", "clothes", "objects", "misc",
)
NUM_CLASSES = len(CLASS_NAMES)
CLASS_INDEX: dict[str, int] = {name: index for index, name in enumerate(CLASS_NAMES)}

VOID = CLASS_INDEX["void"]
WALL = CLASS_INDEX["wall"]
FLOOR = CLASS_INDEX["floor"]
MISC = CLASS_INDEX["misc"]

FLOOR_CLASSES: tuple[str, ...] = ("floor", "stairs")
# What a body sits, lies, leans or reaches on: the furniture the application offers to place an actor on.
FURNITURE_CLASSES: tuple[str, ...] = ("chair", "sofa", "bed", "table", "stool", "counter", "seating", "cabinet",
                                      "shelving", "chest_of_drawers", "toilet", "bathtub", "sink")

