"""The typed graspd client: one method per RPC, numpy in and out, errors as ``GraspdError``."""

from __future__ import annotations

import os
import queue
import random
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TypeAlias, TypedDict, TypeVar

import grpc
import numpy as np
import numpy.typing as npt
from google.protobuf import descriptor_pb2
from google.protobuf.message import Message
from grpc_health.v1 import health_pb2
from grpc_reflection.v1alpha import reflection_pb2

from graspd.errors import GraspdError
from graspd.geometry import matrix_from_pose, pose_from_matrix
from graspd.v1 import geometry_pb2, grasps_pb2, kinematics_pb2, policy_pb2, service_pb2_grpc

__all__ = [
    "DEFAULT_ADDRESS",
    "Client",
    "ClientOptions",
    "Grasp",
    "GripperGeometry",
    "IkResult",
    "JointInfo",
    "ModelInfo",
    "Pem",
    "PlanResult",
    "PolicySession",
    "RobotInfo",
]

_RANKINGS = {"auto": grasps_pb2.RANKING_AUTO, "analytic": grasps_pb2.RANKING_ANALYTIC,
             "learned": grasps_pb2.RANKING_LEARNED, "random": grasps_pb2.RANKING_RANDOM}

_IK_MODES = {"auto": kinematics_pb2.IK_MODE_AUTO, "analytic": kinematics_pb2.IK_MODE_ANALYTIC,
             "numerical": kinematics_pb2.IK_MODE_NUMERICAL}

DEFAULT_ADDRESS = "127.0.0.1:50051"
SERVICE_NAME = "graspd.v1.GraspPlanner"
_MAX_MESSAGE_BYTES = 64 * 1024 * 1024
_HEALTH_CHECK = "/grpc.health.v1.Health/Check"
_REFLECTION_INFO = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"

_Request = TypeVar("_Request", bound=Message)
_Response = TypeVar("_Response", bound=Message)
_T = TypeVar("_T")
_U = TypeVar("_U")

Pem: TypeAlias = str | os.PathLike[str] | bytes
"""A PEM file: its path, or its contents as bytes."""


def _pem(source: Pem | None) -> bytes | None:
    if source is None or isinstance(source, bytes):
        return source
    return Path(source).read_bytes()


@dataclass(frozen=True)
class _CallDetails(grpc.ClientCallDetails):
    method: str
    timeout: float | None
    metadata: tuple[tuple[str, str | bytes], ...] | None
    credentials: grpc.CallCredentials | None
    wait_for_ready: bool | None
    compression: grpc.Compression | None


def _with_token(details: grpc.ClientCallDetails, header: str) -> grpc.ClientCallDetails:
    return _CallDetails(
        method=details.method, timeout=details.timeout,
        metadata=(*(details.metadata or ()), ("authorization", header)),
        credentials=details.credentials, wait_for_ready=details.wait_for_ready,
        compression=details.compression,
    )


class _BearerToken(
    grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor,
):
    """Adds ``authorization: Bearer <token>`` to every call of a channel (gRPC's own call
    credentials need a TLS channel)."""

    def __init__(self, token: str) -> None:
        self._header = f"Bearer {token}"

    def intercept_unary_unary(
        self,
        continuation: Callable[[grpc.ClientCallDetails, _T], grpc._CallFuture[_U]],
        client_call_details: grpc.ClientCallDetails,
        request: _T,
    ) -> grpc._CallFuture[_U]:
        return continuation(_with_token(client_call_details, self._header), request)

    def intercept_unary_stream(
        self,
        continuation: Callable[[grpc.ClientCallDetails, _T], grpc._CallIterator[_U]],
        client_call_details: grpc.ClientCallDetails,
        request: _T,
    ) -> grpc._CallIterator[_U]:
        return continuation(_with_token(client_call_details, self._header), request)

    def intercept_stream_unary(
        self,
        continuation: Callable[[grpc.ClientCallDetails, Iterator[_T]], grpc._CallFuture[_U]],
        client_call_details: grpc.ClientCallDetails,
        request_iterator: Iterator[_T],
    ) -> grpc._CallFuture[_U]:
        return continuation(_with_token(client_call_details, self._header), request_iterator)

    def intercept_stream_stream(
        self,
        continuation: Callable[[grpc.ClientCallDetails, Iterator[_T]], grpc._CallIterator[_U]],
        client_call_details: grpc.ClientCallDetails,
        request_iterator: Iterator[_T],
    ) -> grpc._CallIterator[_U]:
        return continuation(_with_token(client_call_details, self._header), request_iterator)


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
    feature_spec: str = ""
    """The feature layout a grasp-quality model takes (empty for policies)."""
    is_default: bool = False
    """Whether PlanGrasps ranks with it when a request names no model."""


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


