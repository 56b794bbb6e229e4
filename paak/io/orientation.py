"""Which way is up and which unit a scene file uses, for formats that do not say (OBJ, PLY; issue 25).

glTF fixes both (y up, metres). OBJ and PLY fix neither: Blender's OBJ exporter writes y up, scanning and web
tools write y-up PLY, other tools z up; Maya and many FBX/OBJ exports write centimetres. Reading a y-up file as z
up lays the room on its side, and the placement search then returns a confident wrong answer on a wall's face,
so the up axis is read from the geometry: under the right axis the pieces of a room rest on something (the
floor, a cabinet's top); laid on its side, they float. The unit is read from the room's height: no room is
30 m high, and one 260 units high is in centimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UP_AXES = ("z", "y")
# File -> world (z up). y up as glTF: (x, y, z) -> (x, -z, y), a rotation, so handedness and windings are kept.
UP_TO_WORLD = {"z": np.eye(3), "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])}

UP_NORMAL = 0.9  # a face whose unit normal has at least this up component faces up (25.8 degrees)
SUPPORT_TOLERANCE = 0.003  # of the scene's diagonal: a piece rests on a surface this close below its lowest point
MIN_PIECES = 3  # fewer pieces off the floor than this say nothing about gravity
LOW_LAYER = 0.02  # of the height: the lowest layer of upward faces, a floor's top
FLOOR_AREA = 1.0  # m^2: a lowest layer smaller than this is a piece's face, not a room's floor
LAYER_RATIO = 1.5  # one axis's lowest upward layer must be this much larger than the other's to decide
DECISIVE = 0.2  # the supported fractions of the two axes must differ by this much to overturn the default

MAX_ROOM_HEIGHT = 30.0  # metres: a scene taller than this is not in metres
UNITS = ((0.01, "centimetres"), (0.001, "millimetres"))  # tried in this order when metres make no sense
PLAUSIBLE_HEIGHT = (0.3, MAX_ROOM_HEIGHT)  # metres a scene's height may span once its unit is guessed


@dataclass(frozen=True)
class UpAxis:
    """The file's up axis, whether it was detected or given, and the evidence in one line."""

    axis: str  # "z" or "y"
    detected: bool
    evidence: str

    def __str__(self) -> str:
        how = "detected" if self.detected else "given"
        return f"{self.axis} ({how}: {self.evidence})" if self.evidence else f"{self.axis} ({how})"


@dataclass(frozen=True)
class Unit:
    """The scale applied to the file's coordinates, whether it was guessed or given, and why."""

    scale: float
    guessed: bool
    evidence: str = ""


WELD = 1e-6  # of the scene's diagonal: vertices this close are one (flat-shaded meshes repeat every corner)


def cell_keys(cells: np.ndarray) -> np.ndarray:
    """[N] one int64 per row of integer cell indices [N, 3] (rows equal exactly when their keys are): a 1D unique
    is many times faster than np.unique over rows."""
    low = cells.min(axis=0)
    span = cells.max(axis=0) - low + 1
    if np.prod(span.astype(np.float64)) >= 2.0**62:
        return np.unique(cells, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)
    shifted = cells - low
    return (shifted[:, 0] * span[1] + shifted[:, 1]) * span[2] + shifted[:, 2]


def pieces(vertices: np.ndarray, faces: np.ndarray, face_object: np.ndarray) -> np.ndarray:
    """[F] piece index: the connected pieces of each object (faces sharing a corner, welded by position)."""
    from scipy.sparse import coo_matrix  # here: the command line imports this module for UP_AXES
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return np.zeros(0, np.int64)
    step = WELD * max(float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))), 1e-30)
    _, welded = np.unique(cell_keys(np.round(vertices / step).astype(np.int64)), return_inverse=True)
    corner = welded.reshape(-1)[faces]
    rows = np.repeat(corner[:, 0], 2)
    cols = corner[:, 1:].reshape(-1)
    count = int(welded.max()) + 1
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(count, count))
    _, vertex_piece = connected_components(graph, directed=False)
    key = vertex_piece[corner[:, 0]].astype(np.int64) * (int(face_object.max()) + 1) + face_object
    return np.unique(key, return_inverse=True)[1].reshape(-1)


