"""Small geometry helpers of the simulation: rigid transforms, convex hulls and solid inertia.

No PyBullet here, so that everything can be tested on plain arrays.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspd.geometry import matrix_from_quaternion, quaternion_from_matrix

__all__ = [
    "HullMassProperties",
    "convex_hull_faces",
    "fibonacci_sphere",
    "hull_mass_properties",
    "matrix_from_position_quaternion",
    "position_quaternion_from_matrix",
    "random_rotation",
    "transform_points",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def matrix_from_position_quaternion(
    position: npt.ArrayLike, quaternion: npt.ArrayLike
) -> FloatArray:
    """4×4 homogeneous transform of a translation and a unit quaternion (x, y, z, w)."""
    m = np.eye(4)
    m[:3, :3] = matrix_from_quaternion(quaternion)
    m[:3, 3] = np.asarray(position, dtype=np.float64)
    return m


def position_quaternion_from_matrix(
    matrix: npt.ArrayLike,
) -> tuple[list[float], list[float]]:
    """(translation, quaternion (x, y, z, w)) of a 4×4 transform, as lists PyBullet takes."""
    m = np.asarray(matrix, dtype=np.float64)
    return m[:3, 3].tolist(), quaternion_from_matrix(m[:3, :3]).tolist()


def transform_points(a_from_b: npt.ArrayLike, points_in_b: npt.ArrayLike) -> FloatArray:
    """Points (N×3) of frame b expressed in frame a."""
    m = np.asarray(a_from_b, dtype=np.float64)
    p = np.asarray(points_in_b, dtype=np.float64).reshape(-1, 3)
    return p @ m[:3, :3].T + m[:3, 3]


def random_rotation(rng: np.random.Generator) -> FloatArray:
    """A 3×3 rotation drawn uniformly from SO(3)."""
    q = rng.normal(size=4)
    return matrix_from_quaternion(q / np.linalg.norm(q))


def fibonacci_sphere(count: int, radius: float = 1.0) -> FloatArray:
    """``count`` nearly evenly spread points on a sphere centred at the origin."""
    i = np.arange(count, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * i / count
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def convex_hull_faces(points: npt.ArrayLike) -> IntArray:
    """Triangles (F×3 indices into ``points``) of the convex hull, outward counter-clockwise.

    Incremental construction; points within a relative tolerance of a face count as inside.
    Returns an empty (0×3) array when the points span no volume (fewer than four, or flat).
    The faces depend on the points' shape only (not their place or size), so the hulls of the
    last few thousand shapes are remembered: a rescaled or moved object costs nothing again.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 4:
        return np.zeros((0, 3), dtype=np.int64)
    span = float(np.max(np.ptp(p, axis=0)))
    if span <= 0.0:
        return np.zeros((0, 3), dtype=np.int64)
    shape = np.round((p - p.min(axis=0)) / span, 12)
    return _hull_of_shape(shape.tobytes(), len(p)).copy()


@functools.lru_cache(maxsize=4096)
def _hull_of_shape(key: bytes, count: int) -> IntArray:
    return _convex_hull_faces(np.frombuffer(key, dtype=np.float64).reshape(count, 3))


def _convex_hull_faces(p: FloatArray) -> IntArray:
    empty = np.zeros((0, 3), dtype=np.int64)
    if len(p) < 4:
        return empty
    scale = float(np.max(np.ptp(p, axis=0)))
    if scale <= 0.0:
        return empty
    eps = 1e-9 * scale
    i0 = int(np.argmin(p[:, 0]))
    i1 = int(np.argmax(np.linalg.norm(p - p[i0], axis=1)))
    line = p[i1] - p[i0]
    i2 = int(np.argmax(np.linalg.norm(np.cross(p - p[i0], line), axis=1)))
    normal = np.cross(line, p[i2] - p[i0])
    if np.linalg.norm(normal) <= eps * scale:
        return empty
    heights = (p - p[i0]) @ normal
    i3 = int(np.argmax(np.abs(heights)))
    if abs(heights[i3]) <= eps * np.linalg.norm(normal):
        return empty
    if heights[i3] > 0.0:  # make (i0, i1, i2) face away from i3
        i1, i2 = i2, i1
    faces: list[tuple[int, int, int]] = [(i0, i1, i2), (i0, i3, i1), (i1, i3, i2), (i2, i3, i0)]

    def plane(face: tuple[int, int, int]) -> tuple[FloatArray, float]:
        a, b, c = p[face[0]], p[face[1]], p[face[2]]
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        return n, float(n @ a)

    planes = [plane(f) for f in faces]
    normals = np.array([n for n, _ in planes])
    offsets = np.array([d for _, d in planes])
    for index in range(len(p)):
        if index in (i0, i1, i2, i3):
            continue
        visible = normals @ p[index] - offsets > eps
        if not visible.any():
            continue
        seen = [faces[k] for k in np.flatnonzero(visible)]
        edges = {(f[j], f[(j + 1) % 3]) for f in seen for j in range(3)}
        horizon = [e for e in edges if (e[1], e[0]) not in edges]
        keep = np.flatnonzero(~visible)
        faces = [faces[k] for k in keep] + [(a, b, index) for a, b in horizon]
        new = [plane(f) for f in faces[len(keep) :]]
        normals = np.concatenate([normals[keep], np.array([n for n, _ in new])])
        offsets = np.concatenate([offsets[keep], np.array([d for _, d in new])])
    return np.asarray(faces, dtype=np.int64)


@dataclass(frozen=True)
class HullMassProperties:
    """Volume, centroid and inertia of the solid convex hull of a point set at unit density.

    ``inertia_about_origin`` is the 3×3 inertia tensor about the origin of the points' frame
    (multiply by the density to get kg·m²).
    """

    volume: float
    centroid: FloatArray
    inertia_about_origin: FloatArray


_CANONICAL_COVARIANCE = (np.ones((3, 3)) + np.eye(3)) / 120.0


def hull_mass_properties(points: npt.ArrayLike) -> HullMassProperties:
    """Mass properties of the solid convex hull of ``points`` (N×3) at unit density."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    faces = convex_hull_faces(p)
    if len(faces) == 0:
        return HullMassProperties(0.0, p.mean(axis=0) if len(p) else np.zeros(3), np.zeros((3, 3)))
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    dets = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 × signed volume of (0, a, b, c)
    volume = float(dets.sum() / 6.0)
    centroid = (dets[:, None] * (a + b + c)).sum(axis=0) / (24.0 * volume)
    basis = np.stack([a, b, c], axis=2)  # columns a, b, c
    covariance = np.einsum("k,kij,jl,kml->im", dets, basis, _CANONICAL_COVARIANCE, basis)
    inertia = np.trace(covariance) * np.eye(3) - covariance
    return HullMassProperties(volume, centroid, inertia)