def _poses(matrices: npt.ArrayLike, name: str) -> list[geometry_pb2.Pose]:
    m = np.asarray(matrices, dtype=np.float64)
    if m.shape[-2:] != (4, 4) or m.ndim not in (2, 3):
        raise ValueError(f"{name}: expected a 4x4 matrix or (N, 4, 4), got shape {m.shape}")
    return [pose_from_matrix(x) for x in m.reshape(-1, 4, 4)]


@dataclass(frozen=True)
class Grasp:
    """One planned grasp. Poses are 4x4 matrices; the grasp frame has x = approach, y = closing
    axis, origin centred between the fingers at the contacts' depth.

    How to execute it (world frame, TCP poses with tool z = the approach): open the hand to
    ``opening`` (the opening the planner checked it at) at ``pregrasp_tcp_in_world``, move
    ``approach_distance`` along the approach to ``tcp_in_world``, close, and lift
    ``lift_distance`` up to ``lift_tcp_in_world``."""

    pose_in_world: npt.NDArray[np.float64]
    pose_in_camera: npt.NDArray[np.float64]
    tcp_in_world: npt.NDArray[np.float64]
    flange_in_world: npt.NDArray[np.float64]
    width: float
    depth: float
    contacts_in_camera: npt.NDArray[np.float64]
    rank: float
    analytic: float
    learned: float
    epsilon: float
    min_force_closure_friction: float
    object_id: int
    tcp_in_base: npt.NDArray[np.float64] | None
    joints: npt.NDArray[np.float64] | None
    path: npt.NDArray[np.float64] | None
    pregrasp_tcp_in_world: npt.NDArray[np.float64]
    approach_distance: float
    opening: float
    lift_tcp_in_world: npt.NDArray[np.float64]
    lift_distance: float
    features: npt.NDArray[np.float32] | None = None
    """Its grasp-quality features (``return_features``), laid out as the result's
    ``feature_spec`` says; ``None`` when not asked for."""


@dataclass(frozen=True)
class GripperGeometry:
    """A parallel-jaw gripper, dimensions in metres, in the grasp frame (x = approach, y = closing
    axis, z = x × y): ``name`` is a built-in gripper's (``franka_hand``, ``robotiq_2f85``) or
    ``custom``.

    The opening between the inner finger faces spans ``min_width``–``max_width``; each finger is
    ``finger_length`` along x, ``finger_width`` along z and ``finger_thickness`` along y; the palm
    the fingers are mounted on is ``palm_depth`` along x, ``palm_width`` along z and
    ``palm_length`` along y. The TCP sits between the finger pads, ``flange_to_tcp`` from the
    flange along the approach and ``tcp_to_fingertip`` behind the fingertips.
    """

    name: str
    max_width: float
    min_width: float
    finger_length: float
    finger_width: float
    finger_thickness: float
    palm_depth: float
    palm_width: float
    palm_length: float
    flange_to_tcp: float
    tcp_to_fingertip: float

    @classmethod
    def from_proto(cls, name: str, g: grasps_pb2.GripperGeometry) -> GripperGeometry:
        return cls(
            name=name, max_width=g.max_width, min_width=g.min_width,
            finger_length=g.finger_length, finger_width=g.finger_width,
            finger_thickness=g.finger_thickness, palm_depth=g.palm_depth,
            palm_width=g.palm_width, palm_length=g.palm_length, flange_to_tcp=g.flange_to_tcp,
            tcp_to_fingertip=g.tcp_to_fingertip,
        )

    def to_proto(self) -> grasps_pb2.GripperGeometry:
        """The dimensions as the message a request carries (the name is not part of it)."""
        return grasps_pb2.GripperGeometry(
            max_width=self.max_width, min_width=self.min_width,
            finger_length=self.finger_length, finger_width=self.finger_width,
            finger_thickness=self.finger_thickness, palm_depth=self.palm_depth,
            palm_width=self.palm_width, palm_length=self.palm_length,
            flange_to_tcp=self.flange_to_tcp, tcp_to_fingertip=self.tcp_to_fingertip,
        )


