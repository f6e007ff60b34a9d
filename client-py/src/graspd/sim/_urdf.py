"""Single-link object URDFs rebuilt so that the camera sees what the physics collides with.

PyBullet renders an object's *visual* geometry but collides with its *collision* geometry; in
``pybullet_data`` these differ (detailed meshes against boxes or convex parts), which would let the
depth camera see surfaces the fingers never touch. :func:`build_urdf_object` reads the URDF's
collision geometry and uses it for both: meshes become one convex hull per part of the ``.obj``
(PyBullet's own decomposition of a multi-part mesh), drawn as those hulls; primitives stay
primitives.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pybullet as p

from graspd.sim._geometry import (
    convex_hull_faces,
    fibonacci_sphere,
    matrix_from_position_quaternion,
    transform_points,
)

__all__ = ["UrdfObject", "build_urdf_object", "cylinder_points", "obj_parts", "obj_vertices"]

FloatArray = npt.NDArray[np.float64]

_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


def obj_vertices(path: Path) -> FloatArray:
    """The ``v`` lines of a Wavefront ``.obj`` (N×3)."""
    rows = [line.split()[1:4] for line in path.read_text(errors="replace").splitlines()
            if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def obj_parts(path: Path) -> list[FloatArray]:
    """Vertices of each part (``o``/``g`` group with faces) of a Wavefront ``.obj``."""
    vertices: list[list[float]] = []
    parts: list[set[int]] = [set()]
    for line in path.read_text(errors="replace").splitlines():
        if line.startswith("v "):
            vertices.append([float(v) for v in line.split()[1:4]])
        elif line.startswith(("o ", "g ")):
            if parts[-1]:
                parts.append(set())
        elif line.startswith("f "):
            for item in line.split()[1:]:
                index = int(item.split("/")[0])
                parts[-1].add(index - 1 if index > 0 else len(vertices) + index)
    table = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return [table[sorted(part)] for part in parts if part]


def _hull_mesh(parts: list[FloatArray]) -> tuple[list[list[float]], list[int]]:
    """One triangle mesh (vertices, indices) of the convex hulls of the parts."""
    vertices: list[list[float]] = []
    indices: list[int] = []
    for part in parts:
        faces = convex_hull_faces(part)
        if len(faces) == 0:
            continue
        used, inverse = np.unique(faces.ravel(), return_inverse=True)
        indices.extend((inverse + len(vertices)).tolist())
        vertices.extend(part[used].tolist())
    return vertices, indices


def cylinder_points(radius: float, length: float, count: int = 48) -> FloatArray:
    """Points on the two rims of a cylinder along z centred at the origin."""
    angles = 2.0 * np.pi * np.arange(count) / count
    rim = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
    return np.concatenate([np.column_stack([rim, np.full(count, -length / 2)]),
                           np.column_stack([rim, np.full(count, length / 2)])])


class UrdfObject:
    """Collision (and matching visual) shape of a URDF link, with its vertices in the link
    frame."""

    def __init__(self, collision: int, visual: int, points_in_link: FloatArray) -> None:
        self.collision = collision
        self.visual = visual
        self.points_in_link = points_in_link


def _floats(text: str | None, default: tuple[float, ...]) -> list[float]:
    return [float(v) for v in text.split()] if text else list(default)


def build_urdf_object(client_id: int, urdf: Path, *, scaling: float = 1.0,
                      rgba: list[float] | None = None) -> UrdfObject:
    """Shapes of the first link of ``urdf``: its collision geometry, seen and felt."""
    cid = client_id
    link = ET.parse(urdf).getroot().find("link")
    if link is None or link.find("collision") is None:
        raise ValueError(f"{urdf}: no link with a collision element")
    collision = link.find("collision")
    assert collision is not None
    origin = collision.find("origin")
    xyz = np.asarray(_floats(origin.get("xyz") if origin is not None else None, (0, 0, 0)))
    rpy = _floats(origin.get("rpy") if origin is not None else None, (0, 0, 0))
    position = (xyz * scaling).tolist()
    orientation = list(p.getQuaternionFromEuler(rpy))
    if rgba is None:
        colour = link.find("visual/material/color")
        rgba = _floats(colour.get("rgba") if colour is not None else None, (0.7, 0.7, 0.7, 1.0))
    geometry = collision.find("geometry")
    shape = geometry[0] if geometry is not None and len(geometry) else None
    if shape is None:
        raise ValueError(f"{urdf}: collision without geometry")
    frame = {"collisionFramePosition": position, "collisionFrameOrientation": orientation}
    visual_frame = {"visualFramePosition": position, "visualFrameOrientation": orientation}
    if shape.tag == "mesh":
        mesh = urdf.parent / shape.get("filename", "")
        scale = (np.asarray(_floats(shape.get("scale"), (1, 1, 1))) * scaling).tolist()
        kind = {"fileName": str(mesh), "meshScale": scale}
        col = p.createCollisionShape(p.GEOM_MESH, **kind, **frame, physicsClientId=cid)
        parts = [part * np.asarray(scale) for part in obj_parts(mesh)]
        hull_vertices, hull_indices = _hull_mesh(parts)
        vis = p.createVisualShape(p.GEOM_MESH, vertices=hull_vertices, indices=hull_indices,
                                  rgbaColor=rgba, **visual_frame, physicsClientId=cid)
        local = np.concatenate(parts)
    elif shape.tag == "box":
        half = (np.asarray(_floats(shape.get("size"), (0, 0, 0))) * scaling / 2).tolist()
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, **frame, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, **visual_frame,
                                  physicsClientId=cid)
        local = _BOX_CORNERS * np.asarray(half)
    elif shape.tag == "sphere":
        radius = float(shape.get("radius", "0")) * scaling
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, **frame,
                                     physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba, **visual_frame,
                                  physicsClientId=cid)
        local = fibonacci_sphere(400, radius)
    elif shape.tag == "cylinder":
        radius = float(shape.get("radius", "0")) * scaling
        length = float(shape.get("length", "0")) * scaling
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length, **frame,
                                     physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=length,
                                  rgbaColor=rgba, **visual_frame, physicsClientId=cid)
        local = cylinder_points(radius, length)
    else:
        raise ValueError(f"{urdf}: unsupported collision geometry <{shape.tag}>")
    if col < 0 or vis < 0:
        raise RuntimeError(f"{urdf}: PyBullet could not create the shapes")
    points = transform_points(matrix_from_position_quaternion(position, orientation), local)
    return UrdfObject(col, vis, points)
