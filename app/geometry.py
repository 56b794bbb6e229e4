"""What the 3D view shows, as plain arrays and small records that can cross to the render process."""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.camera import OrbitCamera
from paak.classes import CLASS_INDEX, CLASS_NAMES, WALL

if TYPE_CHECKING:
    from paak.body import BodySequence
    from paak.interaction import Interactions
    from paak.io.scene_mesh import SceneMesh

WALL_MARGIN = 0.15  # metres around a wall's box that a sight line must clear
_FIXED = {"void": (0.55, 0.55, 0.55), "wall": (0.86, 0.85, 0.82), "floor": (0.74, 0.70, 0.64),
          "ceiling": (0.92, 0.92, 0.92)}


# The classes a body uses most (paak.classes.FURNITURE_CLASSES) get colours far apart (Tableau 10): told apart
# at a glance.
_FURNITURE = {"chair": (0.122, 0.467, 0.706), "sofa": (1.0, 0.498, 0.055), "bed": (0.173, 0.627, 0.173),
              "table": (0.839, 0.153, 0.157), "stool": (0.580, 0.404, 0.741), "counter": (0.549, 0.337, 0.294),
              "seating": (0.890, 0.467, 0.761), "cabinet": (0.498, 0.498, 0.498), "shelving": (0.737, 0.741, 0.133),
              "chest_of_drawers": (0.090, 0.745, 0.812)}


def class_palette() -> np.ndarray:
    """One fixed RGB colour per mpcat40 class [41, 3]: distinct colours for the furniture bodies use, pale
    golden-ratio hues for the other classes, neutral walls and floor."""
    colours = np.array([colorsys.hsv_to_rgb((index * 0.618034) % 1.0, 0.3, 0.9) for index in range(len(CLASS_NAMES))])
    for name, colour in {**_FURNITURE, **_FIXED}.items():
        colours[CLASS_INDEX[name]] = colour
    return colours


def class_legend(face_class: np.ndarray) -> list[tuple[str, tuple[float, float, float]]]:
    """The classes present in a scene (per-face classes [F]) with their colours, most faces first."""
    counts = np.bincount(face_class, minlength=len(CLASS_NAMES))
    order = [int(c) for c in np.argsort(-counts, kind="stable") if counts[c] > 0]
    return [(CLASS_NAMES[c], tuple(float(v) for v in PALETTE[c])) for c in order]


PALETTE = class_palette()


@dataclass(frozen=True)
class SceneArrays:
    """What the view needs of a scene, as plain arrays (sent to the render process)."""

    vertices: np.ndarray  # [V, 3] world
    faces: np.ndarray  # [F, 3]
    face_class: np.ndarray  # [F]
    face_object: np.ndarray  # [F]
    wall_objects: np.ndarray  # object indices of class wall
    face_colour: np.ndarray  # [F, 3] material base colour

    @classmethod
    def of(cls, mesh: SceneMesh) -> SceneArrays:
        """From a loaded scene mesh."""
        materials = np.array([m.base_color[:3] for m in mesh.materials]) if mesh.materials else np.ones((1, 3))
        return cls(mesh.vertices, mesh.faces, mesh.face_class, mesh.face_object,
                   np.flatnonzero(np.asarray(mesh.object_classes) == WALL),
                   materials[np.clip(mesh.face_material, 0, len(materials) - 1)])


@dataclass(frozen=True)
class BodyArrays:
    """What the view needs of a body and its contacts, as plain arrays (sent to the render process)."""

    vertices: np.ndarray  # [T, N, 3] clip frame
    faces: np.ndarray  # [F, 3]
    sample: np.ndarray  # [M]
    contact: np.ndarray  # [T, M]
    class_labels: np.ndarray  # [T, M]
    anchor: np.ndarray  # [3] the clip point candidate markers stand at

    @classmethod
    def of(cls, body: BodySequence, interactions: Interactions) -> BodyArrays:
        """From a posed body and its interaction estimate."""
        return cls(body.vertices, body.faces, body.sample, interactions.contact, interactions.class_labels,
                   body_anchor(body))


