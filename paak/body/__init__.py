"""Body models (mannequin default, SMPL-X optional), skinning, downsampling and part labels."""

from paak.body.model import BodySequence, MannequinBody, Skeleton, pose_clip
from paak.body.parts import PART_INDEX, PART_NAMES, label_parts
from paak.body.sampling import farthest_point_sample

__all__ = [
    "PART_INDEX",
    "PART_NAMES",
    "BodySequence",
    "MannequinBody",
    "Skeleton",
    "farthest_point_sample",
    "label_parts",
    "pose_clip",
]
