"""Scene readers: glTF/GLB, PLY and OBJ triangles with a semantic class and an object per face.

trimesh reads PLY meshes (vertices, faces, colours). glTF and OBJ are read here, and so is a PLY's label
property: each reader says why trimesh does not do that job. Label rules: ``paak.io.labels``.
"""

from __future__ import annotations

import base64
import hashlib
import json
import struct
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from paak.classes import CLASS_INDEX, CLASS_NAMES, FLOOR_CLASSES
from paak.errors import InputError
from paak.io.formats import is_scene, scene_suffixes
from paak.io.labels import LabelRules, label_rules
from paak.io.orientation import UP_AXES, UP_TO_WORLD, Unit, UpAxis, detect_up, guess_unit
from paak.io.scene_mesh import ClassSource, Material, MeshPart, SceneMesh, assemble
from paak.io.shape_labels import Region, label_by_shape

LABEL_PROPERTIES = ("label", "category")

# glTF is y up; the world is z up: glTF (x, y, z) -> world (x, -z, y) (design section 2).
GLTF_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_COMPONENT_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
                     5126: np.float32}
_TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_TRIANGLES = 4
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
# A PLY header's elements in file order: {name: (count, {property: (type, list count type or None)})}
_PlyElements = dict[str, tuple[int, dict[str, tuple[str, str | None]]]]


# ---------------------------------------------------------------- public entry point


