"""Poses between numpy and the wire: 4×4 homogeneous matrices in, ``graspd.v1.Pose`` out, and back.

Quaternions are (x, y, z, w) on the wire, as everywhere in graspd.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from graspd.v1 import geometry_pb2

__all__ = [
    "matrix_from_pose",
    "matrix_from_quaternion",
    "pose_from_matrix",
    "quaternion_from_matrix",
]

FloatArray = npt.NDArray[np.float64]


def quaternion_from_matrix(rotation: npt.ArrayLike) -> FloatArray:
    """Unit quaternion (x, y, z, w) of a 3×3 rotation matrix, with w ≥ 0."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"rotation: expected a 3x3 matrix, got shape {r.shape}")
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4.0]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [s / 4.0, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, s / 4.0, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4.0, (r[1, 0] - r[0, 1]) / s]
    quat = np.asarray(q, dtype=np.float64)
    quat /= np.linalg.norm(quat)
    return -quat if quat[3] < 0.0 else quat


def matrix_from_quaternion(quaternion: npt.ArrayLike) -> FloatArray:
    """3×3 rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(quaternion, dtype=np.float64)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_from_matrix(matrix: npt.ArrayLike) -> geometry_pb2.Pose:
    """``graspd.v1.Pose`` of a 4×4 homogeneous transform."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"pose: expected a 4x4 matrix, got shape {m.shape}")
    x, y, z, w = quaternion_from_matrix(m[:3, :3])
    return geometry_pb2.Pose(
        translation=geometry_pb2.Vector3(x=m[0, 3], y=m[1, 3], z=m[2, 3]),
        rotation=geometry_pb2.Quaternion(x=x, y=y, z=z, w=w),
    )


def matrix_from_pose(pose: geometry_pb2.Pose) -> FloatArray:
    """4×4 homogeneous transform of a ``graspd.v1.Pose``."""
    m = np.eye(4)
    q = pose.rotation
    m[:3, :3] = matrix_from_quaternion([q.x, q.y, q.z, q.w])
    m[:3, 3] = [pose.translation.x, pose.translation.y, pose.translation.z]
    return m