def supported_fraction(vertices: np.ndarray, faces: np.ndarray, piece: np.ndarray) -> tuple[float, int]:
    """The fraction of pieces (off the scene's lowest level) whose lowest point rests on an upward face of another
    piece, and how many pieces were asked; ``vertices`` already turned z up."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1)
    up = normals[:, 2] > UP_NORMAL * np.maximum(length, 1e-30)
    tolerance = SUPPORT_TOLERANCE * float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    lowest = float(vertices[:, 2].min())
    face_low, face_high = corners[:, :, 2].min(axis=1), corners[:, :, 2].max(axis=1)
    asked = supported = 0
    for p in range(int(piece.max()) + 1):
        own = piece == p
        points = np.unique(faces[own].reshape(-1))
        bottom = float(vertices[points, 2].min())
        if bottom < lowest + tolerance:
            continue  # the floor itself and what stands where the floor is: rests on nothing in the file
        asked += 1
        feet = vertices[points[vertices[points, 2] < bottom + tolerance]]
        near = np.flatnonzero(up & ~own & (face_low < bottom + tolerance) & (face_high > bottom - tolerance))
        if len(near) and _any_point_over(feet[:, :2], corners[near][:, :, :2], tolerance):
            supported += 1
    return (supported / asked if asked else 0.0), asked


def _any_point_over(points: np.ndarray, triangles: np.ndarray, tolerance: float) -> bool:
    """Whether any 2D point lies in (or within ``tolerance`` of) any 2D triangle."""
    for start in range(0, len(triangles), 2048):
        tri = triangles[start:start + 2048]  # [K, 3, 2]
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        inside = np.ones((len(points), len(tri)), bool)
        area = _cross(b - a, c - a)  # twice the signed area
        sign = np.where(area >= 0, 1.0, -1.0)
        for p, q in ((a, b), (b, c), (c, a)):
            edge = q - p
            length = np.maximum(np.linalg.norm(edge, axis=1), 1e-30)
            side = _cross(edge[None], points[:, None] - p[None]) * sign[None] / length[None]
            inside &= side > -tolerance
        if inside.any():
            return True
    return False


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def detect_up(vertices: np.ndarray, faces: np.ndarray, face_object: np.ndarray) -> UpAxis:
    """The up axis of a file's coordinates: the one under which its pieces rest on something (z unless y is
    clearly better: the product read OBJ and PLY as z up before, and a file with too few pieces says nothing)."""
    piece = pieces(vertices, faces, face_object)
    scores = {}
    for axis in UP_AXES:
        fraction, asked = supported_fraction(vertices @ UP_TO_WORLD[axis].T, faces, piece)
        scores[axis] = (fraction, asked)
    (z_fraction, z_asked), (y_fraction, y_asked) = scores["z"], scores["y"]
    told = f"pieces resting on something: z up {z_fraction:.0%} of {z_asked}, y up {y_fraction:.0%} of {y_asked}"
    if min(z_asked, y_asked) < MIN_PIECES or y_fraction == z_fraction == 0.0:
        return _by_lowest_layer(vertices, faces, told)
    axis = "y" if y_fraction > z_fraction + DECISIVE else "z"
    return UpAxis(axis, True, told)


def lowest_layer_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Area of the upward faces within LOW_LAYER of the height above the lowest of them (``vertices`` turned z
    up): a floor's."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1)
    up = normals[:, 2] > UP_NORMAL * np.maximum(length, 1e-30)
    if not up.any():
        return 0.0
    z = corners[:, :, 2].max(axis=1)
    low = float(z[up].min())  # the lowest upward face: a floor's top (a slab's underside faces down)
    chosen = up & (z <= low + LOW_LAYER * float(np.ptp(vertices[:, 2])))
    return float(length[chosen].sum() / 2)


def _by_lowest_layer(vertices: np.ndarray, faces: np.ndarray, told: str) -> UpAxis:
    """For a scan welded into one piece: the axis whose lowest layer is the larger upward surface (a room is wider
    than it is high, so its floor outspans a wall); z when neither is clearly larger."""
    areas = {}
    for axis in UP_AXES:  # in square metres, by the unit each axis's height suggests
        turned = vertices @ UP_TO_WORLD[axis].T
        areas[axis] = lowest_layer_area(turned, faces) * guess_unit(turned).scale ** 2
    said = (f"too few pieces ({told}); the lowest upward layer: z up {areas['z']:.3g} m^2, "
            f"y up {areas['y']:.3g} m^2")
    if areas["y"] > LAYER_RATIO * areas["z"] and areas["y"] >= FLOOR_AREA:  # a floor, not a box's side
        return UpAxis("y", True, said)
    return UpAxis("z", True, said + ("" if areas["z"] > LAYER_RATIO * areas["y"] else ", z assumed"))


def guess_unit(vertices: np.ndarray) -> Unit:
    """Metres unless the scene's height (z up) makes no sense in metres: then the first unit that makes it a
    plausible room's."""
    height = float(vertices[:, 2].max() - vertices[:, 2].min()) if len(vertices) else 0.0
    if height <= MAX_ROOM_HEIGHT:
        return Unit(1.0, True)
    for scale, name in UNITS:
        if PLAUSIBLE_HEIGHT[0] <= height * scale <= PLAUSIBLE_HEIGHT[1]:
            return Unit(scale, True, f"{height:.4g} units high is no room in metres: read as {name} "
                                     f"(scale {scale:g}); give --scale to override")
    return Unit(1.0, True, f"{height:.4g} units high is no room in metres, centimetres or millimetres: "
                           "read as metres; give --scale")