def load_scene_mesh(path: str | Path, scale: float | None = None, labels: dict[str, str] | None = None,
                    up: str | None = None) -> SceneMesh:
    """Read a glTF/GLB, PLY or OBJ scene into world-frame triangles with per-face class and object.

    ``scale`` None guesses the unit from the scene's size (``paak.io.orientation.guess_unit``); ``up`` None
    detects an OBJ's or PLY's up axis from its geometry (glTF is y up by its specification). Objects no label
    rule names are classed from their geometry (``paak.io.shape_labels``)."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "file not found")
    if not path.is_file():
        raise InputError(path, "not a file")
    if not is_scene(path):
        raise InputError(path, f"unsupported scene format {path.suffix.lower() or '(none)'!r}; "
                               f"use one of {', '.join(scene_suffixes())}")
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise InputError(path, f"scale must be a positive number, got {scale}")
    if up is not None and up not in UP_AXES:
        raise InputError(path, f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}")
    rules, sidecar_bytes = label_rules(path, labels)
    data = path.read_bytes()
    mesh = _DECODERS[path.suffix.lower()](path, data, rules)
    if len(mesh.faces) == 0:
        raise InputError(path, "the scene has no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise InputError(path, "the scene has NaN or infinite vertex coordinates")
    mesh = _oriented(path, mesh, up, scale)
    digest = hashlib.sha256()
    # the applied scale and axis, not the request: a z-up file in metres keeps the key it had before detection
    turned = "" if mesh.up is None or mesh.up.axis == "z" else f"|up {mesh.up.axis}"
    settings = f"{float(mesh.unit.scale)!r}|{json.dumps(labels, sort_keys=True)}{turned}".encode()
    for chunk in (data, sidecar_bytes, settings):
        digest.update(hashlib.sha256(chunk).digest())
    return replace(_classed_by_shape(path, mesh), source=str(path), digest=digest.hexdigest())


def _oriented(path: Path, mesh: SceneMesh, up: str | None, scale: float | None) -> SceneMesh:
    """The mesh turned z up (OBJ, PLY: the given or detected axis) and scaled (the given or guessed unit)."""
    vertices = mesh.vertices.astype(np.float64)
    warnings = list(mesh.warnings)
    axis = None
    if path.suffix.lower() in (".glb", ".gltf"):
        if up not in (None, "y"):
            warnings.append(f"{path.name}: glTF is y up by its specification; the up axis {up!r} is not used")
    else:
        axis = UpAxis(up, False, "") if up is not None else detect_up(vertices, mesh.faces, mesh.face_object)
        vertices = vertices @ UP_TO_WORLD[axis.axis].T
        if axis.detected and axis.axis != "z":
            warnings.append(f"{path.name}: read as {axis.axis} up ({axis.evidence}); give --up z to override")
    unit = Unit(float(scale), False) if scale is not None else guess_unit(vertices)
    if unit.evidence:
        warnings.append(f"{path.name}: {unit.evidence}")
    return replace(mesh, vertices=(vertices * unit.scale).astype(np.float32), warnings=warnings, up=axis, unit=unit)


def _classed_by_shape(path: Path, mesh: SceneMesh) -> SceneMesh:
    """Classes from geometry for the objects no rule named (``paak.io.shape_labels``)."""
    unknown = np.array([source.kind == "none" for source in mesh.object_sources], bool)
    if not unknown.any():
        return mesh
    floor_ids = [CLASS_INDEX[name] for name in FLOOR_CLASSES]
    named = ~unknown[mesh.face_object]
    found = label_by_shape(mesh.vertices, mesh.faces, mesh.face_object, unknown,
                           known_floor=named & np.isin(mesh.face_class, floor_ids))
    face_class, object_classes = mesh.face_class.copy(), mesh.object_classes.copy()
    sources = list(mesh.object_sources)
    by_object: dict[int, list[Region]] = {}
    for region in found.regions:
        face_class[region.faces] = region.label.cls
        by_object.setdefault(region.object, []).append(region)
    for index, regions in by_object.items():
        if len(regions) == 1:
            label = regions[0].label
            object_classes[index] = label.cls
            sources[index] = ClassSource("geometry", label.confidence, label.reason)
        else:  # a scan or a merged export: its faces carry the classes, the object as a whole is none of them
            sources[index] = ClassSource("geometry", min(r.label.confidence for r in regions),
                                         f"{len(regions)} regions")
    warnings = list(mesh.warnings)
    names = [mesh.object_names[i] for i in np.flatnonzero(unknown)]
    shown = ", ".join(repr(n) for n in names[:5]) + (", ..." if len(names) > 5 else "")
    warnings.append(f"{path.name}: {len(names)} object(s) match no label rule and are classed from their "
                    f"geometry: {shown} (paak info lists them)")
    kept = [r for regions in by_object.values() if len(regions) > 1 for r in regions]
    return replace(mesh, face_class=face_class, object_classes=object_classes, object_sources=sources,
                   regions=kept, warnings=warnings)



# ---------------------------------------------------------------- glTF / GLB
#
# Read from the glTF JSON and the small accessor decoder below, not with trimesh.load(path, force="scene"),
# because a SceneMesh needs what trimesh's scene drops: it rounds baseColorFactor to 8 bits (0.8962 ->
# 229/255 = 0.8980), its frames have no public link back to glTF nodes, meshes and material indices
# (de-duplicated node and mesh names, random "<node>_<uuid>" frames for multi-primitive meshes, unused
# materials gone), it walks children in reverse order (so the triangle order and the grids' cache keys
# would change), and it zero-fills sparse accessors and checks no triangle index. Nor with pygltflib (which
# writes the exports): decoding the JSON into its dataclasses took 0.14 s of the demo room's 0.145 s load,
# paid by every process that opens a scene; the members read here are few.

_GLB_JSON, _GLB_BIN = 0x4E4F534A, 0x004E4942  # GLB chunk types


@dataclass(frozen=True)
class _Gltf:
    """A parsed glTF: its JSON document and the GLB's binary chunk (None in a .gltf)."""

    document: dict
    blob: bytes | None

    def items(self, name: str) -> list:
        """A top-level array of the document (``nodes``, ``meshes``, ...), empty when absent."""
        return self.document.get(name) or []


def _parse_gltf(path: Path, data: bytes) -> _Gltf:
    """Parse glTF JSON or GLB bytes; InputError when they are not a glTF file."""
    if path.suffix.lower() == ".glb" and data[:4] != b"glTF":
        raise InputError(path, "not a GLB file (missing 'glTF' header)")
    try:
        blob = None
        if data[:4] == b"glTF":
            text, blob = _glb_chunks(data)
        else:
            text = data
        document = json.loads(text)
    except (ValueError, struct.error) as error:  # json.JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise InputError(path, f"corrupt glTF file ({type(error).__name__}: {error})") from None
    if not isinstance(document, dict):
        raise InputError(path, "corrupt glTF file (its JSON is not an object)")
    return _Gltf(document, blob)


