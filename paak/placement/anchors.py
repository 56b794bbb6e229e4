"""Object-anchored candidates: the clip's contact put on each object that can carry it, at every yaw.

A grid of candidate positions 0.2 m apart steps over a bar stool's 0.35 m seat; an anchor does not. For
each kind of contact the clip expects (a seat, a bed, a table top under the hands), its keyframe-weighted
centroid is put on points of the up-facing surfaces of the objects whose class the contact accepts, and
whose height above the floor matches the clip's contact height (a 0.75 m seat goes to bar stools, a
0.45 m seat to chairs and sofas; when no object has that height, every object of those classes is tried).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from paak.classes import CLASS_INDEX, FLOOR_CLASSES, NUM_CLASSES
from paak.io.scene_mesh import SceneMesh

UP_NORMAL_Z = 0.8  # a support surface's unit normal points this much up (within 37 degrees of vertical)
HEIGHT_TOLERANCE = 0.1  # metres between the clip's contact height and an object's surface height
ANCHOR_SPACING = 0.15  # metres between anchor points on a surface
SURFACE_SAMPLES_PER_M2 = 400.0
MIN_TARGET_SHARE = 0.2  # a contact kind carrying less of the weighted contact than this gets no anchors
_FLOOR_IDS = np.array([CLASS_INDEX[name] for name in FLOOR_CLASSES])


@dataclass(frozen=True)
class ContactTarget:
    """One kind of non-floor contact in a clip: where it is (clip frame) and what it may rest on."""

    centroid: np.ndarray  # [3] keyframe- and contact-weighted mean of its contact vertices, clip coordinates
    height: float  # metres of the centroid above the clip's floor
    classes: np.ndarray  # [K] class indices the contact accepts
    share: float  # fraction of the clip's weighted non-floor contact it carries


def contact_targets(vertices: np.ndarray, contact: np.ndarray, class_probs: np.ndarray, weights: np.ndarray,
                    clip_floor: float) -> list[ContactTarget]:
    """The clip's non-floor contact kinds (vertices [T, M, 3], contact [T, M], class_probs [T, M, C],
    weights [T]), grouped by their most expected class, largest share first."""
    expected = class_probs.argmax(axis=-1)
    mass = contact * np.asarray(weights, np.float64)[:, None]
    support = (contact > 0.05) & ~np.isin(expected, _FLOOR_IDS) & (class_probs.max(axis=-1) > 0)
    total = mass[support].sum()
    targets: list[ContactTarget] = []
    if total <= 0:
        return targets
    for kind in np.unique(expected[support]):
        members = support & (expected == kind)
        share = mass[members].sum() / total
        if share < MIN_TARGET_SHARE:
            continue
        centroid = (vertices[members] * mass[members][:, None]).sum(axis=0) / mass[members].sum()
        accepted = np.flatnonzero(class_probs[members].max(axis=0) > 0)
        targets.append(ContactTarget(centroid, float(centroid[2] - clip_floor), accepted, float(share)))
    return sorted(targets, key=lambda target: -target.share)


def support_points(mesh: SceneMesh, target: ContactTarget, floor_at: Callable[[np.ndarray], np.ndarray],
                   rng: np.random.Generator) -> np.ndarray:
    """Anchor points [K, 3] (world) on the up-facing surfaces of objects that can carry ``target``.

    ``floor_at(xy [N, 2]) -> [N]`` gives the floor height an object stands on (NaN where unknown)."""
    wanted = np.zeros(NUM_CLASSES, bool)
    wanted[target.classes] = True
    tri = mesh.vertices[mesh.faces].astype(np.float64)  # [F, 3, 3]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(normals, axis=1)
    up = (normals[:, 2] > UP_NORMAL_Z * np.maximum(area2, 1e-30)) & wanted[mesh.face_class]
    faces = np.flatnonzero(up)
    if len(faces) == 0:
        return np.zeros((0, 3))
    # Points spread uniformly over those triangles (area-weighted, seeded), then one per ANCHOR_SPACING cell.
    area = 0.5 * area2[faces]
    count = max(int(area.sum() * SURFACE_SAMPLES_PER_M2), 1)
    chosen = faces[rng.choice(len(faces), size=count, p=area / area.sum())]
    u, v = rng.random((2, count))
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    corners = tri[chosen]
    points = corners[:, 0] + u[:, None] * (corners[:, 1] - corners[:, 0]) + v[:, None] * (corners[:, 2] - corners[:, 0])
    height = points[:, 2] - _object_floor(mesh.face_object[chosen], points, floor_at)
    matching = np.abs(height - target.height) <= HEIGHT_TOLERANCE
    if matching.any():
        points, objects = points[matching], mesh.face_object[chosen][matching]
    else:
        objects = mesh.face_object[chosen]
    # One point per object and cell: the highest, so a seat wins over a rail just below it.
    cells = np.floor(points[:, :2] / ANCHOR_SPACING).astype(np.int64)
    order = np.lexsort((-points[:, 2], cells[:, 1], cells[:, 0], objects))
    key = np.stack([objects[order], cells[order, 0], cells[order, 1]], axis=1)
    first = np.ones(len(order), bool)
    first[1:] = (key[1:] != key[:-1]).any(axis=1)
    return points[order[first]]


def _object_floor(objects: np.ndarray, points: np.ndarray, floor_at: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The floor height [N] under each point's object: the median floor at that object's points."""
    floor = floor_at(points[:, :2])
    result = np.zeros(len(points))
    for obj in np.unique(objects):
        mine = objects == obj
        known = floor[mine][np.isfinite(floor[mine])]
        result[mine] = np.median(known) if len(known) else 0.0
    return result
