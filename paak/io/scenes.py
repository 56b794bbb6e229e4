"""Scene readers: glTF/GLB, PLY and OBJ triangles with a semantic class and an object per face."""

from __future__ import annotations

import fnmatch
import hashlib
import json
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib

from paak.classes import CLASS_INDEX, CLASS_NAMES, MISC
from paak.errors import InputError

LABELS_PATH = Path(__file__).resolve().parents[2] / "resources" / "labels.json"
SUPPORTED_SUFFIXES = (".glb", ".gltf", ".ply", ".obj")
LABEL_PROPERTIES = ("label", "category")

# glTF is y up; the world is z up: glTF (x, y, z) -> world (x, -z, y) (design section 2).
GLTF_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_COMPONENT_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
                     5126: np.float32}
_TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_TRIANGLES = 4


@dataclass(frozen=True)
class Material:
    """A surface material as an exporter needs it: name and base colour RGBA in [0, 1]."""

    name: str
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)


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
    digest: str = ""  # SHA-256 of the file bytes, sidecar bytes, scale and labels

    def object_faces(self, index: int) -> np.ndarray:
        """The triangles [k, 3] of one object."""
        return self.faces[self.face_object == index]

    @property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds [[min xyz], [max xyz]] of the vertices."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


@dataclass
class _Part:
    """Triangles of one primitive, already in the world frame, before the scene arrays are joined."""

    vertices: np.ndarray
    faces: np.ndarray
    material: int
    colors: np.ndarray | None
    object_index: int


# ---------------------------------------------------------------- labels


@dataclass(frozen=True)
class LabelRules:
    """Name -> class rules: override globs (checked first, in order) then the keyword table."""

    overrides: tuple[tuple[str, int], ...]
    keywords: tuple[tuple[str, int], ...]

    def classify(self, names: list[str]) -> int | None:
        """Class of the first name (node name first, then mesh name) that a rule matches, or None."""
        names = [n for n in names if n]
        for pattern, cls in self.overrides:
            if any(fnmatch.fnmatchcase(n.lower(), pattern) for n in names):
                return cls
        for name in names:
            cls = _keyword_class(name, self.keywords)
            if cls is not None:
                return cls
        return None


