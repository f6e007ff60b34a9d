"""The client against an in-process stand-in of the service (no graspd binary): the typed calls,
the gripper a plan reports, a custom gripper sent, StreamPolicy sessions, errors."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent import futures
from dataclasses import fields, replace

import grpc
import numpy as np
import pytest
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from graspd import Client, GraspdError
from graspd.client import GripperGeometry, PlanResult
from graspd.v1 import grasps_pb2, policy_pb2, service_pb2_grpc

REPORTED = grasps_pb2.GripperGeometry(
    max_width=0.08, min_width=0.0, finger_length=0.045, finger_width=0.02, finger_thickness=0.01,
    palm_depth=0.06, palm_width=0.068, palm_length=0.204, flange_to_tcp=0.1034,
    tcp_to_fingertip=0.0108,
)


class _Planner(service_pb2_grpc.GraspPlannerServicer):
    """Answers PlanGrasps with one grasp and the gripper asked for (``custom`` for a geometry),
    StreamPolicy with twice each observation, and refuses StepPolicy."""

    def __init__(self) -> None:
        self.requests: list[grasps_pb2.PlanGraspsRequest] = []

    def PlanGrasps(  # noqa: N802
        self, request: grasps_pb2.PlanGraspsRequest, context: grpc.ServicerContext
    ) -> grasps_pb2.PlanGraspsResponse:
        self.requests.append(request)
        custom = request.WhichOneof("gripper") == "gripper_geometry"
        response = grasps_pb2.PlanGraspsResponse(
            grasps=[grasps_pb2.Grasp(width=0.03, depth=0.01)],
            ranking=grasps_pb2.RANKING_ANALYTIC,
            gripper_name="custom" if custom else request.gripper_name,
            gripper=request.gripper_geometry if custom else REPORTED,
        )
        grasp = response.grasps[0]
        for pose in (grasp.pose_in_world, grasp.pose_in_camera, grasp.tcp_in_world,
                     grasp.flange_in_world):
            pose.rotation.w = 1.0
        return response

    def StreamPolicy(  # noqa: N802
        self,
        request_iterator: Iterator[policy_pb2.PolicyStreamRequest],
        context: grpc.ServicerContext,
    ) -> Iterator[policy_pb2.PolicyStreamResponse]:
        for request in request_iterator:
            if request.sequence == 0 and request.model != "twice":
                context.abort(grpc.StatusCode.NOT_FOUND, f"no model {request.model}")
            action = [2.0 * x for x in request.observation]
            yield policy_pb2.PolicyStreamResponse(sequence=request.sequence, action=action)


@pytest.fixture(scope="module")
def planner() -> Iterator[tuple[_Planner, str]]:
    servicer = _Planner()
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    service_pb2_grpc.add_GraspPlannerServicer_to_server(servicer, server)
    health_servicer = health.HealthServicer()
    health_servicer.set("", health_pb2.HealthCheckResponse.SERVING)
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        yield servicer, f"127.0.0.1:{port}"
    finally:
        server.stop(None)


@pytest.fixture
def client(planner: tuple[_Planner, str]) -> Iterator[Client]:
    with Client(planner[1], timeout=10) as c:
        yield c


def test_health_goes_through_the_typed_call(client: Client) -> None:
    assert client.health() == "SERVING"
    client.wait_until_serving(timeout=5)


def test_gripper_geometry_has_every_field_of_the_message() -> None:
    message = {f.name for f in grasps_pb2.GripperGeometry.DESCRIPTOR.fields}
    ours = {f.name for f in fields(GripperGeometry)}
    assert ours == message | {"name"}
    geometry = GripperGeometry.from_proto("franka_hand", REPORTED)
    assert geometry.to_proto() == REPORTED


def test_the_plan_carries_the_reported_gripper(client: Client) -> None:
    result = client.plan_grasps(points=np.zeros((10, 3)))
    assert isinstance(result, PlanResult)
    assert result.ranking == "ANALYTIC"
    assert len(result.grasps) == 1 and result.grasps[0].width == pytest.approx(0.03)
    assert result.gripper == GripperGeometry.from_proto("franka_hand", REPORTED)
    assert result.gripper.finger_length == pytest.approx(0.045)


def test_a_custom_gripper_is_sent_as_geometry(planner: tuple[_Planner, str],
                                             client: Client) -> None:
    wide = replace(GripperGeometry.from_proto("mine", REPORTED), max_width=0.2)
    result = client.plan_grasps(points=np.zeros((10, 3)), gripper=wide)
    sent = planner[0].requests[-1]
    assert sent.WhichOneof("gripper") == "gripper_geometry"
    assert sent.gripper_geometry.max_width == pytest.approx(0.2)
    assert result.gripper is not None
    assert result.gripper.name == "custom" and result.gripper.max_width == pytest.approx(0.2)


def test_a_policy_session_steps_in_order(client: Client) -> None:
    with client.policy_session("twice") as session:
        for i in range(5):
            action = session.step(np.full(3, i, dtype=np.float32))
            assert action.dtype == np.float32
            np.testing.assert_array_equal(action, np.full(3, 2.0 * i))
        np.testing.assert_array_equal(session(np.ones(3, dtype=np.float32)), [2.0, 2.0, 2.0])


def test_errors_name_the_rpc(client: Client) -> None:
    with client.policy_session("nope") as session, pytest.raises(GraspdError) as err:
        session.step(np.zeros(3))
    assert err.value.method == "StreamPolicy"
    assert err.value.code == grpc.StatusCode.NOT_FOUND
    with pytest.raises(GraspdError) as unary:
        client.step_policy("twice", np.zeros(3))
    assert unary.value.method == "StepPolicy"
    assert unary.value.code == grpc.StatusCode.UNIMPLEMENTED
