from graspd.v1 import geometry_pb2 as _geometry_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class JointKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    JOINT_KIND_UNSPECIFIED: _ClassVar[JointKind]
    JOINT_KIND_REVOLUTE: _ClassVar[JointKind]
    JOINT_KIND_CONTINUOUS: _ClassVar[JointKind]
    JOINT_KIND_PRISMATIC: _ClassVar[JointKind]

class IkMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    IK_MODE_AUTO: _ClassVar[IkMode]
    IK_MODE_ANALYTIC: _ClassVar[IkMode]
    IK_MODE_NUMERICAL: _ClassVar[IkMode]

class IkStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    IK_STATUS_UNSPECIFIED: _ClassVar[IkStatus]
    IK_STATUS_SOLVED: _ClassVar[IkStatus]
    IK_STATUS_UNREACHABLE: _ClassVar[IkStatus]
    IK_STATUS_TIMEOUT: _ClassVar[IkStatus]
JOINT_KIND_UNSPECIFIED: JointKind
JOINT_KIND_REVOLUTE: JointKind
JOINT_KIND_CONTINUOUS: JointKind
JOINT_KIND_PRISMATIC: JointKind
IK_MODE_AUTO: IkMode
IK_MODE_ANALYTIC: IkMode
IK_MODE_NUMERICAL: IkMode
IK_STATUS_UNSPECIFIED: IkStatus
IK_STATUS_SOLVED: IkStatus
IK_STATUS_UNREACHABLE: IkStatus
IK_STATUS_TIMEOUT: IkStatus

class Joint(_message.Message):
    __slots__ = ("name", "kind", "lower", "upper", "max_velocity")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    MAX_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: JointKind
    lower: float
    upper: float
    max_velocity: float
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[_Union[JointKind, str]] = ..., lower: _Optional[float] = ..., upper: _Optional[float] = ..., max_velocity: _Optional[float] = ...) -> None: ...

class RobotInfo(_message.Message):
    __slots__ = ("name", "base_link", "tip_link", "joints", "analytic_ik", "tip_from_tcp", "builtin")
    NAME_FIELD_NUMBER: _ClassVar[int]
    BASE_LINK_FIELD_NUMBER: _ClassVar[int]
    TIP_LINK_FIELD_NUMBER: _ClassVar[int]
    JOINTS_FIELD_NUMBER: _ClassVar[int]
    ANALYTIC_IK_FIELD_NUMBER: _ClassVar[int]
    TIP_FROM_TCP_FIELD_NUMBER: _ClassVar[int]
    BUILTIN_FIELD_NUMBER: _ClassVar[int]
    name: str
    base_link: str
    tip_link: str
    joints: _containers.RepeatedCompositeFieldContainer[Joint]
    analytic_ik: bool
    tip_from_tcp: _geometry_pb2.Pose
    builtin: bool
    def __init__(self, name: _Optional[str] = ..., base_link: _Optional[str] = ..., tip_link: _Optional[str] = ..., joints: _Optional[_Iterable[_Union[Joint, _Mapping]]] = ..., analytic_ik: _Optional[bool] = ..., tip_from_tcp: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., builtin: _Optional[bool] = ...) -> None: ...

class ListRobotsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListRobotsResponse(_message.Message):
    __slots__ = ("robots",)
    ROBOTS_FIELD_NUMBER: _ClassVar[int]
    robots: _containers.RepeatedCompositeFieldContainer[RobotInfo]
    def __init__(self, robots: _Optional[_Iterable[_Union[RobotInfo, _Mapping]]] = ...) -> None: ...

class RegisterRobotRequest(_message.Message):
    __slots__ = ("name", "urdf", "base_link", "tip_link", "tip_from_tcp", "replace")
    NAME_FIELD_NUMBER: _ClassVar[int]
    URDF_FIELD_NUMBER: _ClassVar[int]
    BASE_LINK_FIELD_NUMBER: _ClassVar[int]
    TIP_LINK_FIELD_NUMBER: _ClassVar[int]
    TIP_FROM_TCP_FIELD_NUMBER: _ClassVar[int]
    REPLACE_FIELD_NUMBER: _ClassVar[int]
    name: str
    urdf: str
    base_link: str
    tip_link: str
    tip_from_tcp: _geometry_pb2.Pose
    replace: bool
    def __init__(self, name: _Optional[str] = ..., urdf: _Optional[str] = ..., base_link: _Optional[str] = ..., tip_link: _Optional[str] = ..., tip_from_tcp: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., replace: _Optional[bool] = ...) -> None: ...

class RegisterRobotResponse(_message.Message):
    __slots__ = ("robot",)
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    robot: RobotInfo
    def __init__(self, robot: _Optional[_Union[RobotInfo, _Mapping]] = ...) -> None: ...

class JointPositions(_message.Message):
    __slots__ = ("positions",)
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    positions: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, positions: _Optional[_Iterable[float]] = ...) -> None: ...

