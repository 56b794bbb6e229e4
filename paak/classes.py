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

# Classes a body can rest on in each kind of contact, most typical first.
SEAT_CLASSES: tuple[str, ...] = ("chair", "sofa", "stool", "seating", "bed", "cushion", "toilet")
LIE_CLASSES: tuple[str, ...] = ("bed", "sofa", "seating", "cushion")
HAND_SUPPORT_CLASSES: tuple[str, ...] = ("table", "counter", "cabinet", "chest_of_drawers", "furniture")
FLOOR_CLASSES: tuple[str, ...] = ("floor", "stairs")


def class_index(name: str) -> int:
    """Index of a class name; raises KeyError with the known names if it is not one."""
    try:
        return CLASS_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown class {name!r}; known classes: {', '.join(CLASS_NAMES)}") from None
