"""Open3D geometry for the render process: the scene by class or material, the body, contacts, markers."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from app.geometry import PALETTE, BodyArrays, SceneArrays, wall_boxes
from paak.classes import WALL
from paak.transforms import transform_points

CHOSEN_COLOUR = (0.95, 0.35, 0.1)
CANDIDATE_COLOUR = (0.2, 0.45, 0.85)
PICKED_COLOUR = (1.0, 0.8, 0.0)
EXCLUDED_COLOUR = (0.85, 0.1, 0.1)


def _mesh(vertices: np.ndarray, faces: np.ndarray) -> o3d.geometry.TriangleMesh:
    """An Open3D mesh of vertices [V, 3] and faces [F, 3], given to it as the float64 and int32 arrays it keeps:
    any other dtype takes Open3D's element-by-element path, 40 ms instead of 2 for a body's vertices."""
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.ascontiguousarray(vertices, np.float64)),
                                     o3d.utility.Vector3iVector(np.ascontiguousarray(faces, np.int32)))


def _flat_mesh(vertices: np.ndarray, faces: np.ndarray, face_colours: np.ndarray) -> o3d.geometry.TriangleMesh:
    """Unshared vertices so each triangle is flat and one colour."""
    corners = vertices[faces].reshape(-1, 3)
    mesh = _mesh(corners, np.arange(len(corners)).reshape(-1, 3))
    mesh.vertex_colors = o3d.utility.Vector3dVector(np.repeat(face_colours, 3, axis=0).astype(np.float64))
    mesh.compute_vertex_normals()
    return mesh


def scene_parts(mesh: SceneArrays, by_class: bool) -> tuple[o3d.geometry.TriangleMesh, list[tuple[np.ndarray, object]]]:
    """The non-wall part of the scene and each wall object (its bounding box [2, 3], mesh), by class or material."""
    colours = PALETTE[mesh.face_class] if by_class else mesh.face_colour
    is_wall = np.isin(mesh.face_object, mesh.wall_objects) | (mesh.face_class == WALL)
    rest = _flat_mesh(mesh.vertices, mesh.faces[~is_wall], colours[~is_wall])
    walls = []
    for obj, box in wall_boxes(mesh):
        faces = is_wall & (mesh.face_object == obj)
        walls.append((box, _flat_mesh(mesh.vertices, mesh.faces[faces], colours[faces])))
    return rest, walls


def box_outline(boxes: list[np.ndarray], colour: tuple[float, float, float]) -> o3d.geometry.LineSet:
    """The edges of boxes [2, 3] as lines in one colour."""
    lines = o3d.geometry.LineSet()
    for low, high in boxes:
        lines += o3d.geometry.LineSet.create_from_axis_aligned_bounding_box(
            o3d.geometry.AxisAlignedBoundingBox(low.astype(np.float64), high.astype(np.float64)))
    lines.paint_uniform_color(colour)
    return lines


def body_mesh(body: BodyArrays, frame: int, transform: np.ndarray,
              colour: tuple[float, float, float]) -> o3d.geometry.TriangleMesh:
    """The body at one frame, placed in the world, smooth shaded in its actor's colour."""
    mesh = _mesh(transform_points(body.vertices[frame], transform), body.faces)
    mesh.compute_vertex_normals()
    mesh.paint_uniform_color(colour)
    return mesh


def contact_points(body: BodyArrays, frame: int, transform: np.ndarray) -> o3d.geometry.PointCloud | None:
    """The sampled vertices in contact (probability above 0.5) at one frame, coloured by their class."""
    touching = body.contact[frame] > 0.5
    if not touching.any():
        return None
    points = transform_points(body.vertices[frame, body.sample[touching]], transform)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    cloud.colors = o3d.utility.Vector3dVector(PALETTE[body.class_labels[frame, touching]])
    return cloud


def candidate_markers(anchor: np.ndarray, transforms: list[np.ndarray], chosen: int) -> o3d.geometry.TriangleMesh:
    """A disc and an arrow along the body's heading (clip +x) per candidate; the chosen one larger and orange."""
    markers = o3d.geometry.TriangleMesh()
    for index, transform in enumerate(transforms):
        scale = 1.4 if index == chosen else 1.0
        disc = o3d.geometry.TriangleMesh.create_cylinder(radius=0.09 * scale, height=0.02)
        arrow = o3d.geometry.TriangleMesh.create_arrow(cylinder_radius=0.02 * scale, cone_radius=0.045 * scale,
                                                       cylinder_height=0.16 * scale, cone_height=0.09 * scale)
        arrow.rotate(o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.pi / 2, 0.0)), center=(0, 0, 0))
        arrow.translate((0.0, 0.0, 0.03))
        marker = disc + arrow
        marker.rotate(transform[:3, :3], center=(0, 0, 0))
        marker.translate(transform_points(anchor, transform) + np.array([0.0, 0.0, 0.02]))
        marker.paint_uniform_color(CHOSEN_COLOUR if index == chosen else CANDIDATE_COLOUR)
        markers += marker
    markers.compute_vertex_normals()
    return markers
