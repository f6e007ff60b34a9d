"""Robots shared by replicas: two servers on one robot store (``--robot-store``) see each
other's registrations at once and after both restart, and a refused registration leaves no
trace in either of them or in the folder."""

from __future__ import annotations

from pathlib import Path

import grpc
import numpy as np
import pytest

from graspd import GraspdError
from graspd.process import REPO_ROOT, ServerProcess

URDF = (REPO_ROOT / "robots" / "ur5e.urdf").read_text()
TCP = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.15], [0, 0, 0, 1]], dtype=np.float64)
JOINTS = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.4])


def _replicas(store: Path) -> tuple[ServerProcess, ServerProcess]:
    return (ServerProcess(args=["--robot-store", str(store)]),
            ServerProcess(args=["--robot-store", str(store)]))


def test_a_robot_registered_through_one_replica_solves_through_the_other(tmp_path: Path) -> None:
    store = tmp_path / "robots"
    a, b = _replicas(store)
    with a, b, a.client(timeout=30) as ca, b.client(timeout=30) as cb:
        ca.register_robot("cell-arm", URDF, base_link="base_link", tip_link="tool0",
                          tip_from_tcp=TCP)
        assert "cell-arm" in {r.name for r in cb.list_robots()}
        target = ca.forward_kinematics("cell-arm", JOINTS)
        np.testing.assert_allclose(cb.forward_kinematics("cell-arm", JOINTS), target, atol=1e-9)
        solved = cb.solve_ik("cell-arm", target)
        assert solved[0].solved
        # The name is taken for B too.
        with pytest.raises(GraspdError) as taken:
            cb.register_robot("cell-arm", URDF, base_link="base_link", tip_link="tool0")
        assert taken.value.code == grpc.StatusCode.ALREADY_EXISTS
    # Both restarted on the same folder: the robot is still there, with its TCP.
    a, b = _replicas(store)
    with a, b, a.client(timeout=30) as ca, b.client(timeout=30) as cb:
        np.testing.assert_allclose(cb.forward_kinematics("cell-arm", JOINTS), target, atol=1e-9)
        assert ca.solve_ik("cell-arm", target)[0].solved


def test_a_refused_registration_leaves_no_trace(tmp_path: Path) -> None:
    store = tmp_path / "robots"
    a, b = _replicas(store)
    with a, b, a.client(timeout=30) as ca, b.client(timeout=30) as cb:
        before = {r.name for r in ca.list_robots()}
        for kwargs in [{"urdf": "<robot name='x'><link name='a'/></robot>"},
                       {"urdf": URDF, "tip_link": "no_such_link"}]:
            with pytest.raises(GraspdError) as refused:
                ca.register_robot("broken", **{"urdf": URDF, "base_link": "base_link",
                                               "tip_link": "tool0", **kwargs})
            assert refused.value.code == grpc.StatusCode.INVALID_ARGUMENT
        with pytest.raises(GraspdError):
            ca.register_robot("ur5e", URDF, base_link="base_link", tip_link="tool0",
                              replace=True)
        for client in (ca, cb):
            assert {r.name for r in client.list_robots()} == before
            with pytest.raises(GraspdError) as unknown:
                client.forward_kinematics("broken", JOINTS)
            assert unknown.value.code == grpc.StatusCode.NOT_FOUND
        assert sorted(p.name for p in store.iterdir()) == []