def _tokens(name: str) -> list[str]:
    """Lower-case words of a name: 'cabinetBed_2' -> ['cabinet', 'bed', '2']."""
    return [t.lower() for t in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", name)]


def _keyword_class(name: str, keywords: tuple[tuple[str, int], ...]) -> int | None:
    """First keyword rule equal to a token of the name, else the longest keyword inside the name."""
    tokens = set(_tokens(name))
    tokens |= {t[:-1] for t in tokens if t.endswith("s")} | {t[:-2] for t in tokens if t.endswith("es")}
    for keyword, cls in keywords:
        if keyword in tokens:
            return cls
    lowered = name.lower()
    found = [(len(k), -i, cls) for i, (k, cls) in enumerate(keywords) if len(k) >= 3 and k in lowered]
    return max(found)[2] if found else None


@cache
def _keyword_table() -> tuple[tuple[str, int], ...]:
    """The keyword rules of resources/labels.json, in priority order."""
    data = json.loads(LABELS_PATH.read_text())
    return tuple((keyword.lower(), CLASS_INDEX[name]) for keyword, name in data["rules"])


def _override_rules(path: Path | None, mapping: Any) -> tuple[tuple[str, int], ...]:
    """Validate a {glob: class name} mapping (from a sidecar or the labels argument)."""
    if not isinstance(mapping, dict):
        raise InputError(path, "labels must be a JSON object mapping name patterns to class names")
    rules = []
    for pattern, name in mapping.items():
        if not isinstance(name, str) or name not in CLASS_INDEX:
            raise InputError(path, f"unknown class {name!r} for pattern {pattern!r}; "
                                   f"known classes: {', '.join(CLASS_NAMES)}")
        rules.append((str(pattern).lower(), CLASS_INDEX[name]))
    return tuple(rules)


def sidecar_path(path: Path) -> Path:
    """The labels sidecar of a scene file: '<scene>.labels.json' next to it."""
    return path.with_name(path.stem + ".labels.json")


def _read_sidecar(path: Path) -> tuple[dict, bytes]:
    """The sidecar's mapping and raw bytes ({} and b'' when there is none)."""
    side = sidecar_path(path)
    if not side.is_file():
        return {}, b""
    raw = side.read_bytes()
    try:
        return json.loads(raw), raw
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(side, f"labels sidecar is not valid JSON ({error})") from None


def _label_rules(path: Path, labels: dict[str, str] | None) -> tuple[LabelRules, bytes]:
    """Rules for a scene: labels argument, then sidecar, then keyword table; plus the sidecar bytes."""
    sidecar, raw = _read_sidecar(path)
    overrides = _override_rules(None, labels or {}) + _override_rules(sidecar_path(path), sidecar)
    return LabelRules(overrides, _keyword_table()), raw


# ---------------------------------------------------------------- public entry point


def load_scene_mesh(path: str | Path, scale: float = 1.0, labels: dict[str, str] | None = None) -> SceneMesh:
    """Read a glTF/GLB, PLY or OBJ scene into world-frame triangles with per-face class and object."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "file not found")
    if not path.is_file():
        raise InputError(path, "not a file")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise InputError(path, f"unsupported scene format {suffix or '(none)'!r}; "
                               f"use one of {', '.join(SUPPORTED_SUFFIXES)}")
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(path, f"scale must be a positive number, got {scale}")
    rules, sidecar_bytes = _label_rules(path, labels)
    data = path.read_bytes()
    reader = _read_gltf if suffix in (".glb", ".gltf") else _read_trimesh
    mesh = reader(path, data, rules)
    digest = hashlib.sha256()
    settings = f"{float(scale)!r}|{json.dumps(labels, sort_keys=True)}".encode()
    for chunk in (data, sidecar_bytes, settings):
        digest.update(hashlib.sha256(chunk).digest())
    return _finish(path, mesh, scale, digest.hexdigest())


def _finish(path: Path, mesh: SceneMesh, scale: float, digest: str) -> SceneMesh:
    """Validate, scale and stamp a freshly read mesh."""
    if len(mesh.faces) == 0:
        raise InputError(path, "the scene has no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise InputError(path, "the scene has NaN or infinite vertex coordinates")
    vertices = (mesh.vertices.astype(np.float64) * scale).astype(np.float32)
    fields = {**mesh.__dict__, "vertices": vertices, "source": str(path), "digest": digest}
    return SceneMesh(**fields)


def _assemble(parts: list[_Part], names: list[str], classes: list[int], materials: list[Material],
              warnings: list[str]) -> SceneMesh:
    """Join per-primitive parts into one SceneMesh."""
    parts = [p for p in parts if len(p.faces)]
    if not parts:
        return SceneMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64), np.zeros(0, np.int64),
                         np.zeros(0, np.int64), names, np.asarray(classes, np.int64), np.zeros(0, np.int64),
                         materials, None, warnings)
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
    )


# ---------------------------------------------------------------- glTF / GLB


def _parse_gltf(path: Path, data: bytes) -> pygltflib.GLTF2:
    """Parse glTF JSON or GLB bytes; InputError when they are not a glTF file."""
    if path.suffix.lower() == ".glb" and data[:4] != b"glTF":
        raise InputError(path, "not a GLB file (missing 'glTF' header)")
    try:
        if data[:4] == b"glTF":
            gltf = pygltflib.GLTF2.load_from_bytes(data)
        else:
            gltf = pygltflib.GLTF2.from_json(data.decode("utf-8"))
    except Exception as error:  # pygltflib raises anything from struct.error to KeyError on bad bytes
        raise InputError(path, f"corrupt glTF file ({type(error).__name__}: {error})") from None
    if gltf is None:
        raise InputError(path, "corrupt glTF file")
    return gltf


def _buffer_bytes(path: Path, gltf: pygltflib.GLTF2, index: int) -> bytes:
    """The bytes of one glTF buffer: GLB blob, data URI or file next to the scene."""
    buffer = gltf.buffers[index]
    if buffer.uri is None:
        blob = gltf.binary_blob()
        if blob is None:
            raise InputError(path, "corrupt GLB file (missing binary chunk)")
        return blob
    if buffer.uri.startswith("data:"):
        return gltf.decode_data_uri(buffer.uri)
    file = path.parent / buffer.uri
    if not file.is_file():
        raise InputError(path, f"buffer file {buffer.uri!r} not found")
    return file.read_bytes()


def _accessor(path: Path, gltf: pygltflib.GLTF2, buffers: dict[int, bytes], index: int) -> np.ndarray:
    """Decode one accessor into a [count, components] float or int array."""
    try:
        acc = gltf.accessors[index]
        if acc.sparse is not None or acc.bufferView is None:
            raise InputError(path, f"accessor {index}: sparse or buffer-less accessors are not supported")
        view = gltf.bufferViews[acc.bufferView]
        if view.buffer not in buffers:
            buffers[view.buffer] = _buffer_bytes(path, gltf, view.buffer)
        dtype = np.dtype(_COMPONENT_DTYPES[acc.componentType]).newbyteorder("<")
        width = _TYPE_SIZES[acc.type]
        item = dtype.itemsize * width
        stride = view.byteStride or item
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        end = start + stride * (acc.count - 1) + item if acc.count else start
        raw = buffers[view.buffer]
        if end > len(raw) or end > (view.byteOffset or 0) + view.byteLength:
            raise InputError(path, f"accessor {index} reads past the end of its buffer")
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(raw, np.uint8, end - start, start), (acc.count, item), (stride, 1))
        values = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width)
    except (IndexError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"corrupt glTF accessor {index} ({error})") from None
    if acc.normalized and dtype.kind in "iu":
        return values.astype(np.float32) / np.iinfo(dtype).max
    return values


def _local_matrix(node: pygltflib.Node) -> np.ndarray:
    """A node's local 4x4 transform from its matrix or its TRS."""
    if node.matrix is not None and len(node.matrix) == 16:
        return np.asarray(node.matrix, np.float64).reshape(4, 4).T  # glTF matrices are column major
    t = np.asarray(node.translation if node.translation is not None else [0, 0, 0], np.float64)
    x, y, z, w = node.rotation if node.rotation is not None else [0.0, 0.0, 0.0, 1.0]
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    s = np.asarray(node.scale if node.scale is not None else [1, 1, 1], np.float64)
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def _materials(gltf: pygltflib.GLTF2) -> list[Material]:
    """Every glTF material's name and base colour factor, plus a default white one at the end."""
    result = []
    for i, mat in enumerate(gltf.materials or []):
        pbr = mat.pbrMetallicRoughness
        factor = pbr.baseColorFactor if pbr is not None and pbr.baseColorFactor else [1.0, 1.0, 1.0, 1.0]
        result.append(Material(mat.name or f"material_{i}", tuple(float(c) for c in factor)))
    result.append(Material("default"))
    return result


def _read_gltf(path: Path, data: bytes, rules: LabelRules) -> SceneMesh:
    """Traverse the glTF node graph; an object is the highest node whose name a label rule matches."""
    gltf = _parse_gltf(path, data)
    materials = _materials(gltf)
    nodes = gltf.nodes or []
    if gltf.scenes:
        scene_index = gltf.scene if gltf.scene is not None and gltf.scene < len(gltf.scenes) else 0
        roots = list(gltf.scenes[scene_index].nodes or [])
    else:
        children = {c for n in nodes for c in (n.children or [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    names: list[str] = []
    classes: list[int] = []
    parts: list[_Part] = []
    buffers: dict[int, bytes] = {}
    stack = [(r, np.eye(4), None) for r in reversed(roots)]
    visited: set[int] = set()
    while stack:
        index, parent, owner = stack.pop()
        if index in visited or index >= len(nodes):
            raise InputError(path, f"corrupt glTF node graph (node {index} is missing or revisited)")
        visited.add(index)
        node = nodes[index]
        world = parent @ _local_matrix(node)
        mesh = gltf.meshes[node.mesh] if node.mesh is not None and node.mesh < len(gltf.meshes) else None
        node_name = node.name or (mesh.name if mesh is not None and mesh.name else f"node_{index}")
        if owner is None:
            cls = rules.classify([node.name or "", mesh.name if mesh is not None else ""])
            if cls is not None or mesh is not None:
                owner = len(names)
                names.append(node_name)
                classes.append(cls)
        if mesh is not None:
            parts += _mesh_parts(path, gltf, buffers, mesh, world, owner, len(materials) - 1)
        stack += [(c, world, owner) for c in reversed(node.children or [])]
    used = sorted({p.object_index for p in parts if len(p.faces)})
    remap = {old: new for new, old in enumerate(used)}
    for p in parts:
        p.object_index = remap.get(p.object_index, -1)
    names, classes = [names[i] for i in used], [classes[i] for i in used]
    return _assemble(parts, names, [MISC if c is None else c for c in classes], materials,
                     _unlabelled_warning(path, [n for n, c in zip(names, classes, strict=True) if c is None]))


def _unlabelled_warning(path: Path, names: list[str]) -> list[str]:
    """One warning naming (the first few of) the objects no label rule matched."""
    if not names:
        return []
    shown = ", ".join(repr(n) for n in names[:5]) + (", ..." if len(names) > 5 else "")
    return [f"{path.name}: {len(names)} object(s) match no label rule and are 'misc': {shown}"]


def _mesh_parts(path: Path, gltf: pygltflib.GLTF2, buffers: dict[int, bytes], mesh: pygltflib.Mesh,
                world: np.ndarray, owner: int, default_material: int) -> list[_Part]:
    """World-frame triangles of every triangle primitive of a mesh."""
    parts = []
    linear = GLTF_TO_WORLD @ world[:3, :3]
    offset = GLTF_TO_WORLD @ world[:3, 3]
    flip = np.linalg.det(world[:3, :3]) < 0
    for prim in mesh.primitives:
        if (prim.mode if prim.mode is not None else _TRIANGLES) != _TRIANGLES:
            continue
        if prim.extensions and "KHR_draco_mesh_compression" in prim.extensions:
            raise InputError(path, "Draco-compressed meshes are not supported; export without compression")
        if prim.attributes.POSITION is None:
            continue
        positions = _accessor(path, gltf, buffers, prim.attributes.POSITION).astype(np.float64)
        if prim.indices is not None:
            faces = _accessor(path, gltf, buffers, prim.indices).astype(np.int64).reshape(-1, 3)
        else:
            faces = np.arange(len(positions) // 3 * 3, dtype=np.int64).reshape(-1, 3)
        if len(faces) and (faces.min() < 0 or faces.max() >= len(positions)):
            raise InputError(path, f"mesh {mesh.name!r}: triangle index out of range")
        if flip:
            faces = faces[:, ::-1]
        colors = None
        if prim.attributes.COLOR_0 is not None:
            colors = _accessor(path, gltf, buffers, prim.attributes.COLOR_0).astype(np.float32)
            if colors.shape[1] == 3:
                colors = np.concatenate([colors, np.ones((len(colors), 1), np.float32)], axis=1)
        material = prim.material if prim.material is not None and prim.material < default_material \
            else default_material
        parts.append(_Part(positions @ linear.T + offset, faces, material, colors, owner))
    return parts


# ---------------------------------------------------------------- PLY / OBJ


def _read_trimesh(path: Path, data: bytes, rules: LabelRules) -> SceneMesh:
    """PLY/OBJ (z up as stored): classes from a label/category property, object names or the sidecar."""
    if path.suffix.lower() == ".obj":
        return _read_obj(path, data, rules)
    import trimesh

    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types on bad files
        raise InputError(path, f"not a readable mesh ({type(error).__name__}: {error})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(path, "the scene has no triangles")
    return _ply_mesh(path, loaded, rules)


def _read_obj(path: Path, data: bytes, rules: LabelRules) -> SceneMesh:
    """Wavefront OBJ: every 'o' or 'g' name starts an object; polygons are fanned into triangles."""
    vertices: list[list[float]] = []
    groups: dict[str, list[list[int]]] = {}
    current = path.stem
    try:
        for line in data.decode("utf-8", errors="replace").splitlines():
            fields = line.split()
            if not fields:
                continue
            if fields[0] == "v":
                vertices.append([float(x) for x in fields[1:4]])
            elif fields[0] in ("o", "g") and len(fields) > 1:
                current = " ".join(fields[1:])
            elif fields[0] == "f":
                ids = [int(f.split("/")[0]) for f in fields[1:]]
                ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
                fan = ([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
                groups.setdefault(current, []).extend(fan)
    except (ValueError, IndexError) as error:
        raise InputError(path, f"not a readable OBJ file ({error})") from None
    points = np.asarray(vertices, np.float64).reshape(-1, 3)
    names = [n for n, faces in groups.items() if faces]
    parts = []
    for i, name in enumerate(names):
        faces = np.asarray(groups[name], np.int64)
        if faces.min() < 0 or faces.max() >= len(points):
            raise InputError(path, f"object {name!r}: face index out of range")
        parts.append(_Part(points, faces, 0, None, i))
    classes = [rules.classify([name]) for name in names]
    return _assemble(parts, names, [MISC if c is None else c for c in classes], [Material("default")],
                     _unlabelled_warning(path, [n for n, c in zip(names, classes, strict=True) if c is None]))


def _trimesh_colors(geom: Any) -> np.ndarray | None:
    """Per-vertex RGBA colours of a trimesh mesh, if it stores any."""
    if geom.visual.kind != "vertex":
        return None
    return np.asarray(geom.visual.vertex_colors, np.float32) / 255.0


def _ply_mesh(path: Path, geom: Any, rules: LabelRules) -> SceneMesh:
    """A PLY mesh: one object per class from a label property, else one object classed by the sidecar."""
    vertices = np.asarray(geom.vertices, np.float64)
    faces = np.asarray(geom.faces, np.int64)
    face_class = _ply_face_labels(path, geom, faces)
    colors = _trimesh_colors(geom)
    if face_class is None:
        cls = rules.classify([path.stem])
        warnings = [] if cls is not None else [f"{path.name}: no label/category property or sidecar "
                                               f"label; everything is 'misc'"]
        cls = MISC if cls is None else cls
        return _assemble([_Part(vertices, faces, 0, colors, 0)], [path.stem], [cls], [Material("default")],
                         warnings)
    present = np.unique(face_class)
    mesh = _assemble([_Part(vertices, faces, 0, colors, 0)], [CLASS_NAMES[c] for c in present],
                     list(present), [Material("default")], [])
    face_object = np.searchsorted(present, face_class)
    return SceneMesh(**{**mesh.__dict__, "face_object": face_object,
                        "face_class": face_class.astype(np.int64)})


def _ply_face_labels(path: Path, geom: Any, faces: np.ndarray) -> np.ndarray | None:
    """Per-face class from a face or vertex label/category property (majority of the 3 vertices)."""
    raw = geom.metadata.get("_ply_raw", {})
    for element, count in (("face", len(faces)), ("vertex", len(geom.vertices))):
        props = raw.get(element, {}).get("data")
        # trimesh keeps ASCII PLY properties as a dict of arrays and binary ones as a structured array
        keys = props.keys() if isinstance(props, dict) else getattr(props, "dtype", np.dtype(int)).names
        name = next((p for p in LABEL_PROPERTIES if p in (keys or ())), None)
        if name is None:
            continue
        values = np.asarray(props[name]).reshape(-1)
        if len(values) != count or values.dtype.kind not in "iu":
            raise InputError(path, f"{element} property {name!r} must hold one integer mpcat40 index "
                                   f"per {element}")
        bad = (values < 0) | (values >= len(CLASS_NAMES))
        if bad.any():
            raise InputError(path, f"{element} property {name!r} has value {values[bad][0]} outside the "
                                   f"mpcat40 range 0..{len(CLASS_NAMES) - 1}")
        if element == "face":
            return values.astype(np.int64)
        a, b, c = (values[faces[:, k]] for k in range(3))
        return np.where((a == b) | (a == c), a, np.where(b == c, b, a)).astype(np.int64)
    return None
