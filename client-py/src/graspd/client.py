"""The typed graspd client: one method per RPC, numpy in and out, errors as ``GraspdError``."""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import TracebackType

import grpc
from google.protobuf import descriptor_pb2
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from graspd.errors import GraspdError
from graspd.v1 import kinematics_pb2, policy_pb2, service_pb2_grpc

__all__ = ["DEFAULT_ADDRESS", "Client", "JointInfo", "ModelInfo", "RobotInfo"]

DEFAULT_ADDRESS = "127.0.0.1:50051"
SERVICE_NAME = "graspd.v1.GraspPlanner"
_MAX_MESSAGE_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class JointInfo:
    """One actuated joint: name, kind (``revolute``/``continuous``/``prismatic``), limits."""

    name: str
    kind: str
    lower: float
    upper: float


@dataclass(frozen=True)
class RobotInfo:
    """A robot the server knows."""

    name: str
    base_link: str
    tip_link: str
    joints: tuple[JointInfo, ...]
    analytic_ik: bool
    builtin: bool

    @property
    def dof(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class ModelInfo:
    """A model the server has loaded."""

    name: str
    kind: str
    input_dim: int
    output_dim: int
    device: str
    manifest: str


def _robot_info(robot: kinematics_pb2.RobotInfo) -> RobotInfo:
    kinds = {1: "revolute", 2: "continuous", 3: "prismatic"}
    return RobotInfo(
        name=robot.name,
        base_link=robot.base_link,
        tip_link=robot.tip_link,
        joints=tuple(
            JointInfo(j.name, kinds.get(j.kind, "unknown"), j.lower, j.upper) for j in robot.joints
        ),
        analytic_ik=robot.analytic_ik,
        builtin=robot.builtin,
    )


class Client:
    """A connection to one graspd server (or a load balancer in front of several).

    ``timeout`` is the default deadline of each call in seconds (``None``: no deadline).
    """

    def __init__(
        self,
        address: str = DEFAULT_ADDRESS,
        *,
        timeout: float | None = 30.0,
        max_message_bytes: int = _MAX_MESSAGE_BYTES,
        channel: grpc.Channel | None = None,
    ) -> None:
        self.address = address
        self.timeout = timeout
        self._channel = channel or grpc.insecure_channel(
            address,
            options=[
                ("grpc.max_send_message_length", max_message_bytes),
                ("grpc.max_receive_message_length", max_message_bytes),
            ],
        )
        self.stub = service_pb2_grpc.GraspPlannerStub(self._channel)
        self._health = health_pb2_grpc.HealthStub(self._channel)
        self._reflection = reflection_pb2_grpc.ServerReflectionStub(self._channel)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _call(self, method: str, request: object, *, timeout: float | None = None) -> object:
        rpc = getattr(self.stub, method)
        try:
            return rpc(request, timeout=timeout if timeout is not None else self.timeout)
        except grpc.RpcError as error:
            raise GraspdError.from_rpc_error(method, error) from None

    # --- health and reflection -------------------------------------------------------------

    def health(self, service: str = "", *, timeout: float | None = None) -> str:
        """The serving status of the server (``service=""``) or one service, e.g. ``SERVING``."""
        try:
            response = self._health.Check(
                health_pb2.HealthCheckRequest(service=service),
                timeout=timeout if timeout is not None else self.timeout,
            )
        except grpc.RpcError as error:
            raise GraspdError.from_rpc_error("Health.Check", error) from None
        return health_pb2.HealthCheckResponse.ServingStatus.Name(response.status)

    def wait_until_serving(self, *, timeout: float = 30.0) -> None:
        """Blocks until the server answers SERVING; raises ``TimeoutError`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        last: Exception | None = None
        while time.monotonic() < deadline:
            try:
                if self.health(timeout=1.0) == "SERVING":
                    return
            except GraspdError as error:
                last = error
            time.sleep(0.05)
        raise TimeoutError(f"{self.address} not SERVING after {timeout} s (last error: {last})")

    def services(self, *, timeout: float | None = None) -> dict[str, list[str]]:
        """Every service the server offers, with its method names, from server reflection."""
        requests = [reflection_pb2.ServerReflectionRequest(list_services="")]
        try:
            answers = list(
                self._reflection.ServerReflectionInfo(
                    iter(requests), timeout=timeout if timeout is not None else self.timeout
                )
            )
            names = [s.name for a in answers for s in a.list_services_response.service]
            queries = [
                reflection_pb2.ServerReflectionRequest(file_containing_symbol=name)
                for name in names
            ]
            files = list(
                self._reflection.ServerReflectionInfo(
                    iter(queries), timeout=timeout if timeout is not None else self.timeout
                )
            )
        except grpc.RpcError as error:
            raise GraspdError.from_rpc_error("ServerReflectionInfo", error) from None
        methods: dict[str, list[str]] = {name: [] for name in names}
        for answer in files:
            for raw in answer.file_descriptor_response.file_descriptor_proto:
                proto = descriptor_pb2.FileDescriptorProto.FromString(raw)
                for service in proto.service:
                    full = f"{proto.package}.{service.name}" if proto.package else service.name
                    if full in methods and not methods[full]:
                        methods[full] = [m.name for m in service.method]
        return methods

    # --- robots and kinematics -------------------------------------------------------------

    def list_robots(self) -> list[RobotInfo]:
        """The robots the server knows, built-in and registered."""
        response = self._call("ListRobots", kinematics_pb2.ListRobotsRequest())
        return [_robot_info(robot) for robot in response.robots]  # type: ignore[attr-defined]

    # --- models and policies ---------------------------------------------------------------

    def list_models(self) -> list[ModelInfo]:
        """The TorchScript models the server has loaded."""
        response = self._call("ListModels", policy_pb2.ListModelsRequest())
        kinds = {1: "grasp_quality", 2: "policy"}
        return [
            ModelInfo(m.name, kinds.get(m.kind, "unknown"), m.input_dim, m.output_dim, m.device,
                      m.manifest)
            for m in response.models  # type: ignore[attr-defined]
        ]