class ForwardKinematicsRequest(_message.Message):
    __slots__ = ("robot", "configurations", "all_links", "tip_from_tcp")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    CONFIGURATIONS_FIELD_NUMBER: _ClassVar[int]
    ALL_LINKS_FIELD_NUMBER: _ClassVar[int]
    TIP_FROM_TCP_FIELD_NUMBER: _ClassVar[int]
    robot: str
    configurations: _containers.RepeatedCompositeFieldContainer[JointPositions]
    all_links: bool
    tip_from_tcp: _geometry_pb2.Pose
    def __init__(self, robot: _Optional[str] = ..., configurations: _Optional[_Iterable[_Union[JointPositions, _Mapping]]] = ..., all_links: _Optional[bool] = ..., tip_from_tcp: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ...) -> None: ...

class LinkPose(_message.Message):
    __slots__ = ("link", "pose_in_base")
    LINK_FIELD_NUMBER: _ClassVar[int]
    POSE_IN_BASE_FIELD_NUMBER: _ClassVar[int]
    link: str
    pose_in_base: _geometry_pb2.Pose
    def __init__(self, link: _Optional[str] = ..., pose_in_base: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ...) -> None: ...

class ForwardKinematicsResult(_message.Message):
    __slots__ = ("tcp_in_base", "links")
    TCP_IN_BASE_FIELD_NUMBER: _ClassVar[int]
    LINKS_FIELD_NUMBER: _ClassVar[int]
    tcp_in_base: _geometry_pb2.Pose
    links: _containers.RepeatedCompositeFieldContainer[LinkPose]
    def __init__(self, tcp_in_base: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., links: _Optional[_Iterable[_Union[LinkPose, _Mapping]]] = ...) -> None: ...

class ForwardKinematicsResponse(_message.Message):
    __slots__ = ("results",)
    RESULTS_FIELD_NUMBER: _ClassVar[int]
    results: _containers.RepeatedCompositeFieldContainer[ForwardKinematicsResult]
    def __init__(self, results: _Optional[_Iterable[_Union[ForwardKinematicsResult, _Mapping]]] = ...) -> None: ...

class SolveIkRequest(_message.Message):
    __slots__ = ("robot", "targets_in_base", "seed", "mode", "all_solutions", "position_tolerance", "orientation_tolerance", "timeout_us", "tip_from_tcp", "random_seed")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TARGETS_IN_BASE_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    ALL_SOLUTIONS_FIELD_NUMBER: _ClassVar[int]
    POSITION_TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    TIMEOUT_US_FIELD_NUMBER: _ClassVar[int]
    TIP_FROM_TCP_FIELD_NUMBER: _ClassVar[int]
    RANDOM_SEED_FIELD_NUMBER: _ClassVar[int]
    robot: str
    targets_in_base: _containers.RepeatedCompositeFieldContainer[_geometry_pb2.Pose]
    seed: JointPositions
    mode: IkMode
    all_solutions: bool
    position_tolerance: float
    orientation_tolerance: float
    timeout_us: int
    tip_from_tcp: _geometry_pb2.Pose
    random_seed: int
    def __init__(self, robot: _Optional[str] = ..., targets_in_base: _Optional[_Iterable[_Union[_geometry_pb2.Pose, _Mapping]]] = ..., seed: _Optional[_Union[JointPositions, _Mapping]] = ..., mode: _Optional[_Union[IkMode, str]] = ..., all_solutions: _Optional[bool] = ..., position_tolerance: _Optional[float] = ..., orientation_tolerance: _Optional[float] = ..., timeout_us: _Optional[int] = ..., tip_from_tcp: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., random_seed: _Optional[int] = ...) -> None: ...

class IkSolution(_message.Message):
    __slots__ = ("joints", "position_error", "orientation_error")
    JOINTS_FIELD_NUMBER: _ClassVar[int]
    POSITION_ERROR_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_ERROR_FIELD_NUMBER: _ClassVar[int]
    joints: JointPositions
    position_error: float
    orientation_error: float
    def __init__(self, joints: _Optional[_Union[JointPositions, _Mapping]] = ..., position_error: _Optional[float] = ..., orientation_error: _Optional[float] = ...) -> None: ...

class IkResult(_message.Message):
    __slots__ = ("status", "solutions", "solver", "iterations", "best_position_error", "best_orientation_error", "message", "elapsed_us")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    SOLUTIONS_FIELD_NUMBER: _ClassVar[int]
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    BEST_POSITION_ERROR_FIELD_NUMBER: _ClassVar[int]
    BEST_ORIENTATION_ERROR_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    ELAPSED_US_FIELD_NUMBER: _ClassVar[int]
    status: IkStatus
    solutions: _containers.RepeatedCompositeFieldContainer[IkSolution]
    solver: str
    iterations: int
    best_position_error: float
    best_orientation_error: float
    message: str
    elapsed_us: int
    def __init__(self, status: _Optional[_Union[IkStatus, str]] = ..., solutions: _Optional[_Iterable[_Union[IkSolution, _Mapping]]] = ..., solver: _Optional[str] = ..., iterations: _Optional[int] = ..., best_position_error: _Optional[float] = ..., best_orientation_error: _Optional[float] = ..., message: _Optional[str] = ..., elapsed_us: _Optional[int] = ...) -> None: ...

class SolveIkResponse(_message.Message):
    __slots__ = ("results",)
    RESULTS_FIELD_NUMBER: _ClassVar[int]
    results: _containers.RepeatedCompositeFieldContainer[IkResult]
    def __init__(self, results: _Optional[_Iterable[_Union[IkResult, _Mapping]]] = ...) -> None: ...