@dataclass(frozen=True)
class PlanResult:
    """The answer of PlanGrasps: grasps best first, stage timings (ms) and counts.

    ``gripper`` is the gripper the grasps were planned and collision-checked for, as the server
    reports it (``None`` from a server that does not).
    """

    grasps: list[Grasp]
    timings_ms: dict[str, float]
    counts: dict[str, int]
    table_plane: tuple[float, float, float, float]
    ranking: str
    gripper: GripperGeometry | None = None
    feature_spec: str = ""
    """The layout of every grasp's ``features`` when they were asked for."""
    grasp_model: str = ""
    """The grasp-quality model that ranked the grasps (learned ranking), else empty."""
    depth_scale: float = 1.0
    """The frame's depth-scale factor found against ``support_plane`` and divided out (measured
    depth = factor × true depth); 1 without a plane, or when too little of it was seen."""
    depth_scale_points: int = 0
    """Points on the support plane the factor was measured on (0: not measured)."""


def _plan_result(response: grasps_pb2.PlanGraspsResponse) -> PlanResult:
    counts = response.counts
    gripper = (GripperGeometry.from_proto(response.gripper_name, response.gripper)
               if response.HasField("gripper") else None)
    return PlanResult(
        grasps=[_grasp(g) for g in response.grasps],
        timings_ms={t.stage: t.duration_ms for t in response.timings},
        counts={f.name: getattr(counts, f.name) for f in counts.DESCRIPTOR.fields},
        table_plane=(response.plane_a, response.plane_b, response.plane_c, response.plane_d),
        ranking=grasps_pb2.Ranking.Name(response.ranking).removeprefix("RANKING_"),
        gripper=gripper,
        feature_spec=response.feature_spec,
        grasp_model=response.grasp_model,
        depth_scale=response.depth_scale or 1.0,
        depth_scale_points=response.depth_scale_points,
    )


def _vec(v: geometry_pb2.Vector3) -> list[float]:
    return [v.x, v.y, v.z]


def _grasp(g: grasps_pb2.Grasp) -> Grasp:
    reach = g.HasField("pose_in_base")
    return Grasp(
        pose_in_world=matrix_from_pose(g.pose_in_world),
        pose_in_camera=matrix_from_pose(g.pose_in_camera),
        tcp_in_world=matrix_from_pose(g.tcp_in_world),
        flange_in_world=matrix_from_pose(g.flange_in_world),
        width=g.width,
        depth=g.depth,
        contacts_in_camera=np.array([_vec(g.contact_a_in_camera), _vec(g.contact_b_in_camera)]),
        rank=g.scores.rank,
        analytic=g.scores.analytic,
        learned=g.scores.learned,
        epsilon=g.scores.epsilon,
        min_force_closure_friction=g.scores.min_force_closure_friction,
        object_id=g.object_id,
        tcp_in_base=matrix_from_pose(g.pose_in_base) if reach else None,
        joints=np.array(g.joints.positions) if reach else None,
        path=np.array([w.positions for w in g.path.waypoints]) if reach else None,
        pregrasp_tcp_in_world=matrix_from_pose(g.pregrasp_tcp_in_world),
        approach_distance=g.approach_distance,
        opening=g.opening,
        lift_tcp_in_world=matrix_from_pose(g.lift_tcp_in_world),
        lift_distance=g.lift_distance,
        features=np.asarray(g.features, dtype=np.float32) if len(g.features) else None,
    )


def _box(lo_hi: npt.ArrayLike) -> geometry_pb2.Box3:
    b = np.asarray(lo_hi, dtype=np.float64).reshape(2, 3)
    return geometry_pb2.Box3(min=geometry_pb2.Vector3(x=b[0, 0], y=b[0, 1], z=b[0, 2]),
                             max=geometry_pb2.Vector3(x=b[1, 0], y=b[1, 1], z=b[1, 2]))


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


