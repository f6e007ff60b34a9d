"""Pose conversions between 4×4 matrices and the wire."""

import numpy as np
import pytest

from graspd.geometry import (
    matrix_from_pose,
    matrix_from_quaternion,
    pose_from_matrix,
    quaternion_from_matrix,
)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return matrix_from_quaternion(q / np.linalg.norm(q))


def test_round_trip_of_random_poses() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        m = np.eye(4)
        m[:3, :3] = _random_rotation(rng)
        m[:3, 3] = rng.normal(size=3)
        back = matrix_from_pose(pose_from_matrix(m))
        np.testing.assert_allclose(back, m, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, np.pi / 2, np.pi, -np.pi / 2, 3.0])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_quaternion_of_axis_rotations(angle: float, axis: int) -> None:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    q = quaternion_from_matrix(r)
    assert q[3] >= 0.0
    assert np.isclose(np.linalg.norm(q), 1.0)
    np.testing.assert_allclose(matrix_from_quaternion(q), r, atol=1e-12)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="4x4"):
        pose_from_matrix(np.eye(3))
    with pytest.raises(ValueError, match="3x3"):
        quaternion_from_matrix(np.eye(4))
