"""The scene as triangles: ``SceneMesh`` (world frame, a class, object and material per face), where each object's
class came from, and the joining of a decoder's parts into one mesh.

The floor below the scene readers (``paak.io.scenes``) and every user of a scene's triangles (the grids, the
exports, the placement's anchors, the application), so that they need no reader to name the type.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paak.classes import CLASS_NAMES, MISC
from paak.io.orientation import Unit, UpAxis
from paak.io.shape_labels import Region


@dataclass(frozen=True)
class Material:
    """A surface material as an exporter needs it: name and base colour RGBA in [0, 1]."""

    name: str
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class ClassSource:
    """Where an object's class came from: 'labels' (the argument), 'sidecar', 'name' (the keyword table), 'file
    label' (a PLY's label property), 'geometry' (``paak.io.shape_labels``) or 'none' (misc); with how sure."""

    kind: str
    confidence: float = 1.0
    reason: str = ""

    def __str__(self) -> str:
        if self.kind != "geometry":
            return self.kind
        return f"geometry {self.confidence:.2f}" + (f": {self.reason}" if self.reason else "")


@dataclass(frozen=True, eq=False)
class SceneMesh:
    """Scene triangles in the world frame (z up, metres) with a class, object and material per face."""

    vertices: np.ndarray  # [V, 3] float32
    faces: np.ndarray  # [F, 3] int64
    face_class: np.ndarray  # [F] int64, mpcat40 index
    face_object: np.ndarray  # [F] int64, index into object_names
    object_names: list[str]  # node name of each object (what an exporter writes back)
    object_classes: np.ndarray  # [O] int64
    face_material: np.ndarray  # [F] int64, index into materials
    materials: list[Material]
    vertex_colors: np.ndarray | None = None  # [V, 4] float32 RGBA (COLOR_0), None when the file has none
    warnings: list[str] = field(default_factory=list)
    source: str = ""
    digest: str = ""  # SHA-256 of the file bytes, sidecar bytes, scale, up axis and labels
    object_sources: list[ClassSource] = field(default_factory=list)  # [O] where each object's class came from
    regions: list[Region] = field(default_factory=list)  # parts of objects classed by geometry (a scan's sofa)
    up: UpAxis | None = None  # the file's up axis as read (None: fixed by the format, glTF's y)
    unit: Unit = Unit(1.0, False)  # the scale applied to the file's coordinates

    def object_faces(self, index: int) -> np.ndarray:
        """The triangles [k, 3] of one object."""
        return self.faces[self.face_object == index]

    def object_region(self, index: int, margin: float = 0.5) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of one object grown by ``margin`` metres: where to try placing a clip on
        it and around it (``SearchSettings.region``)."""
        corners = self.vertices[self.object_faces(index).reshape(-1)][:, :2]
        (x_min, y_min), (x_max, y_max) = corners.min(axis=0) - margin, corners.max(axis=0) + margin
        return float(x_min), float(y_min), float(x_max), float(y_max)

    def ray_hit(self, origin: np.ndarray, direction: np.ndarray,
                skip: frozenset[int] = frozenset()) -> tuple[int, np.ndarray] | None:
        """The object a ray first hits and the point it hits ((object index, [3] world)), or None; the objects
        in ``skip`` are seen through (walls a view has cut away). Möller-Trumbore over every face at once."""
        origin, direction = np.asarray(origin, np.float64), np.asarray(direction, np.float64)
        faces = np.flatnonzero(~np.isin(self.face_object, list(skip)))
        corners = self.vertices[self.faces[faces]].astype(np.float64)  # [F, 3, 3]
        edge1, edge2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        across = np.cross(direction, edge2)
        determinant = np.einsum("fi,fi->f", edge1, across)
        with np.errstate(divide="ignore", invalid="ignore"):
            inverse = 1.0 / determinant
            offset = origin - corners[:, 0]
            u = np.einsum("fi,fi->f", offset, across) * inverse
            up = np.cross(offset, edge1)
            v = (up @ direction) * inverse
            distance = np.einsum("fi,fi->f", edge2, up) * inverse
            hit = (np.abs(determinant) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (distance > 1e-6)
        if not hit.any():
            return None
        nearest = int(np.argmin(np.where(hit, distance, np.inf)))
        return int(self.face_object[faces[nearest]]), origin + distance[nearest] * direction

    def class_rows(self) -> list[tuple[str, str, str]]:
        """(object or region, class, where the class came from) for every object, and for every region of an
        object classed in parts (a scan's sofa): what ``paak info`` lists."""
        rows = []
        regions: dict[int, list[Region]] = {}
        for region in self.regions:
            regions.setdefault(region.object, []).append(region)
        for index, name in enumerate(self.object_names):
            source = self.object_sources[index] if index < len(self.object_sources) else ClassSource("none")
            if index not in regions:
                rows.append((name, CLASS_NAMES[self.object_classes[index]], str(source)))
                continue
            for number, region in enumerate(regions[index]):
                x, y, z = region.centre
                label = region.label
                rows.append((f"{name} [{number}] at ({x:.2f}, {y:.2f}, {z:.2f})", CLASS_NAMES[label.cls],
                             str(ClassSource("geometry", label.confidence, label.reason))))
        return rows

    @property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds [[min xyz], [max xyz]] of the vertices."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


@dataclass
class MeshPart:
    """Triangles of one primitive, already in the world frame, before the scene arrays are joined."""

    vertices: np.ndarray
    faces: np.ndarray
    material: int
    colors: np.ndarray | None
    object_index: int



def assemble(parts: list[MeshPart], names: list[str], matches: list[tuple[int, str] | None],
             materials: list[Material], warnings: list[str]) -> SceneMesh:
    """Join per-primitive parts into one SceneMesh; ``matches`` is each object's (class, source) or None (misc,
    to be classed by geometry)."""
    parts = [p for p in parts if len(p.faces)]
    classes = [MISC if m is None else m[0] for m in matches]
    sources = [ClassSource("none") if m is None else ClassSource(m[1]) for m in matches]
    if not parts:
        return SceneMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64), np.zeros(0, np.int64),
                         np.zeros(0, np.int64), names, np.asarray(classes, np.int64), np.zeros(0, np.int64),
                         materials, None, warnings, object_sources=sources)
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=False)])
    counts = [len(p.faces) for p in parts]
    face_object = np.repeat([p.object_index for p in parts], counts).astype(np.int64)
    object_classes = np.asarray(classes, np.int64)
    colors = None
    if any(p.colors is not None for p in parts):
        white = [np.ones((len(p.vertices), 4), np.float32) for p in parts]
        colors = np.concatenate([p.colors if p.colors is not None else w
                                 for p, w in zip(parts, white, strict=True)]).astype(np.float32)
    return SceneMesh(
        vertices=np.concatenate([p.vertices for p in parts]).astype(np.float32),
        faces=faces.astype(np.int64),
        face_class=object_classes[face_object],
        face_object=face_object,
        object_names=names,
        object_classes=object_classes,
        face_material=np.repeat([p.material for p in parts], counts).astype(np.int64),
        materials=materials,
        vertex_colors=colors,
        warnings=warnings,
        object_sources=sources,
    )

