"""The typed graspd client: one method per RPC, numpy in and out, errors as ``GraspdError``."""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import TracebackType

import grpc
import numpy as np
import numpy.typing as npt
from google.protobuf import descriptor_pb2
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from graspd.errors import GraspdError
from graspd.geometry import matrix_from_pose, pose_from_matrix
from graspd.v1 import kinematics_pb2, policy_pb2, service_pb2_grpc

__all__ = ["DEFAULT_ADDRESS", "Client", "IkResult", "JointInfo", "ModelInfo", "RobotInfo"]

_IK_MODES = {"auto": kinematics_pb2.IK_MODE_AUTO, "analytic": kinematics_pb2.IK_MODE_ANALYTIC,
             "numerical": kinematics_pb2.IK_MODE_NUMERICAL}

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


@dataclass(frozen=True)
class IkResult:
    """The answer for one IK target.

    ``status`` is ``SOLVED``, ``UNREACHABLE`` or ``TIMEOUT``; ``solutions`` is (k, dof), best first
    (k = 0 unless solved), with per-solution FK residuals in metres and radians.
    """

    status: str
    solutions: npt.NDArray[np.float64]
    position_errors: npt.NDArray[np.float64]
    orientation_errors: npt.NDArray[np.float64]
    solver: str
    iterations: int
    best_position_error: float
    best_orientation_error: float
    message: str
    elapsed_us: int

    @property
    def solved(self) -> bool:
        return self.status == "SOLVED"

    @property
    def joints(self) -> npt.NDArray[np.float64] | None:
        """The best solution, or ``None``."""
        return self.solutions[0] if len(self.solutions) else None


def _ik_result(result: kinematics_pb2.IkResult, dof: int) -> IkResult:
    solutions = np.array([s.joints.positions for s in result.solutions], dtype=np.float64)
    return IkResult(
        status=kinematics_pb2.IkStatus.Name(result.status).removeprefix("IK_STATUS_"),
        solutions=solutions.reshape(len(result.solutions), dof),
        position_errors=np.array([s.position_error for s in result.solutions]),
        orientation_errors=np.array([s.orientation_error for s in result.solutions]),
        solver=result.solver,
        iterations=result.iterations,
        best_position_error=result.best_position_error,
        best_orientation_error=result.best_orientation_error,
        message=result.message,
        elapsed_us=result.elapsed_us,
    )


def _poses(matrices: npt.ArrayLike, name: str) -> list[object]:
    m = np.asarray(matrices, dtype=np.float64)
    if m.shape[-2:] != (4, 4) or m.ndim not in (2, 3):
        raise ValueError(f"{name}: expected a 4x4 matrix or (N, 4, 4), got shape {m.shape}")
    return [pose_from_matrix(x) for x in m.reshape(-1, 4, 4)]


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

    def register_robot(
        self,
        name: str,
        urdf: str,
        *,
        base_link: str,
        tip_link: str,
        tip_from_tcp: npt.ArrayLike | None = None,
        replace: bool = False,
    ) -> RobotInfo:
        """Registers the serial chain ``base_link`` → ``tip_link`` of a URDF document (its text)."""
        request = kinematics_pb2.RegisterRobotRequest(
            name=name, urdf=urdf, base_link=base_link, tip_link=tip_link, replace=replace
        )
        if tip_from_tcp is not None:
            request.tip_from_tcp.CopyFrom(pose_from_matrix(tip_from_tcp))
        response = self._call("RegisterRobot", request)
        return _robot_info(response.robot)  # type: ignore[attr-defined]

    def forward_kinematics(
        self,
        robot: str,
        joints: npt.ArrayLike,
        *,
        tip_from_tcp: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.float64]:
        """TCP poses in the base frame: (4, 4) for one configuration, (N, 4, 4) for (N, dof)."""
        q = np.asarray(joints, dtype=np.float64)
        single = q.ndim == 1
        rows = q.reshape(1, -1) if single else q
        request = kinematics_pb2.ForwardKinematicsRequest(
            robot=robot,
            configurations=[kinematics_pb2.JointPositions(positions=row) for row in rows],
        )
        if tip_from_tcp is not None:
            request.tip_from_tcp.CopyFrom(pose_from_matrix(tip_from_tcp))
        response = self._call("ForwardKinematics", request)
        poses = np.array([matrix_from_pose(r.tcp_in_base) for r in response.results])  # type: ignore[attr-defined]
        return poses[0] if single else poses

    def link_poses(self, robot: str, joints: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]:
        """Every link's pose in the base frame for one configuration, by link name."""
        request = kinematics_pb2.ForwardKinematicsRequest(
            robot=robot,
            configurations=[kinematics_pb2.JointPositions(positions=np.asarray(joints).ravel())],
            all_links=True,
        )
        response = self._call("ForwardKinematics", request)
        return {link.link: matrix_from_pose(link.pose_in_base)
                for link in response.results[0].links}  # type: ignore[attr-defined]

    def solve_ik(
        self,
        robot: str,
        targets: npt.ArrayLike,
        *,
        seed: npt.ArrayLike | None = None,
        mode: str = "auto",
        all_solutions: bool = False,
        position_tolerance: float = 0.0,
        orientation_tolerance: float = 0.0,
        timeout_us: int = 0,
        random_seed: int = 0,
        tip_from_tcp: npt.ArrayLike | None = None,
        timeout: float | None = None,
    ) -> list[IkResult]:
        """IK for one (4, 4) or many (N, 4, 4) TCP targets in the robot's base frame.

        ``mode`` is ``auto``, ``analytic`` or ``numerical``; tolerances and ``timeout_us`` of 0
        take the server's defaults (1e-6 m, 1e-6 rad, 5000 µs per target).
        """
        if mode not in _IK_MODES:
            raise ValueError(f"mode: expected one of {sorted(_IK_MODES)}, got {mode!r}")
        poses = _poses(targets, "targets")
        request = kinematics_pb2.SolveIkRequest(
            robot=robot,
            targets_in_base=poses,
            mode=_IK_MODES[mode],
            all_solutions=all_solutions,
            position_tolerance=position_tolerance,
            orientation_tolerance=orientation_tolerance,
            timeout_us=timeout_us,
            random_seed=random_seed,
        )
        if seed is not None:
            request.seed.positions.extend(np.asarray(seed, dtype=np.float64).ravel())
        if tip_from_tcp is not None:
            request.tip_from_tcp.CopyFrom(pose_from_matrix(tip_from_tcp))
        response = self._call("SolveIK", request, timeout=timeout)
        results = response.results  # type: ignore[attr-defined]
        dof = next((len(r.solutions[0].joints.positions) for r in results if r.solutions), 0)
        return [_ik_result(r, dof) for r in results]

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
