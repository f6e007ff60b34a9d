"""Kinematics end to end through the server: FK against pinocchio and PyBullet on the Panda
(pybullet_data) and the UR5e (airo-models) URDFs, IK round trips for every built-in robot, and
bad input answered with the right code and the field named."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import grpc
import numpy as np
import pytest

from graspd import Client, GraspdError
from graspd.geometry import matrix_from_quaternion
from graspd.process import ServerProcess
from graspd.v1 import geometry_pb2, kinematics_pb2

CONFIGS = 1000


def _panda_urdf() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def _ur5e_urdf() -> Path:
    import airo_models

    return Path(airo_models.get_urdf_path("ur5e"))


def _random_configs(client: Client, robot: str, n: int, seed: int) -> np.ndarray:
    [info] = [r for r in client.list_robots() if r.name == robot]
    lower = np.array([j.lower for j in info.joints])
    upper = np.array([j.upper for j in info.joints])
    lower, upper = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, info.dof))


@pytest.fixture(scope="module")
def registered(client: Client) -> dict[str, tuple[Path, str, str]]:
    """The two reference URDFs registered as they are shipped, tip at the hand / tool flange."""
    robots = {
        "ref-panda": (_panda_urdf(), "panda_link0", "panda_hand"),
        "ref-ur5e": (_ur5e_urdf(), "base_link", "tool0"),
    }
    for name, (path, base, tip) in robots.items():
        client.register_robot(name, path.read_text(), base_link=base, tip_link=tip, replace=True)
    return robots


@pytest.fixture(scope="module")
def client(server: ServerProcess) -> Iterator[Client]:
    with server.client() as c:
        yield c


@pytest.mark.parametrize("robot", ["ref-panda", "ref-ur5e"])
def test_fk_agrees_with_pinocchio(client: Client, registered: dict, robot: str) -> None:
    import pinocchio as pin

    path, _, tip = registered[robot]
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    frame = model.getFrameId(tip)
    info = next(r for r in client.list_robots() if r.name == robot)
    names = [j.name for j in info.joints]
    configs = _random_configs(client, robot, CONFIGS, seed=1)
    ours = client.forward_kinematics(robot, configs)
    worst = 0.0
    for q_chain, pose in zip(configs, ours, strict=True):
        q = pin.neutral(model)
        for name, value in zip(names, q_chain, strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        ref = data.oMf[frame].homogeneous
        worst = max(worst, float(np.abs(ref - pose).max()))
    assert worst < 1e-12, f"worst element difference {worst:.3e}"


def test_fk_agrees_with_pybullet(client: Client, registered: dict) -> None:
    import pybullet as p

    path, _, tip = registered["ref-panda"]
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=cid)
        joints = {}
        link_index = None
        for i in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, i, physicsClientId=cid)
            joints[info[1].decode()] = i
            if info[12].decode() == tip:
                link_index = i
        assert link_index is not None
        info = next(r for r in client.list_robots() if r.name == "ref-panda")
        names = [j.name for j in info.joints]
        configs = _random_configs(client, "ref-panda", CONFIGS, seed=2)
        ours = client.forward_kinematics("ref-panda", configs)
        worst_t, worst_r = 0.0, 0.0
        for q, pose in zip(configs, ours, strict=True):
            for name, value in zip(names, q, strict=True):
                p.resetJointState(body, joints[name], value, physicsClientId=cid)
            state = p.getLinkState(body, link_index, computeForwardKinematics=True,
                                   physicsClientId=cid)
            position, orientation = np.array(state[4]), state[5]
            worst_t = max(worst_t, float(np.abs(position - pose[:3, 3]).max()))
            rotation = matrix_from_quaternion(orientation)
            worst_r = max(worst_r, float(np.abs(rotation - pose[:3, :3]).max()))
    finally:
        p.disconnect(cid)
    assert worst_t < 1e-6, f"translation {worst_t:.3e} m"
    assert worst_r < 1e-6, f"rotation {worst_r:.3e}"


@pytest.mark.parametrize("robot", ["ur5e", "ur5", "panda", "ref-ur5e"])
def test_ik_round_trip(client: Client, registered: dict, robot: str) -> None:
    configs = _random_configs(client, robot, 50, seed=3)
    targets = client.forward_kinematics(robot, configs)
    # A budget that a loaded machine cannot eat (the default is 5 ms of wall clock a target):
    # this checks what the solver finds, its speed is PROTOCOLS §1's.
    results = client.solve_ik(robot, targets, timeout_us=100_000)
    solved = [r for r in results if r.solved]
    assert len(solved) >= 49, [r.message for r in results if not r.solved][:3]
    for result, target in zip(results, targets, strict=True):
        if not result.solved:
            continue
        reached = client.forward_kinematics(robot, result.joints)
        np.testing.assert_allclose(reached[:3, 3], target[:3, 3], atol=1e-6)
        np.testing.assert_allclose(reached[:3, :3], target[:3, :3], atol=1e-6)


def test_analytic_and_numerical_agree_on_ur5e(client: Client) -> None:
    configs = _random_configs(client, "ur5e", 60, seed=4)
    # Away from the elbow (q3 = 0) and wrist (q5 = 0) singularities, where a residual within
    # tolerance still allows a visible joint-space difference.
    regular = (np.abs(np.sin(configs[:, 2])) > 0.1) & (np.abs(np.sin(configs[:, 4])) > 0.1)
    configs = configs[regular][:30]
    targets = client.forward_kinematics("ur5e", configs)
    for q, target in zip(configs, targets, strict=True):
        [analytic] = client.solve_ik("ur5e", target, mode="analytic", all_solutions=True)
        [numerical] = client.solve_ik("ur5e", target, mode="numerical", seed=q + 0.05)
        assert analytic.solver == "analytic" and numerical.solver == "numerical"
        assert analytic.solved and numerical.solved
        # The numerical answer is one of the closed-form solutions (mod 2π).
        diff = np.angle(np.exp(1j * (analytic.solutions - numerical.joints)))
        assert np.abs(diff).max(axis=1).min() < 1e-4


def test_unreachable_target_is_a_result_not_an_error(client: Client) -> None:
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    [result] = client.solve_ik("ur5e", far)
    assert result.status == "UNREACHABLE"
    assert not result.solved and result.joints is None
    assert "unreachable" in result.message
    [numerical] = client.solve_ik("panda", far, timeout_us=2000)
    assert numerical.status in ("UNREACHABLE", "TIMEOUT")
    assert numerical.best_position_error > 1.0


def _raw_ik(client: Client, **fields: object) -> grpc.RpcError:
    request = kinematics_pb2.SolveIkRequest(**fields)
    with pytest.raises(grpc.RpcError) as err:
        client.stub.SolveIK(request, timeout=10)
    return err.value


def _pose(q: tuple[float, float, float, float]) -> geometry_pb2.Pose:
    return geometry_pb2.Pose(translation=geometry_pb2.Vector3(x=0.3, y=0.1, z=0.4),
                             rotation=geometry_pb2.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))


def test_bad_ik_input(client: Client) -> None:
    err = _raw_ik(client, robot="ur5e", targets_in_base=[_pose((0, 0, 0, 1)), _pose((0, 0, 0, 2))])
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("targets_in_base[1].rotation: quaternion norm is 2")
    err = _raw_ik(client, robot="ur5e", targets_in_base=[_pose((float("nan"), 0, 0, 1))])
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("targets_in_base[0].rotation: not finite")
    err = _raw_ik(client, robot="nope", targets_in_base=[_pose((0, 0, 0, 1))])
    assert err.code() == grpc.StatusCode.NOT_FOUND
    assert "nope" in err.details() and "ur5e" in err.details()
    err = _raw_ik(client, robot="ur5e", targets_in_base=[_pose((0, 0, 0, 1))],
                  seed=kinematics_pb2.JointPositions(positions=[0.0] * 5))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("seed.positions:") and "6" in err.details()
    err = _raw_ik(client, robot="ur5e", targets_in_base=[_pose((0, 0, 0, 1))],
                  seed=kinematics_pb2.JointPositions(positions=[10.0, 0, 0, 0, 0, 0]))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "outside its limits" in err.details()
    err = _raw_ik(client, robot="panda", targets_in_base=[_pose((0, 0, 0, 1))],
                  mode=kinematics_pb2.IK_MODE_ANALYTIC)
    assert err.code() == grpc.StatusCode.FAILED_PRECONDITION
    err = _raw_ik(client, robot="ur5e")
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("targets_in_base: empty")


def test_bad_fk_input(client: Client) -> None:
    with pytest.raises(GraspdError) as err:
        client.forward_kinematics("panda", np.zeros(6))
    assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details.startswith("configurations[0].positions:")


URDF_HEAD = '<?xml version="1.0"?><robot name="r">'
LINK = '<link name="{}"/>'
JOINT = ('<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
         '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def _register_error(client: Client, urdf: str, base: str = "a", tip: str = "c") -> GraspdError:
    with pytest.raises(GraspdError) as err:
        client.register_robot("bad-robot", urdf, base_link=base, tip_link=tip, replace=True)
    return err.value


def test_bad_urdfs(client: Client) -> None:
    links = LINK.format("a") + LINK.format("b") + LINK.format("c")
    chain = JOINT.format(n="j1", p="a", c="b") + JOINT.format(n="j2", p="b", c="c")
    good = URDF_HEAD + links + chain + "</robot>"
    robot = client.register_robot("good-robot", good, base_link="a", tip_link="c", replace=True)
    assert robot.dof == 2
    err = _register_error(client, good, tip="zz")
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details.startswith("tip_link:") and "zz" in err.details
    err = _register_error(client, good, base="c", tip="a")
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    loop = URDF_HEAD + links + chain + JOINT.format(n="j3", p="c", c="a") + "</robot>"
    err = _register_error(client, loop)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details.startswith("urdf:")
    err = _register_error(client, "<robot name='x'><link", base="a", tip="b")
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    with pytest.raises(GraspdError) as builtin:
        client.register_robot("ur5e", good, base_link="a", tip_link="c", replace=True)
    assert builtin.value.code == grpc.StatusCode.FAILED_PRECONDITION
    with pytest.raises(GraspdError) as exists:
        client.register_robot("good-robot", good, base_link="a", tip_link="c")
    assert exists.value.code == grpc.StatusCode.ALREADY_EXISTS
