"""Procedural SMPL-X motions (AMASS layout, z up) for demo clips, validation clips and training corpora.

``poses`` is the key-pose library, ``solve`` turns keys into frames with the root on its support surfaces
and fits keys to seat and table heights, ``motions`` is the catalogue ``MOTIONS`` built from them.
"""

from paak.synth.motions import (
    MOTIONS,
    Motion,
    MotionParams,
    crouch,
    get_up,
    idle,
    jump,
    lie_back,
    lie_still,
    reach,
    sequence,
    sit_down,
    sit_high,
    sit_stand_walk,
    sit_still,
    sit_then_stand,
    stand_up,
    walk,
    walk_then_reach,
    walk_then_sit,
)
from paak.synth.solve import Regions, leaning_for_height, seated_for_height

__all__ = [
    "MOTIONS", "Motion", "MotionParams", "Regions", "crouch", "get_up", "idle", "jump", "leaning_for_height",
    "lie_back", "lie_still", "reach", "seated_for_height", "sequence", "sit_down", "sit_high", "sit_stand_walk",
    "sit_still", "sit_then_stand", "stand_up", "walk", "walk_then_reach", "walk_then_sit",
]