def _glb_chunks(data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the binary chunk (if any) of GLB bytes (glTF 2.0, section GLB File Format)."""
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise ValueError(f"GLB version {version}, not 2")
    if length > len(data):
        raise ValueError(f"GLB of {length} bytes cut at {len(data)}")
    chunks: dict[int, bytes] = {}
    offset = 12
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise ValueError(f"chunk at byte {offset} runs past the end")
        chunks.setdefault(kind, data[offset + 8:offset + 8 + size])
        offset += 8 + size
    if _GLB_JSON not in chunks:
        raise ValueError("no JSON chunk")
    return chunks[_GLB_JSON], chunks.get(_GLB_BIN)


def _buffer_bytes(path: Path, gltf: _Gltf, index: int) -> bytes:
    """The bytes of one glTF buffer: GLB blob, data URI or file next to the scene."""
    uri = gltf.items("buffers")[index].get("uri")
    if uri is None:
        if gltf.blob is None:
            raise InputError(path, "corrupt GLB file (missing binary chunk)")
        return gltf.blob
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    file = path.parent / uri
    if not file.is_file():
        raise InputError(path, f"buffer file {uri!r} not found")
    return file.read_bytes()


def _accessor(path: Path, gltf: _Gltf, buffers: dict[int, bytes], index: int) -> np.ndarray:
    """Decode one accessor into a [count, components] float or int array."""
    acc = gltf.items("accessors")[index]
    if acc.get("sparse") is not None or acc.get("bufferView") is None:
        raise InputError(path, f"accessor {index}: sparse or buffer-less accessors are not supported")
    view = gltf.items("bufferViews")[acc["bufferView"]]
    buffer = view["buffer"]
    if buffer not in buffers:
        buffers[buffer] = _buffer_bytes(path, gltf, buffer)
    dtype = np.dtype(_COMPONENT_DTYPES[acc["componentType"]]).newbyteorder("<")
    width = _TYPE_SIZES[acc["type"]]
    count = acc["count"]
    item = dtype.itemsize * width
    stride = view.get("byteStride") or item
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    end = start + stride * (count - 1) + item if count else start
    raw = buffers[buffer]
    if end > len(raw) or end > view.get("byteOffset", 0) + view["byteLength"]:
        raise InputError(path, f"accessor {index} reads past the end of its buffer")
    rows = np.lib.stride_tricks.as_strided(np.frombuffer(raw, np.uint8, end - start, start), (count, item),
                                           (stride, 1))
    values = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
    if acc.get("normalized") and dtype.kind in "iu":
        return values.astype(np.float32) / np.iinfo(dtype.str).max
    return values


def _local_matrix(path: Path, node: dict) -> np.ndarray:
    """A node's local 4x4 transform from its matrix or its TRS (rotation: an x, y, z, w unit quaternion)."""
    matrix = node.get("matrix")
    if matrix is not None and len(matrix) == 16:
        return np.asarray(matrix, np.float64).reshape(4, 4).T  # glTF matrices are column major
    # The quaternion as stored, not renormalised as scipy's Rotation does: that moves vertices of rotated
    # Kenney nodes by up to 2e-7 m, so the committed rooms (scripts/scene_builder.py) would not rebuild to
    # the same bytes and the grids' cache keys would change.
    try:
        x, y, z, w = node.get("rotation", [0.0, 0.0, 0.0, 1.0])
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        m = np.eye(4)
        m[:3, :3] = r * np.asarray(node.get("scale", [1, 1, 1]), np.float64)
        m[:3, 3] = node.get("translation", [0, 0, 0])
    except (TypeError, ValueError) as error:  # a rotation, scale or translation of the wrong length
        raise InputError(path, f"corrupt glTF node {node.get('name')!r} transform ({error})") from None
    return m


def _materials(gltf: _Gltf) -> list[Material]:
    """Every glTF material's name and base colour factor, plus a default white one at the end."""
    result = []
    for i, mat in enumerate(gltf.items("materials")):
        factor = (mat.get("pbrMetallicRoughness") or {}).get("baseColorFactor") or [1.0, 1.0, 1.0, 1.0]
        red, green, blue, alpha = (float(c) for c in factor)
        result.append(Material(mat.get("name") or f"material_{i}", (red, green, blue, alpha)))
    result.append(Material("default"))
    return result


def _read_gltf(path: Path, data: bytes, rules: LabelRules) -> SceneMesh:
    """A glTF's triangles; InputError naming the member when the document has the wrong structure."""
    gltf = _parse_gltf(path, data)
    try:
        return _traverse_gltf(path, gltf, rules)
    except InputError:
        raise
    except (AttributeError, IndexError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"corrupt glTF file ({type(error).__name__}: {error})") from None


def _traverse_gltf(path: Path, gltf: _Gltf, rules: LabelRules) -> SceneMesh:
    """Traverse the glTF node graph; an object is the highest node whose name a label rule matches."""
    materials = _materials(gltf)
    nodes, meshes, scenes = gltf.items("nodes"), gltf.items("meshes"), gltf.items("scenes")
    if scenes:
        scene_index = gltf.document.get("scene")
        scene_index = scene_index if scene_index is not None and scene_index < len(scenes) else 0
        roots = list(scenes[scene_index].get("nodes") or [])
    else:
        children = {c for n in nodes for c in (n.get("children") or [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    names: list[str] = []
    classes: list[tuple[int, str] | None] = []  # None: no rule matched
    parts: list[MeshPart] = []
    buffers: dict[int, bytes] = {}
    stack: list[tuple[int, np.ndarray, int | None]] = [(r, np.eye(4), None) for r in reversed(roots)]
    visited: set[int] = set()
    while stack:
        index, parent, owner = stack.pop()
        if index in visited or index >= len(nodes):
            raise InputError(path, f"corrupt glTF node graph (node {index} is missing or revisited)")
        visited.add(index)
        node = nodes[index]
        world = parent @ _local_matrix(path, node)
        mesh_index = node.get("mesh")
        mesh = meshes[mesh_index] if mesh_index is not None and mesh_index < len(meshes) else None
        mesh_name = mesh.get("name") if mesh is not None else None
        node_name = node.get("name") or mesh_name or f"node_{index}"
        if owner is None:
            cls = rules.match([node.get("name") or "", mesh_name or ""])
            if cls is not None or mesh is not None:
                owner = len(names)
                names.append(node_name)
                classes.append(cls)
        if mesh is not None:
            assert owner is not None  # a mesh node with no owner above it became its own object just now
            parts += _mesh_parts(path, gltf, buffers, mesh, world, owner, len(materials) - 1)
        stack += [(c, world, owner) for c in reversed(node.get("children") or [])]
    used = sorted({p.object_index for p in parts if len(p.faces)})
    remap = {old: new for new, old in enumerate(used)}
    for p in parts:
        p.object_index = remap.get(p.object_index, -1)
    names, classes = [names[i] for i in used], [classes[i] for i in used]
    return assemble(parts, names, classes, materials, [])


def _mesh_parts(path: Path, gltf: _Gltf, buffers: dict[int, bytes], mesh: dict, world: np.ndarray, owner: int,
                default_material: int) -> list[MeshPart]:
    """World-frame triangles of every triangle primitive of a mesh."""
    parts = []
    linear = GLTF_TO_WORLD @ world[:3, :3]
    offset = GLTF_TO_WORLD @ world[:3, 3]
    flip = np.linalg.det(world[:3, :3]) < 0
    for prim in mesh.get("primitives") or []:
        if prim.get("mode", _TRIANGLES) != _TRIANGLES:
            continue
        if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}):
            raise InputError(path, "Draco-compressed meshes are not supported; export without compression")
        attributes = prim.get("attributes") or {}
        if attributes.get("POSITION") is None:
            continue
        positions = _accessor(path, gltf, buffers, attributes["POSITION"]).astype(np.float64)
        if prim.get("indices") is not None:
            faces = _accessor(path, gltf, buffers, prim["indices"]).astype(np.int64).reshape(-1, 3)
        else:
            faces = np.arange(len(positions) // 3 * 3, dtype=np.int64).reshape(-1, 3)
        if len(faces) and (faces.min() < 0 or faces.max() >= len(positions)):
            raise InputError(path, f"mesh {mesh.get('name')!r}: triangle index out of range")
        if flip:
            faces = faces[:, ::-1]
        colors = None
        if attributes.get("COLOR_0") is not None:
            colors = _accessor(path, gltf, buffers, attributes["COLOR_0"]).astype(np.float32)
            if colors.shape[1] == 3:
                colors = np.concatenate([colors, np.ones((len(colors), 1), np.float32)], axis=1)
        material = prim.get("material")
        material = material if material is not None and material < default_material else default_material
        parts.append(MeshPart(positions @ linear.T + offset, faces, material, colors, owner))
    return parts


# ---------------------------------------------------------------- PLY


def _read_ply(path: Path, data: bytes, rules: LabelRules) -> SceneMesh:
    """PLY: one object per class of a label/category property, else one object (classed by the stem or its shape)."""
    import trimesh  # here: about 0.2 s to import, and only PLY needs it

    try:
        geom = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types on bad files
        raise InputError(path, f"not a readable mesh ({type(error).__name__}: {error})") from None
    if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
        raise InputError(path, "the scene has no triangles")
    vertices = np.asarray(geom.vertices, np.float64)
    faces = np.asarray(geom.faces, np.int64)
    visual = geom.visual
    colors = None
    if isinstance(visual, trimesh.visual.ColorVisuals) and visual.kind == "vertex":
        colors = np.asarray(visual.vertex_colors, np.float32) / 255.0
    part = MeshPart(vertices, faces, 0, colors, 0)
    face_class = _ply_face_classes(path, data, faces, len(vertices))
    if face_class is None:
        # the stem by the labels and the sidecar only: a file's name says where it came from, not what is in it
        # ('bedroom.ply' is no bed), so the keyword table does not read it; the shape does
        by_stem = LabelRules(rules.overrides, (), rules.given).match([path.stem])
        return assemble([part], [path.stem], [by_stem], [Material("default")], [])
    present = np.unique(face_class)
    mesh = assemble([part], [CLASS_NAMES[c] for c in present], [(int(c), "file label") for c in present],
                     [Material("default")], [])
    return SceneMesh(**{**mesh.__dict__, "face_object": np.searchsorted(present, face_class),
                        "face_class": face_class})


def _ply_face_classes(path: Path, data: bytes, faces: np.ndarray, num_vertices: int) -> np.ndarray | None:
    """Per-face class from a face or vertex label/category property (majority of the 3 vertices)."""
    found = _ply_label_property(path, data)
    if found is None:
        return None
    element, name, values = found
    if len(values) != (len(faces) if element == "face" else num_vertices):
        raise InputError(path, f"{element} property {name!r} must hold one integer mpcat40 index per {element}")
    bad = (values < 0) | (values >= len(CLASS_NAMES))
    if bad.any():
        raise InputError(path, f"{element} property {name!r} has value {values[bad][0]} outside the "
                               f"mpcat40 range 0..{len(CLASS_NAMES) - 1}")
    if element == "face":
        return values.astype(np.int64)
    a, b, c = (values[faces[:, k]] for k in range(3))
    return np.where((a == b) | (a == c), a, np.where(b == c, b, a)).astype(np.int64)


def _ply_label_property(path: Path, data: bytes) -> tuple[str, str, np.ndarray] | None:
    """(element, property, values) of the first face, else vertex, label/category property; None if none."""
    # Read here: trimesh 4 parses custom PLY properties but keeps them only in its internal
    # metadata["_ply_raw"]; its loader fills neither face_attributes nor vertex_attributes. Only the header
    # and the elements up to the labelled one are read, each list property with one length (triangles).
    head, _, body = data.partition(b"end_header")
    encoding = "ascii"
    elements: _PlyElements = {}
    for words in (line.split() for line in head.decode("ascii", "replace").splitlines()):
        if words[:1] == ["format"] and len(words) > 1:
            encoding = words[1]
        elif words[:1] == ["element"] and len(words) > 2:
            props: dict[str, tuple[str, str | None]] = {}
            elements[words[1]] = (int(words[2]), props)
        elif words[:1] == ["property"] and elements and len(words) > 2:
            props[words[-1]] = (words[-2], words[2] if words[1] == "list" else None)
    for element in ("face", "vertex"):
        props = elements.get(element, (0, {}))[1]
        prop = next((p for p in LABEL_PROPERTIES if p in props), None)
        if prop is not None:
            break
    else:
        return None
    if np.dtype(_PLY_TYPES.get(props[prop][0], "f8")).kind not in "iu" or props[prop][1] is not None:
        raise InputError(path, f"{element} property {prop!r} must hold one integer mpcat40 index per {element}")
    try:
        values = _ply_column(body[body.find(b"\n") + 1:], encoding, elements, element, prop)
    except (IndexError, KeyError, ValueError) as error:
        raise InputError(path, f"cannot read {element} property {prop!r} ({error})") from None
    return element, prop, values


def _ply_column(body: bytes, encoding: str, elements: _PlyElements, element: str, prop: str) -> np.ndarray:
    """One scalar property of one element; every row takes the layout of its element's first row."""
    binary = encoding != "ascii"
    endian = ">" if encoding == "binary_big_endian" else "<"
    tokens = [] if binary else body.split()

    def size(kind: str) -> int:
        """Bytes (binary) or tokens (ASCII) of one value."""
        return np.dtype(_PLY_TYPES[kind]).itemsize if binary else 1

    start = 0  # the element's first byte (binary) or token (ASCII)
    for name, (count, props) in elements.items():
        fields: list[tuple[str, str, int]] = []  # a row: (field, type, values); a list is 'name#' then 'name'
        width = 0
        for key, (kind, count_kind) in props.items():
            length = 1
            if count_kind is not None:
                at = start + width
                length = int(np.frombuffer(body, endian + _PLY_TYPES[count_kind], 1, at)[0] if binary else tokens[at])
                fields.append((key + "#", count_kind, 1))
                width += size(count_kind)
            fields.append((key, kind, length))
            width += length * size(kind)
        if binary:
            rows = np.frombuffer(body, [(f, endian + _PLY_TYPES[k], (n,)) for f, k, n in fields], count, start)
            first = {f: rows[f][:, 0] for f, _, n in fields if n}
            start += count * width
        else:
            table = tokens[start:start + count * width]
            if len(table) < count * width:
                raise ValueError(f"element {name!r} is cut short or mixes lists of different lengths")
            offsets = np.cumsum([0] + [n for _, _, n in fields])
            first = {f: np.array(table[o::width]) for (f, _, n), o in zip(fields, offsets, strict=False) if n}
            start += count * width
        if any((first[f + "#"].astype(np.int64) != n).any() for f, _, n in fields if f + "#" in first):
            raise ValueError(f"element {name!r} mixes lists of different lengths")
        if name == element:
            return first[prop].astype(np.int64)
    raise KeyError(element)


# ---------------------------------------------------------------- OBJ
#
# Read here, not with trimesh: its OBJ loader names an object '<o>_<g>' when both are given (here each 'o'
# or 'g' line starts an object), returns objects in reverse file order, splits vertices by normal and UV
# and triangulates quads as (0 1 2) (2 3 0), so neither the object names nor the arrays would be kept.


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
        parts.append(MeshPart(points, faces, 0, None, i))
    classes = [rules.match([name]) for name in names]
    return assemble(parts, names, classes, [Material("default")], [])


_DECODERS = {".glb": _read_gltf, ".gltf": _read_gltf, ".ply": _read_ply, ".obj": _read_obj}  # every scene suffix
