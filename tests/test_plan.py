"""PlanGrasps end to end: a simulated D435 frame of a cluttered table (PyBullet), sent as a
depth image and as a packed cloud, through a real server; constraints, targets, reachability,
determinism, and bad input answered with the field named."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import grpc
import numpy as np
import pytest

from graspd import Client, GraspdError
from graspd.process import ServerProcess
from graspd.sim.camera import DepthFrame
from graspd.sim.frames import simulate_frame
from graspd.v1 import geometry_pb2, grasps_pb2

WORKSPACE = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.3]]


@pytest.fixture(scope="module")
def frame() -> DepthFrame:
    return simulate_frame(seed=7, objects="700-999", clutter=5, rgb=False)


@pytest.fixture(scope="module")
def client(server: ServerProcess) -> Iterator[Client]:
    with server.client(timeout=60) as c:
        yield c


def _depth_kwargs(frame: DepthFrame) -> dict[str, Any]:
    return {**frame.plan_input(), "workspace": WORKSPACE}


def test_depth_and_cloud_give_ranked_grasps(client: Client, frame: DepthFrame) -> None:
    from_depth = client.plan_grasps(**_depth_kwargs(frame))
    from_cloud = client.plan_grasps(points=frame.deproject(),
                                    world_from_camera=frame.world_from_camera, workspace=WORKSPACE)
    for result in (from_depth, from_cloud):
        assert 1 <= len(result.grasps) <= 10
        ranks = [g.rank for g in result.grasps]
        assert ranks == sorted(ranks, reverse=True)
        assert result.counts["objects"] >= 3
        assert result.counts["kept"] == len(result.grasps)
        assert result.counts["sampled"] >= result.counts["candidates"] >= result.counts["kept"]
        for stage in ["decode", "crop", "voxel", "outliers", "plane", "normals", "clusters",
                      "sample", "quality", "nms"]:
            assert stage in result.timings_ms
        assert result.table_plane[2] > 0.99  # the table is the world's z = 0 plane, seen from above
        for g in result.grasps:
            assert 0.0 < g.width <= 0.08
            r = g.pose_in_world[:3, :3]
            np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-5)
            assert np.all(g.pose_in_world[:3, 3] >= np.array(WORKSPACE[0]) - 1e-6)
            assert np.all(g.pose_in_world[:3, 3] <= np.array(WORKSPACE[1]) + 1e-6)
            # Camera and world poses agree through the camera pose.
            np.testing.assert_allclose(frame.world_from_camera @ g.pose_in_camera,
                                       g.pose_in_world, atol=1e-5)
            # The TCP sits on the approach axis, the flange 0.1034 m behind it (Franka Hand).
            np.testing.assert_allclose(g.tcp_in_world[:3, 2], g.pose_in_world[:3, 0], atol=1e-6)
            back = g.tcp_in_world[:3, 3] - g.flange_in_world[:3, 3]
            assert np.isclose(np.linalg.norm(back), 0.1034, atol=1e-6)
    # The invalid pixels of the depth form are dropped and counted.
    assert from_depth.counts["invalid_points"] == int((frame.depth_mm == 0).sum())
    assert from_cloud.counts["invalid_points"] == 0


def test_the_answer_reports_the_gripper(client: Client, frame: DepthFrame) -> None:
    franka = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3)
    assert franka.gripper is not None
    assert franka.gripper.name == "franka_hand"
    assert franka.gripper.max_width == pytest.approx(0.08)
    assert franka.gripper.flange_to_tcp == pytest.approx(0.1034)
    assert franka.gripper.finger_length > 0 and franka.gripper.palm_depth > 0
    robotiq = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3, gripper="robotiq_2f85")
    assert robotiq.gripper is not None
    assert robotiq.gripper.name == "robotiq_2f85"
    assert robotiq.gripper.max_width == pytest.approx(0.085)
    narrow = replace(franka.gripper, name="mine", max_width=0.05)
    custom = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3, gripper=narrow)
    # The server checks the hand in single precision: the same geometry, to float32.
    assert custom.gripper is not None and custom.gripper.name == "custom"
    dims = {k: v for k, v in asdict(custom.gripper).items() if k != "name"}
    asked = {k: v for k, v in asdict(narrow).items() if k != "name"}
    assert dims == pytest.approx(asked, rel=1e-6)
    assert all(g.width <= 0.05 + 1e-6 for g in custom.grasps)


def test_every_grasp_says_how_to_execute_it(client: Client, frame: DepthFrame) -> None:
    default = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3)
    custom = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3, pregrasp_distance=0.05,
                                lift_distance=0.3)
    assert default.grasps and custom.grasps
    for result, (approach_distance, lift_distance) in ((default, (0.10, 0.20)),
                                                        (custom, (0.05, 0.30))):
        assert result.gripper is not None
        for g in result.grasps:
            assert g.approach_distance == pytest.approx(approach_distance)
            assert g.lift_distance == pytest.approx(lift_distance)
            # The hand is checked, and so opened, at the gripper's full opening.
            assert g.opening == pytest.approx(result.gripper.max_width)
            approach = g.tcp_in_world[:3, 2]
            np.testing.assert_allclose(g.pregrasp_tcp_in_world[:3, 3],
                                       g.tcp_in_world[:3, 3] - approach * approach_distance,
                                       atol=1e-9)
            np.testing.assert_allclose(g.lift_tcp_in_world[:3, 3],
                                       g.tcp_in_world[:3, 3] + [0, 0, lift_distance], atol=1e-9)
            np.testing.assert_allclose(g.pregrasp_tcp_in_world[:3, :3], g.tcp_in_world[:3, :3],
                                       atol=1e-12)
    with pytest.raises(GraspdError) as err:
        client.plan_grasps(**_depth_kwargs(frame), lift_distance=-0.1)
    assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details.startswith("motion.lift_distance")


def test_a_known_table_undoes_a_depth_scale_bias(client: Client, frame: DepthFrame) -> None:
    table = (0.0, 0.0, 1.0, 0.0)  # the simulator's table top, world z = 0
    plain = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3)
    assert (plain.depth_scale, plain.depth_scale_points) == (1.0, 0)
    # The same frame from a camera whose depths read 3 % long: the uint16 steps are 1.03 mm.
    biased = {**_depth_kwargs(frame), "depth_scale": 0.00103}
    uncorrected = client.plan_grasps(**biased, max_grasps=3)
    assert abs(uncorrected.table_plane[3]) > 0.01  # the table found centimetres off
    corrected = client.plan_grasps(**biased, max_grasps=3, support_plane=table)
    assert corrected.depth_scale == pytest.approx(1.03, abs=0.002)
    assert corrected.depth_scale_points > 10_000
    assert abs(corrected.table_plane[3]) < 0.002
    assert "depth_scale" in corrected.timings_ms
    unbiased = client.plan_grasps(**_depth_kwargs(frame), max_grasps=3, support_plane=table)
    assert unbiased.depth_scale == pytest.approx(1.0, abs=0.002)
    with pytest.raises(GraspdError) as err:
        client.plan_grasps(**_depth_kwargs(frame), support_plane=(0.0, 0.0, 0.0, 1.0))
    assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details.startswith("support_plane_in_world")
    with pytest.raises(GraspdError) as below:
        client.plan_grasps(**_depth_kwargs(frame), support_plane=(0.0, 0.0, -1.0, 0.0))
    assert below.value.details.startswith("support_plane_in_world: the camera must be above")


def test_same_request_same_answer(client: Client, frame: DepthFrame) -> None:
    a = client.plan_grasps(**_depth_kwargs(frame), seed=3)
    b = client.plan_grasps(**_depth_kwargs(frame), seed=3)
    assert [g.pose_in_world.tolist() for g in a.grasps] == [
        g.pose_in_world.tolist() for g in b.grasps
    ]


def test_top_down_constraint_and_object_target(client: Client, frame: DepthFrame) -> None:
    down = client.plan_grasps(**_depth_kwargs(frame), approach=[0, 0, -1],
                              max_approach_angle=np.radians(30))
    assert down.grasps
    for g in down.grasps:
        assert g.pose_in_world[:3, 0] @ np.array([0, 0, -1]) >= np.cos(np.radians(30)) - 1e-5
    assert down.counts["approach_rejected"] > 0
    target = down.grasps[0].object_id
    only = client.plan_grasps(**_depth_kwargs(frame), object_id=target)
    assert only.grasps and all(g.object_id == target for g in only.grasps)


def test_nan_points_are_dropped_and_counted(client: Client, frame: DepthFrame) -> None:
    points = frame.deproject().copy()
    points[:10] = np.nan
    points[10:15] = 0.0
    result = client.plan_grasps(points=points, world_from_camera=frame.world_from_camera,
                                workspace=WORKSPACE)
    assert result.counts["invalid_points"] == 15
    assert result.grasps


def test_reachable_grasps_carry_joint_paths(client: Client, frame: DepthFrame) -> None:
    world_from_base = np.eye(4)
    world_from_base[:3, 3] = [-0.45, 0.0, 0.0]
    result = client.plan_grasps(**_depth_kwargs(frame), robot="panda",
                                world_from_base=world_from_base, max_grasps=3)
    assert result.grasps
    for g in result.grasps:
        assert g.joints is not None and g.path is not None and len(g.path) == 21
        # The grasp configuration reaches the TCP pose it reports (the Panda's TCP is the hand's).
        reached = client.forward_kinematics("panda", g.joints)
        np.testing.assert_allclose(reached[:3, 3], g.tcp_in_base[:3, 3], atol=2e-4)
        np.testing.assert_allclose(np.linalg.inv(world_from_base) @ g.tcp_in_world, g.tcp_in_base,
                                   atol=1e-6)
        steps = np.abs(np.diff(g.path, axis=0)).max()
        assert steps < 0.35


def _raw(client: Client, request: grasps_pb2.PlanGraspsRequest) -> grpc.RpcError:
    with pytest.raises(grpc.RpcError) as err:
        client.stub.PlanGrasps(request, timeout=30)
    return err.value


def test_bad_input_names_the_field(client: Client, frame: DepthFrame) -> None:
    err = _raw(client, grasps_pb2.PlanGraspsRequest())
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT and err.details().startswith("input:")
    misaligned = grasps_pb2.PointCloud(xyz=b"\0" * 13)
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=misaligned))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("point_cloud.xyz:")
    image = grasps_pb2.DepthImage(
        intrinsics=grasps_pb2.CameraIntrinsics(width=640, height=480, fx=385, fy=385, cx=320,
                                               cy=240),
        encoding=grasps_pb2.DEPTH_ENCODING_UINT16, data=b"\0" * 100)
    err = _raw(client, grasps_pb2.PlanGraspsRequest(depth_image=image))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("depth_image.data:")
    cloud = grasps_pb2.PointCloud(xyz=np.zeros((10, 3), "<f4").tobytes())
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=cloud, gripper_name="spoon"))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT and "spoon" in err.details()
    bad_pose = geometry_pb2.Pose(translation=geometry_pb2.Vector3(),
                                 rotation=geometry_pb2.Quaternion(w=0.5))
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=cloud, world_from_camera=bad_pose))
    assert err.details().startswith("world_from_camera.rotation:")
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=cloud, grasp_model="nope",
                                                    ranking=grasps_pb2.RANKING_LEARNED))
    assert err.code() == grpc.StatusCode.NOT_FOUND and err.details().startswith("grasp_model:")
    with pytest.raises(GraspdError) as unknown:
        client.plan_grasps(**_depth_kwargs(frame), robot="nope")
    assert unknown.value.code == grpc.StatusCode.NOT_FOUND
    assert unknown.value.details.startswith("reachability.robot:")
    with pytest.raises(GraspdError) as missing:
        client.plan_grasps(**_depth_kwargs(frame), object_id=999)
    assert missing.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert missing.value.details.startswith("object_id:")


def test_rerun_recording_of_a_call_changes_nothing(tmp_path: Path, frame: DepthFrame) -> None:
    with ServerProcess(args=["--rerun", f"save:{tmp_path}"]) as server, server.client() as c:
        recorded = c.plan_grasps(**_depth_kwargs(frame), seed=5)
    with ServerProcess() as server, server.client() as c:
        plain = c.plan_grasps(**_depth_kwargs(frame), seed=5)
    assert [g.pose_in_world.tolist() for g in recorded.grasps] == [
        g.pose_in_world.tolist() for g in plain.grasps
    ]
    [rrd] = list(tmp_path.glob("*.rrd"))
    data = rrd.read_bytes()
    assert data[:4] == b"RRF2"
    for entity in [b"plan/0/input", b"plan/0/objects", b"plan/0/grasps", b"plan/0/table",
                   b"plan/0/candidates", b"plan/0/rejected/collided"]:
        assert entity in data


def _cloud(points: np.ndarray) -> grasps_pb2.PointCloud:
    return grasps_pb2.PointCloud(xyz=np.ascontiguousarray(points, "<f4").tobytes())


def test_more_bad_input_and_empty_results(client: Client) -> None:
    # An empty cloud and an all-NaN cloud are no grasps with the counts, not errors.
    no_points = grasps_pb2.PlanGraspsRequest(point_cloud=_cloud(np.zeros((0, 3))))
    empty = client.stub.PlanGrasps(no_points)
    assert len(empty.grasps) == 0 and empty.counts.input_points == 0
    nan = client.stub.PlanGrasps(grasps_pb2.PlanGraspsRequest(
        point_cloud=_cloud(np.full((100, 3), np.nan))))
    assert len(nan.grasps) == 0 and nan.counts.invalid_points == 100
    cloud = _cloud(np.random.default_rng(0).uniform(-0.1, 0.1, (500, 3)) + np.array([0, 0, 0.5]))
    k = grasps_pb2.CameraIntrinsics(width=4, height=2, fx=0, fy=385, cx=2, cy=1)
    image = grasps_pb2.DepthImage(intrinsics=k, encoding=grasps_pb2.DEPTH_ENCODING_UINT16,
                                  data=b"\0" * 16)
    err = _raw(client, grasps_pb2.PlanGraspsRequest(depth_image=image))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("depth_image.intrinsics.fx:")
    inverted = geometry_pb2.Box3(min=geometry_pb2.Vector3(x=1, y=0, z=0),
                                 max=geometry_pb2.Vector3(x=0, y=1, z=1))
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=cloud, workspace_in_world=inverted))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("workspace_in_world:")
    negative = grasps_pb2.GripperGeometry(max_width=0.08, finger_length=-0.05, finger_width=0.02,
                                          finger_thickness=0.01, palm_depth=0.05, palm_width=0.05,
                                          flange_to_tcp=0.1)
    err = _raw(client, grasps_pb2.PlanGraspsRequest(point_cloud=cloud, gripper_geometry=negative))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("gripper_geometry.finger_length:")
    depth = grasps_pb2.DepthImage(
        intrinsics=grasps_pb2.CameraIntrinsics(width=4, height=2, fx=385, fy=385, cx=2, cy=1),
        encoding=grasps_pb2.DEPTH_ENCODING_UINT16, data=np.full(8, 500, "<u2").tobytes())
    mask = grasps_pb2.ImageMask(width=3, height=2, data=b"\1" * 6)
    err = _raw(client, grasps_pb2.PlanGraspsRequest(depth_image=depth, mask=mask))
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.details().startswith("mask.")