class ClientOptions(TypedDict, total=False):
    """The keyword arguments of :class:`Client` besides the address."""

    timeout: float | None
    max_message_bytes: int
    channel: grpc.Channel | None
    busy_retries: int
    tls: bool
    tls_ca: Pem | None
    tls_cert: Pem | None
    tls_key: Pem | None
    tls_server_name: str | None
    token: str | None


class PolicySession:
    """One StreamPolicy session driven one observation at a time: :meth:`step` sends an
    observation and returns its action, so a control loop computes each observation from the
    previous action. Ends with :meth:`close` (or as a context manager); from
    :meth:`Client.policy_session`.
    """

    def __init__(
        self,
        rpc: grpc.StreamStreamMultiCallable[
            policy_pb2.PolicyStreamRequest, policy_pb2.PolicyStreamResponse
        ],
        model: str,
    ) -> None:
        self.model = model
        self._outbox: queue.Queue[policy_pb2.PolicyStreamRequest | None] = queue.Queue()
        self._sequence = 0
        self._answers = rpc(self._requests())

    def _requests(self) -> Iterator[policy_pb2.PolicyStreamRequest]:
        while (request := self._outbox.get()) is not None:
            yield request

    def step(self, observation: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """The action (A,) for one observation (D,)."""
        self._outbox.put(policy_pb2.PolicyStreamRequest(
            model=self.model if self._sequence == 0 else "", sequence=self._sequence,
            observation=np.asarray(observation, dtype=np.float32).ravel(),
        ))
        try:
            answer = next(self._answers)
        except grpc.RpcError as error:
            raise GraspdError.from_rpc_error("StreamPolicy", error) from None
        except StopIteration:
            raise RuntimeError(f"StreamPolicy: the stream ended before tick {self._sequence}"
                               ) from None
        if answer.sequence != self._sequence:
            raise RuntimeError(f"stream answered tick {answer.sequence}, expected {self._sequence}")
        self._sequence += 1
        return np.asarray(answer.action, dtype=np.float32)

    __call__ = step

    def close(self) -> None:
        """Ends the stream (the server sees the client finish)."""
        self._outbox.put(None)

    def __enter__(self) -> PolicySession:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Client:
    """A connection to one graspd server (or a load balancer in front of several).

    ``timeout`` is the default deadline of each call in seconds (``None``: no deadline).
    ``busy_retries``: how many times a unary call the server refused as busy (RESOURCE_EXHAUSTED
    "server busy", its admission limits) is sent again, after 50 ms, 100 ms, … (at most 1 s)
    with jitter; 0 (the default) hands the refusal to the caller at once. Other refusals, such
    as a request past a size limit, are never retried.

    Security: ``tls_ca`` (the CA that signs the server's certificate), ``tls_cert`` with
    ``tls_key`` (a client certificate, for a server asking for mutual TLS) and ``tls=True`` (the
    system's roots) make the connection TLS; each PEM is a path or its bytes.
    ``tls_server_name`` is the name the server's certificate must carry when it is not the
    address's host. ``token`` is sent as ``authorization: Bearer <token>`` on every call (in
    plaintext without TLS).
    """

    def __init__(
        self,
        address: str = DEFAULT_ADDRESS,
        *,
        timeout: float | None = 30.0,
        max_message_bytes: int = _MAX_MESSAGE_BYTES,
        channel: grpc.Channel | None = None,
        busy_retries: int = 0,
        tls: bool = False,
        tls_ca: Pem | None = None,
        tls_cert: Pem | None = None,
        tls_key: Pem | None = None,
        tls_server_name: str | None = None,
        token: str | None = None,
    ) -> None:
        if busy_retries < 0:
            raise ValueError(f"busy_retries: expected >= 0, got {busy_retries}")
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("tls_cert and tls_key: give both (a client certificate) or neither")
        if token is not None and (not token or any(c.isspace() for c in token)
                                  or not token.isascii()):
            raise ValueError("token: expected visible ASCII characters without spaces")
        secure = tls or tls_ca is not None or tls_cert is not None or tls_server_name is not None
        if channel is not None and secure:
            raise ValueError("tls options and channel: configure TLS on the channel given")
        self.address = address
        self.timeout = timeout
        self.busy_retries = busy_retries
        options: list[tuple[str, str | int]] = [
            ("grpc.max_send_message_length", max_message_bytes),
            ("grpc.max_receive_message_length", max_message_bytes),
        ]
        if channel is None and secure:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_pem(tls_ca), private_key=_pem(tls_key),
                certificate_chain=_pem(tls_cert),
            )
            if token is not None:
                credentials = grpc.composite_channel_credentials(
                    credentials, grpc.access_token_call_credentials(token))
            if tls_server_name is not None:
                options.append(("grpc.ssl_target_name_override", tls_server_name))
            channel = grpc.secure_channel(address, credentials, options=options)
        elif channel is None:
            channel = grpc.insecure_channel(address, options=options)
            if token is not None:
                channel = grpc.intercept_channel(channel, _BearerToken(token))
        elif token is not None:
            channel = grpc.intercept_channel(channel, _BearerToken(token))
        self._channel = channel
        self.stub = service_pb2_grpc.GraspPlannerStub(self._channel)
        self._health_check = self._channel.unary_unary(
            _HEALTH_CHECK,
            request_serializer=health_pb2.HealthCheckRequest.SerializeToString,
            response_deserializer=health_pb2.HealthCheckResponse.FromString,
        )
        self._reflection_info = self._channel.stream_stream(
            _REFLECTION_INFO,
            request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
            response_deserializer=reflection_pb2.ServerReflectionResponse.FromString,
        )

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

    def _call(
        self,
        method: str,
        rpc: grpc.UnaryUnaryMultiCallable[_Request, _Response],
        request: _Request,
        *,
        timeout: float | None = None,
    ) -> _Response:
        """One unary call with the default deadline (sent again while the server is busy, up
        to ``busy_retries`` times); a failure raises ``GraspdError``."""
        for attempt in range(self.busy_retries + 1):
            try:
                return rpc(request, timeout=timeout if timeout is not None else self.timeout)
            except grpc.RpcError as error:
                failure = GraspdError.from_rpc_error(method, error)
            if not (failure.code == grpc.StatusCode.RESOURCE_EXHAUSTED
                    and failure.details.startswith("server busy")) or attempt == self.busy_retries:
                break
            time.sleep(min(1.0, 0.05 * 2 ** attempt) * random.uniform(0.5, 1.0))
        raise failure from None

    # --- health and reflection -------------------------------------------------------------

    def health(self, service: str = "", *, timeout: float | None = None) -> str:
        """The serving status of the server (``service=""``) or one service, e.g. ``SERVING``."""
        response = self._call("Health.Check", self._health_check,
                              health_pb2.HealthCheckRequest(service=service), timeout=timeout)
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
                self._reflection_info(
                    iter(requests), timeout=timeout if timeout is not None else self.timeout
                )
            )
            names = [s.name for a in answers for s in a.list_services_response.service]
            queries = [
                reflection_pb2.ServerReflectionRequest(file_containing_symbol=name)
                for name in names
            ]
            files = list(
                self._reflection_info(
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
        response = self._call("ListRobots", self.stub.ListRobots,
                              kinematics_pb2.ListRobotsRequest())
        return [_robot_info(robot) for robot in response.robots]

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
        response = self._call("RegisterRobot", self.stub.RegisterRobot, request)
        return _robot_info(response.robot)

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
        response = self._call("ForwardKinematics", self.stub.ForwardKinematics, request)
        poses = np.array([matrix_from_pose(r.tcp_in_base) for r in response.results])
        return poses[0] if single else poses

    def link_poses(self, robot: str, joints: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]:
        """Every link's pose in the base frame for one configuration, by link name."""
        request = kinematics_pb2.ForwardKinematicsRequest(
            robot=robot,
            configurations=[kinematics_pb2.JointPositions(positions=np.asarray(joints).ravel())],
            all_links=True,
        )
        response = self._call("ForwardKinematics", self.stub.ForwardKinematics, request)
        return {link.link: matrix_from_pose(link.pose_in_base)
                for link in response.results[0].links}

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
        response = self._call("SolveIK", self.stub.SolveIK, request, timeout=timeout)
        results = response.results
        dof = next((len(r.solutions[0].joints.positions) for r in results if r.solutions), 0)
        return [_ik_result(r, dof) for r in results]

    # --- grasps ----------------------------------------------------------------------------

    def plan_grasps(
        self,
        *,
        points: npt.ArrayLike | None = None,
        depth: npt.ArrayLike | None = None,
        intrinsics: tuple[float, float, float, float] | None = None,
        depth_scale: float = 0.001,
        world_from_camera: npt.ArrayLike | None = None,
        workspace: npt.ArrayLike | None = None,
        gripper: str | GripperGeometry = "franka_hand",
        ranking: str = "auto",
        max_grasps: int = 10,
        seed: int = 0,
        num_samples: int = 0,
        friction: float = 0.0,
        approach: npt.ArrayLike | None = None,
        max_approach_angle: float = 0.0,
        object_id: int | None = None,
        box: npt.ArrayLike | None = None,
        mask: npt.ArrayLike | None = None,
        robot: str | None = None,
        world_from_base: npt.ArrayLike | None = None,
        pregrasp_distance: float = 0.0,
        lift_distance: float = 0.0,
        grasp_model: str = "",
        return_features: bool = False,
        support_plane: npt.ArrayLike | None = None,
        timeout: float | None = None,
    ) -> PlanResult:
        """Ranked grasps from a cloud (``points``: (N, 3) metres, camera frame) or a depth image
        (``depth``: (H, W) uint16 in ``depth_scale`` metres, or float32 metres, with
        ``intrinsics`` = (fx, fy, cx, cy)).

        ``workspace`` and ``box`` are [[xmin, ymin, zmin], [xmax, ymax, zmax]] in the world frame;
        ``approach`` (world frame) with ``max_approach_angle`` (radians) constrains the approach;
        ``pregrasp_distance`` and ``lift_distance`` (metres; 0: the server's 0.10 and 0.20) set
        the motion every grasp carries and, with a ``robot``, the path that must be reachable;
        ``robot`` with ``world_from_base`` keeps only reachable grasps and attaches joint paths.
        ``gripper`` is a built-in gripper's name or a :class:`GripperGeometry` of its own; the
        result's ``gripper`` is the one the server planned for. ``grasp_model`` names the
        grasp-quality model of learned ranking (empty: the server's default);
        ``return_features`` asks for each grasp's model inputs (``Grasp.features``).
        ``support_plane`` = (a, b, c, d), the table as a·x + b·y + c·z + d = 0 in the world frame
        with (a, b, c) pointing up, lets the server measure and undo the frame's depth-scale bias
        (the result's ``depth_scale``).
        """
        if ranking not in _RANKINGS:
            raise ValueError(f"ranking: expected one of {sorted(_RANKINGS)}, got {ranking!r}")
        request = grasps_pb2.PlanGraspsRequest(ranking=_RANKINGS[ranking], max_grasps=max_grasps,
                                               seed=seed, grasp_model=grasp_model,
                                               return_features=return_features)
        if isinstance(gripper, GripperGeometry):
            request.gripper_geometry.CopyFrom(gripper.to_proto())
        else:
            request.gripper_name = gripper
        if (points is None) == (depth is None):
            raise ValueError("give exactly one of points or depth")
        if points is not None:
            xyz = np.ascontiguousarray(points, dtype="<f4")
            if xyz.ndim != 2 or xyz.shape[1] != 3:
                raise ValueError(f"points: expected shape (N, 3), got {xyz.shape}")
            request.point_cloud.xyz = xyz.tobytes()
        else:
            image = np.asarray(depth)
            if image.ndim != 2:
                raise ValueError(f"depth: expected an (H, W) image, got shape {image.shape}")
            if intrinsics is None:
                raise ValueError("intrinsics: required with depth (fx, fy, cx, cy)")
            fx, fy, cx, cy = intrinsics
            request.depth_image.intrinsics.CopyFrom(grasps_pb2.CameraIntrinsics(
                width=image.shape[1], height=image.shape[0], fx=fx, fy=fy, cx=cx, cy=cy))
            if image.dtype == np.uint16:
                request.depth_image.encoding = grasps_pb2.DEPTH_ENCODING_UINT16
                request.depth_image.depth_scale = depth_scale
                request.depth_image.data = np.ascontiguousarray(image, dtype="<u2").tobytes()
            else:
                request.depth_image.encoding = grasps_pb2.DEPTH_ENCODING_FLOAT32
                request.depth_image.data = np.ascontiguousarray(image, dtype="<f4").tobytes()
        if world_from_camera is not None:
            request.world_from_camera.CopyFrom(pose_from_matrix(world_from_camera))
        if workspace is not None:
            request.workspace_in_world.CopyFrom(_box(workspace))
        if support_plane is not None:
            pa, pb, pc, pd = (float(v) for v in np.asarray(support_plane, np.float64).reshape(4))
            request.support_plane_in_world.CopyFrom(grasps_pb2.Plane(a=pa, b=pb, c=pc, d=pd))
        if object_id is not None:
            request.object_id = object_id
        elif box is not None:
            request.box_in_world.CopyFrom(_box(box))
        elif mask is not None:
            m = np.asarray(mask)
            request.mask.CopyFrom(grasps_pb2.ImageMask(
                width=m.shape[1], height=m.shape[0], data=(m != 0).astype(np.uint8).tobytes()))
        request.grasp.num_samples = num_samples
        request.grasp.friction = friction
        if approach is not None:
            a = np.asarray(approach, dtype=np.float64)
            request.grasp.approach_in_world.CopyFrom(geometry_pb2.Vector3(x=a[0], y=a[1], z=a[2]))
            request.grasp.max_approach_angle = max_approach_angle
        request.motion.pregrasp_distance = pregrasp_distance
        request.motion.lift_distance = lift_distance
        if robot is not None:
            request.reachability.robot = robot
            if world_from_base is not None:
                request.reachability.world_from_base.CopyFrom(pose_from_matrix(world_from_base))
        return _plan_result(self._call("PlanGrasps", self.stub.PlanGrasps, request,
                                       timeout=timeout))

    # --- models and policies ---------------------------------------------------------------

    def step_policy(self, model: str, observations: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Actions for one observation (D,) → (A,), or a batch (B, D) → (B, A)."""
        obs = np.asarray(observations, dtype=np.float32)
        single = obs.ndim == 1
        rows = obs.reshape(1, -1) if single else obs
        request = policy_pb2.StepPolicyRequest(
            model=model, observations=rows.ravel(), batch_size=rows.shape[0]
        )
        response = self._call("StepPolicy", self.stub.StepPolicy, request)
        actions = np.asarray(response.actions, dtype=np.float32).reshape(
            response.batch_size, response.action_dim
        )
        return actions[0] if single else actions

    def stream_policy(
        self, model: str, observations: Iterable[npt.ArrayLike]
    ) -> Iterator[tuple[int, npt.NDArray[np.float32]]]:
        """One control-loop session: yields (sequence, action) for each observation, in order.

        ``observations`` is consumed lazily, so a loop can compute each observation from the
        previous action (use a generator fed from the loop).
        """

        def requests() -> Iterator[policy_pb2.PolicyStreamRequest]:
            for i, obs in enumerate(observations):
                yield policy_pb2.PolicyStreamRequest(
                    model=model if i == 0 else "", sequence=i,
                    observation=np.asarray(obs, dtype=np.float32).ravel(),
                )

        try:
            for answer in self.stub.StreamPolicy(requests()):
                yield answer.sequence, np.asarray(answer.action, dtype=np.float32)
        except grpc.RpcError as error:
            raise GraspdError.from_rpc_error("StreamPolicy", error) from None

    def policy_session(self, model: str) -> PolicySession:
        """A StreamPolicy session stepped one observation at a time (see
        :class:`PolicySession`); ``stream_policy`` suits loops that are a generator."""
        return PolicySession(self.stub.StreamPolicy, model)

    def list_models(self) -> list[ModelInfo]:
        """The TorchScript models the server has loaded."""
        response = self._call("ListModels", self.stub.ListModels, policy_pb2.ListModelsRequest())
        kinds = {1: "grasp_quality", 2: "policy"}
        return [
            ModelInfo(m.name, kinds.get(m.kind, "unknown"), m.input_dim, m.output_dim, m.device,
                      m.manifest, m.feature_spec, m.is_default)
            for m in response.models
        ]