def body_anchor(body: BodySequence) -> np.ndarray:
    """The clip point a marker stands for: the mean pelvis over the clip, at the clip's lowest point."""
    pelvis = body.joints[:, 0].mean(axis=0)
    return np.array([pelvis[0], pelvis[1], body.vertices[..., 2].min()])


@dataclass(frozen=True)
class ViewOptions:
    """What the user toggles in the View menu."""

    colour_by_class: bool = False
    show_contacts: bool = True
    show_candidates: bool = True
    cutaway_walls: bool = True


@dataclass(frozen=True)
class ActorFrame:
    """One actor in a view request: which body (its key in the render process), at which clip frame, where."""

    body: int  # key of the body's BodyArrays, sent to the render process when the body first appears
    frame: int  # clip frame
    transform: np.ndarray  # [4, 4] clip -> world
    colour: tuple[float, float, float]
    ghost: bool = False  # drawn see-through: a rigid placement beside its touched-up body


@dataclass(frozen=True)
class Frame:
    """One view request: camera, options, every actor at its frame, and the selected actor's candidates."""

    size: tuple[int, int]
    camera: OrbitCamera
    options: ViewOptions
    actors: tuple[ActorFrame, ...] = ()
    selected: int = -1  # index in ``actors`` of the one whose contacts and candidate markers are drawn
    candidates: tuple[np.ndarray, ...] = ()
    chosen: int = -1
    picked: np.ndarray | None = None  # [2, 3] box of the furniture picked in the view, outlined
    excluded: tuple[np.ndarray, ...] = ()  # [2, 3] boxes of the excluded areas, outlined in red
    preview: bool = False  # drawn cheaply (smaller, no shadows or post-processing): the view is moving


def sight_blocked(box: np.ndarray, eye: np.ndarray, targets: np.ndarray, margin: float = WALL_MARGIN) -> bool:
    """Whether any segment from ``eye`` to one of ``targets`` [K, 3] passes through the box [2, 3] grown by margin."""
    low, high = box[0] - margin, box[1] + margin
    direction = targets - eye
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (low - eye) / direction, (high - eye) / direction
    inside = (eye >= low) & (eye <= high)  # axes where the segment is parallel: blocked only if eye is within
    t_near = np.where(direction == 0, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
    t_far = np.where(direction == 0, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
    return bool(((t_near <= t_far) & (t_far >= 0) & (t_near <= 1)).any())


def sight_targets(camera: OrbitCamera, bodies: np.ndarray | None = None) -> np.ndarray:
    """The target and points around it (a body's extent) that walls must not hide, and the centres [K, 3] of
    ``bodies`` with their height (the actor being searched is drawn wherever its live seed is, not at the
    camera's target)."""
    target = np.asarray(camera.target)
    side = np.cross([0.0, 0.0, 1.0], camera.backward)
    side = side / max(np.linalg.norm(side), 1e-9) * 0.5
    points = [target, target + side, target - side, target + [0, 0, 0.6], target - [0, 0, 0.6]]
    for centre in np.zeros((0, 3)) if bodies is None else np.asarray(bodies, float):
        points += [centre, centre + [0, 0, 0.6], centre - [0, 0, 0.6]]
    return np.array(points)


def wall_boxes(scene: SceneArrays) -> list[tuple[int, np.ndarray]]:
    """Each wall object (an object of class wall, or holding faces of that class) with its bounding box [2, 3]."""
    is_wall = np.isin(scene.face_object, scene.wall_objects) | (scene.face_class == WALL)
    boxes = []
    for obj in np.unique(scene.face_object[is_wall]):
        corners = scene.vertices[scene.faces[is_wall & (scene.face_object == obj)]].reshape(-1, 3)
        boxes.append((int(obj), np.array([corners.min(axis=0), corners.max(axis=0)])))
    return boxes


def cut_away(boxes: list[np.ndarray], camera: OrbitCamera, centre: np.ndarray | None) -> list[bool]:
    """Which wall boxes the view hides: those between the camera and its target or the selected actor's body
    (centre [3], where it is drawn)."""
    eye, targets = camera.eye, sight_targets(camera, None if centre is None else centre[None])
    return [sight_blocked(box, eye, targets) for box in boxes]
