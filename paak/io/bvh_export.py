"""BVH export of a placed clip: the 22 SMPL-X body joints in the world frame, y up, centimetres.

The convention (docs/bvh.md): y up as BVH tools expect (Blender's and MotionBuilder's importers), the
world's (x, y, z) written as (x, z, -y), the glTF export's rule; centimetres; every joint has the channels
Zrotation Yrotation Xrotation (intrinsic, the CMU order), the root Xposition Yposition Zposition first; the
rest pose (all channels zero) is the body's own T pose; joints carry the project's names (``paak.joints``),
which paak's reader maps back onto the same joints.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paak.body.model import MannequinBody
from paak.io.atomic import write_atomic
from paak.io.clips import Clip
from paak.io.gltf_export import Z_UP_TO_Y_UP
from paak.joints import BODY_JOINT_NAMES, BODY_PARENTS, NUM_BODY_JOINTS

CM_PER_M = 100.0
ROOT_CHANNELS = "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
JOINT_CHANNELS = "CHANNELS 3 Zrotation Yrotation Xrotation"
END_SITE_SHARE = 0.5  # a leaf's End Site continues its bone by half its length (the head: straight up)


def write_bvh(path: str | Path, clip: Clip, transform: np.ndarray | None = None) -> None:
    """Write a SMPL-X parameter clip, moved by the clip -> world ``transform`` [4, 4], as BVH atomically."""
    poses, trans, betas = clip.parameters()
    rest = MannequinBody(betas).rest_joints()
    text = _hierarchy(rest) + _motion(poses, trans, rest, np.eye(4) if transform is None else transform, clip.fps)
    write_atomic(path, lambda stream: stream.write(text.encode()))


def _hierarchy(rest: np.ndarray) -> str:
    """The HIERARCHY block: the body's rest offsets in centimetres (the SMPL-X rest frame is y up already)."""
    lines = ["HIERARCHY"]

    def joint(index: int, depth: int) -> None:
        pad = "\t" * depth
        offset = np.zeros(3) if index == 0 else rest[index] - rest[BODY_PARENTS[index]]
        lines.extend([f"{pad}{'ROOT' if index == 0 else 'JOINT'} {BODY_JOINT_NAMES[index]}", f"{pad}{{",
                      f"{pad}\tOFFSET {_numbers(offset * CM_PER_M)}",
                      f"{pad}\t{ROOT_CHANNELS if index == 0 else JOINT_CHANNELS}"])
        children = _children(index)
        for child in children:
            joint(child, depth + 1)
        if not children:
            end = np.array([0.0, 0.1, 0.0]) if BODY_JOINT_NAMES[index] == "head" else END_SITE_SHARE * offset
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {_numbers(end * CM_PER_M)}",
                          f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    return "\n".join(lines) + "\n"


def _motion(poses: np.ndarray, trans: np.ndarray, rest: np.ndarray, transform: np.ndarray, fps: float) -> str:
    """The MOTION block: root position and rotation in the y-up world, local rotations of the other joints."""
    to_bvh = Z_UP_TO_Y_UP[:3, :3] @ transform[:3, :3]
    pelvis = (rest[0] + trans) @ to_bvh.T + Z_UP_TO_Y_UP[:3, :3] @ transform[:3, 3]
    rotations = Rotation.from_rotvec(np.asarray(poses[:, : 3 * NUM_BODY_JOINTS], np.float64).reshape(-1, 3))
    matrices = rotations.as_matrix().reshape(len(poses), NUM_BODY_JOINTS, 3, 3)
    matrices[:, 0] = to_bvh @ matrices[:, 0]
    angles = Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_euler("ZYX", degrees=True).reshape(len(poses), -1, 3)
    values = np.concatenate((pelvis * CM_PER_M, angles[:, _file_order()].reshape(len(poses), -1)), axis=1)
    buffer = io.StringIO()
    np.savetxt(buffer, values, fmt="%.5f")
    return f"MOTION\nFrames: {len(poses)}\nFrame Time: {1.0 / fps:.10g}\n{buffer.getvalue()}"


def _children(joint: int) -> list[int]:
    return [child for child, parent in enumerate(BODY_PARENTS) if parent == joint]


def _file_order() -> list[int]:
    """The joints depth first, as the HIERARCHY lists them and so the MOTION columns follow."""
    order: list[int] = []
    pending = [0]
    while pending:
        joint = pending.pop()
        order.append(joint)
        pending.extend(reversed(_children(joint)))
    return order


def _numbers(values: np.ndarray) -> str:
    return " ".join(f"{value:.5f}" for value in values)
