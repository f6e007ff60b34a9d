from graspd.v1 import geometry_pb2 as _geometry_pb2
from graspd.v1 import kinematics_pb2 as _kinematics_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class DepthEncoding(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DEPTH_ENCODING_UNSPECIFIED: _ClassVar[DepthEncoding]
    DEPTH_ENCODING_UINT16: _ClassVar[DepthEncoding]
    DEPTH_ENCODING_FLOAT32: _ClassVar[DepthEncoding]

class Ranking(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RANKING_AUTO: _ClassVar[Ranking]
    RANKING_ANALYTIC: _ClassVar[Ranking]
    RANKING_LEARNED: _ClassVar[Ranking]
    RANKING_RANDOM: _ClassVar[Ranking]
DEPTH_ENCODING_UNSPECIFIED: DepthEncoding
DEPTH_ENCODING_UINT16: DepthEncoding
DEPTH_ENCODING_FLOAT32: DepthEncoding
RANKING_AUTO: Ranking
RANKING_ANALYTIC: Ranking
RANKING_LEARNED: Ranking
RANKING_RANDOM: Ranking

class PointCloud(_message.Message):
    __slots__ = ("xyz", "rgb")
    XYZ_FIELD_NUMBER: _ClassVar[int]
    RGB_FIELD_NUMBER: _ClassVar[int]
    xyz: bytes
    rgb: bytes
    def __init__(self, xyz: _Optional[bytes] = ..., rgb: _Optional[bytes] = ...) -> None: ...

class CameraIntrinsics(_message.Message):
    __slots__ = ("width", "height", "fx", "fy", "cx", "cy")
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    FX_FIELD_NUMBER: _ClassVar[int]
    FY_FIELD_NUMBER: _ClassVar[int]
    CX_FIELD_NUMBER: _ClassVar[int]
    CY_FIELD_NUMBER: _ClassVar[int]
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    def __init__(self, width: _Optional[int] = ..., height: _Optional[int] = ..., fx: _Optional[float] = ..., fy: _Optional[float] = ..., cx: _Optional[float] = ..., cy: _Optional[float] = ...) -> None: ...

class DepthImage(_message.Message):
    __slots__ = ("intrinsics", "encoding", "data", "depth_scale", "rgb")
    INTRINSICS_FIELD_NUMBER: _ClassVar[int]
    ENCODING_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_FIELD_NUMBER: _ClassVar[int]
    RGB_FIELD_NUMBER: _ClassVar[int]
    intrinsics: CameraIntrinsics
    encoding: DepthEncoding
    data: bytes
    depth_scale: float
    rgb: bytes
    def __init__(self, intrinsics: _Optional[_Union[CameraIntrinsics, _Mapping]] = ..., encoding: _Optional[_Union[DepthEncoding, str]] = ..., data: _Optional[bytes] = ..., depth_scale: _Optional[float] = ..., rgb: _Optional[bytes] = ...) -> None: ...

class ImageMask(_message.Message):
    __slots__ = ("width", "height", "data")
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    width: int
    height: int
    data: bytes
    def __init__(self, width: _Optional[int] = ..., height: _Optional[int] = ..., data: _Optional[bytes] = ...) -> None: ...

class Plane(_message.Message):
    __slots__ = ("a", "b", "c", "d")
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    C_FIELD_NUMBER: _ClassVar[int]
    D_FIELD_NUMBER: _ClassVar[int]
    a: float
    b: float
    c: float
    d: float
    def __init__(self, a: _Optional[float] = ..., b: _Optional[float] = ..., c: _Optional[float] = ..., d: _Optional[float] = ...) -> None: ...

class GripperGeometry(_message.Message):
    __slots__ = ("max_width", "min_width", "finger_length", "finger_width", "finger_thickness", "palm_depth", "palm_width", "flange_to_tcp", "palm_length", "tcp_to_fingertip")
    MAX_WIDTH_FIELD_NUMBER: _ClassVar[int]
    MIN_WIDTH_FIELD_NUMBER: _ClassVar[int]
    FINGER_LENGTH_FIELD_NUMBER: _ClassVar[int]
    FINGER_WIDTH_FIELD_NUMBER: _ClassVar[int]
    FINGER_THICKNESS_FIELD_NUMBER: _ClassVar[int]
    PALM_DEPTH_FIELD_NUMBER: _ClassVar[int]
    PALM_WIDTH_FIELD_NUMBER: _ClassVar[int]
    FLANGE_TO_TCP_FIELD_NUMBER: _ClassVar[int]
    PALM_LENGTH_FIELD_NUMBER: _ClassVar[int]
    TCP_TO_FINGERTIP_FIELD_NUMBER: _ClassVar[int]
    max_width: float
    min_width: float
    finger_length: float
    finger_width: float
    finger_thickness: float
    palm_depth: float
    palm_width: float
    flange_to_tcp: float
    palm_length: float
    tcp_to_fingertip: float
    def __init__(self, max_width: _Optional[float] = ..., min_width: _Optional[float] = ..., finger_length: _Optional[float] = ..., finger_width: _Optional[float] = ..., finger_thickness: _Optional[float] = ..., palm_depth: _Optional[float] = ..., palm_width: _Optional[float] = ..., flange_to_tcp: _Optional[float] = ..., palm_length: _Optional[float] = ..., tcp_to_fingertip: _Optional[float] = ...) -> None: ...

class PerceptionParams(_message.Message):
    __slots__ = ("voxel_size", "outlier_neighbours", "outlier_std_ratio", "plane_distance", "cluster_tolerance", "min_cluster_points", "normal_neighbours")
    VOXEL_SIZE_FIELD_NUMBER: _ClassVar[int]
    OUTLIER_NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    OUTLIER_STD_RATIO_FIELD_NUMBER: _ClassVar[int]
    PLANE_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    CLUSTER_TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    MIN_CLUSTER_POINTS_FIELD_NUMBER: _ClassVar[int]
    NORMAL_NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    voxel_size: float
    outlier_neighbours: int
    outlier_std_ratio: float
    plane_distance: float
    cluster_tolerance: float
    min_cluster_points: int
    normal_neighbours: int
    def __init__(self, voxel_size: _Optional[float] = ..., outlier_neighbours: _Optional[int] = ..., outlier_std_ratio: _Optional[float] = ..., plane_distance: _Optional[float] = ..., cluster_tolerance: _Optional[float] = ..., min_cluster_points: _Optional[int] = ..., normal_neighbours: _Optional[int] = ...) -> None: ...

class GraspParams(_message.Message):
    __slots__ = ("num_samples", "friction", "approach_in_world", "max_approach_angle", "min_points_in_hand", "nms_distance", "nms_angle")
    NUM_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    FRICTION_FIELD_NUMBER: _ClassVar[int]
    APPROACH_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    MAX_APPROACH_ANGLE_FIELD_NUMBER: _ClassVar[int]
    MIN_POINTS_IN_HAND_FIELD_NUMBER: _ClassVar[int]
    NMS_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    NMS_ANGLE_FIELD_NUMBER: _ClassVar[int]
    num_samples: int
    friction: float
    approach_in_world: _geometry_pb2.Vector3
    max_approach_angle: float
    min_points_in_hand: int
    nms_distance: float
    nms_angle: float
    def __init__(self, num_samples: _Optional[int] = ..., friction: _Optional[float] = ..., approach_in_world: _Optional[_Union[_geometry_pb2.Vector3, _Mapping]] = ..., max_approach_angle: _Optional[float] = ..., min_points_in_hand: _Optional[int] = ..., nms_distance: _Optional[float] = ..., nms_angle: _Optional[float] = ...) -> None: ...

class GraspMotion(_message.Message):
    __slots__ = ("pregrasp_distance", "lift_distance")
    PREGRASP_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    LIFT_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    pregrasp_distance: float
    lift_distance: float
    def __init__(self, pregrasp_distance: _Optional[float] = ..., lift_distance: _Optional[float] = ...) -> None: ...

class Reachability(_message.Message):
    __slots__ = ("robot", "world_from_base", "pregrasp_distance", "lift_distance", "waypoints_per_segment")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    WORLD_FROM_BASE_FIELD_NUMBER: _ClassVar[int]
    PREGRASP_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    LIFT_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_PER_SEGMENT_FIELD_NUMBER: _ClassVar[int]
    robot: str
    world_from_base: _geometry_pb2.Pose
    pregrasp_distance: float
    lift_distance: float
    waypoints_per_segment: int
    def __init__(self, robot: _Optional[str] = ..., world_from_base: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., pregrasp_distance: _Optional[float] = ..., lift_distance: _Optional[float] = ..., waypoints_per_segment: _Optional[int] = ...) -> None: ...

class PlanGraspsRequest(_message.Message):
    __slots__ = ("point_cloud", "depth_image", "world_from_camera", "workspace_in_world", "object_id", "mask", "box_in_world", "gripper_name", "gripper_geometry", "perception", "grasp", "reachability", "ranking", "grasp_model", "max_grasps", "seed", "motion", "return_features", "support_plane_in_world")
    POINT_CLOUD_FIELD_NUMBER: _ClassVar[int]
    DEPTH_IMAGE_FIELD_NUMBER: _ClassVar[int]
    WORLD_FROM_CAMERA_FIELD_NUMBER: _ClassVar[int]
    WORKSPACE_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    OBJECT_ID_FIELD_NUMBER: _ClassVar[int]
    MASK_FIELD_NUMBER: _ClassVar[int]
    BOX_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    GRIPPER_NAME_FIELD_NUMBER: _ClassVar[int]
    GRIPPER_GEOMETRY_FIELD_NUMBER: _ClassVar[int]
    PERCEPTION_FIELD_NUMBER: _ClassVar[int]
    GRASP_FIELD_NUMBER: _ClassVar[int]
    REACHABILITY_FIELD_NUMBER: _ClassVar[int]
    RANKING_FIELD_NUMBER: _ClassVar[int]
    GRASP_MODEL_FIELD_NUMBER: _ClassVar[int]
    MAX_GRASPS_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MOTION_FIELD_NUMBER: _ClassVar[int]
    RETURN_FEATURES_FIELD_NUMBER: _ClassVar[int]
    SUPPORT_PLANE_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    point_cloud: PointCloud
    depth_image: DepthImage
    world_from_camera: _geometry_pb2.Pose
    workspace_in_world: _geometry_pb2.Box3
    object_id: int
    mask: ImageMask
    box_in_world: _geometry_pb2.Box3
    gripper_name: str
    gripper_geometry: GripperGeometry
    perception: PerceptionParams
    grasp: GraspParams
    reachability: Reachability
    ranking: Ranking
    grasp_model: str
    max_grasps: int
    seed: int
    motion: GraspMotion
    return_features: bool
    support_plane_in_world: Plane
    def __init__(self, point_cloud: _Optional[_Union[PointCloud, _Mapping]] = ..., depth_image: _Optional[_Union[DepthImage, _Mapping]] = ..., world_from_camera: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., workspace_in_world: _Optional[_Union[_geometry_pb2.Box3, _Mapping]] = ..., object_id: _Optional[int] = ..., mask: _Optional[_Union[ImageMask, _Mapping]] = ..., box_in_world: _Optional[_Union[_geometry_pb2.Box3, _Mapping]] = ..., gripper_name: _Optional[str] = ..., gripper_geometry: _Optional[_Union[GripperGeometry, _Mapping]] = ..., perception: _Optional[_Union[PerceptionParams, _Mapping]] = ..., grasp: _Optional[_Union[GraspParams, _Mapping]] = ..., reachability: _Optional[_Union[Reachability, _Mapping]] = ..., ranking: _Optional[_Union[Ranking, str]] = ..., grasp_model: _Optional[str] = ..., max_grasps: _Optional[int] = ..., seed: _Optional[int] = ..., motion: _Optional[_Union[GraspMotion, _Mapping]] = ..., return_features: _Optional[bool] = ..., support_plane_in_world: _Optional[_Union[Plane, _Mapping]] = ...) -> None: ...

class GraspScores(_message.Message):
    __slots__ = ("rank", "analytic", "learned", "epsilon", "gws_volume", "min_force_closure_friction")
    RANK_FIELD_NUMBER: _ClassVar[int]
    ANALYTIC_FIELD_NUMBER: _ClassVar[int]
    LEARNED_FIELD_NUMBER: _ClassVar[int]
    EPSILON_FIELD_NUMBER: _ClassVar[int]
    GWS_VOLUME_FIELD_NUMBER: _ClassVar[int]
    MIN_FORCE_CLOSURE_FRICTION_FIELD_NUMBER: _ClassVar[int]
    rank: float
    analytic: float
    learned: float
    epsilon: float
    gws_volume: float
    min_force_closure_friction: float
    def __init__(self, rank: _Optional[float] = ..., analytic: _Optional[float] = ..., learned: _Optional[float] = ..., epsilon: _Optional[float] = ..., gws_volume: _Optional[float] = ..., min_force_closure_friction: _Optional[float] = ...) -> None: ...

class JointPath(_message.Message):
    __slots__ = ("waypoints", "grasp_index")
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    GRASP_INDEX_FIELD_NUMBER: _ClassVar[int]
    waypoints: _containers.RepeatedCompositeFieldContainer[_kinematics_pb2.JointPositions]
    grasp_index: int
    def __init__(self, waypoints: _Optional[_Iterable[_Union[_kinematics_pb2.JointPositions, _Mapping]]] = ..., grasp_index: _Optional[int] = ...) -> None: ...

class Grasp(_message.Message):
    __slots__ = ("pose_in_camera", "pose_in_world", "pose_in_base", "width", "depth", "contact_a_in_camera", "contact_b_in_camera", "tcp_in_world", "flange_in_world", "scores", "object_id", "joints", "path", "pregrasp_tcp_in_world", "approach_distance", "opening", "lift_tcp_in_world", "lift_distance", "features")
    POSE_IN_CAMERA_FIELD_NUMBER: _ClassVar[int]
    POSE_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    POSE_IN_BASE_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    DEPTH_FIELD_NUMBER: _ClassVar[int]
    CONTACT_A_IN_CAMERA_FIELD_NUMBER: _ClassVar[int]
    CONTACT_B_IN_CAMERA_FIELD_NUMBER: _ClassVar[int]
    TCP_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    FLANGE_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    SCORES_FIELD_NUMBER: _ClassVar[int]
    OBJECT_ID_FIELD_NUMBER: _ClassVar[int]
    JOINTS_FIELD_NUMBER: _ClassVar[int]
    PATH_FIELD_NUMBER: _ClassVar[int]
    PREGRASP_TCP_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    APPROACH_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    OPENING_FIELD_NUMBER: _ClassVar[int]
    LIFT_TCP_IN_WORLD_FIELD_NUMBER: _ClassVar[int]
    LIFT_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    FEATURES_FIELD_NUMBER: _ClassVar[int]
    pose_in_camera: _geometry_pb2.Pose
    pose_in_world: _geometry_pb2.Pose
    pose_in_base: _geometry_pb2.Pose
    width: float
    depth: float
    contact_a_in_camera: _geometry_pb2.Vector3
    contact_b_in_camera: _geometry_pb2.Vector3
    tcp_in_world: _geometry_pb2.Pose
    flange_in_world: _geometry_pb2.Pose
    scores: GraspScores
    object_id: int
    joints: _kinematics_pb2.JointPositions
    path: JointPath
    pregrasp_tcp_in_world: _geometry_pb2.Pose
    approach_distance: float
    opening: float
    lift_tcp_in_world: _geometry_pb2.Pose
    lift_distance: float
    features: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, pose_in_camera: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., pose_in_world: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., pose_in_base: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., width: _Optional[float] = ..., depth: _Optional[float] = ..., contact_a_in_camera: _Optional[_Union[_geometry_pb2.Vector3, _Mapping]] = ..., contact_b_in_camera: _Optional[_Union[_geometry_pb2.Vector3, _Mapping]] = ..., tcp_in_world: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., flange_in_world: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., scores: _Optional[_Union[GraspScores, _Mapping]] = ..., object_id: _Optional[int] = ..., joints: _Optional[_Union[_kinematics_pb2.JointPositions, _Mapping]] = ..., path: _Optional[_Union[JointPath, _Mapping]] = ..., pregrasp_tcp_in_world: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., approach_distance: _Optional[float] = ..., opening: _Optional[float] = ..., lift_tcp_in_world: _Optional[_Union[_geometry_pb2.Pose, _Mapping]] = ..., lift_distance: _Optional[float] = ..., features: _Optional[_Iterable[float]] = ...) -> None: ...

class StageTiming(_message.Message):
    __slots__ = ("stage", "duration_ms")
    STAGE_FIELD_NUMBER: _ClassVar[int]
    DURATION_MS_FIELD_NUMBER: _ClassVar[int]
    stage: str
    duration_ms: float
    def __init__(self, stage: _Optional[str] = ..., duration_ms: _Optional[float] = ...) -> None: ...

class PlanCounts(_message.Message):
    __slots__ = ("input_points", "invalid_points", "workspace_points", "voxel_points", "outlier_points", "table_points", "objects", "sampled", "collided", "empty", "out_of_range", "approach_rejected", "unreachable", "suppressed", "kept", "workspace_rejected", "candidates", "unseen")
    INPUT_POINTS_FIELD_NUMBER: _ClassVar[int]
    INVALID_POINTS_FIELD_NUMBER: _ClassVar[int]
    WORKSPACE_POINTS_FIELD_NUMBER: _ClassVar[int]
    VOXEL_POINTS_FIELD_NUMBER: _ClassVar[int]
    OUTLIER_POINTS_FIELD_NUMBER: _ClassVar[int]
    TABLE_POINTS_FIELD_NUMBER: _ClassVar[int]
    OBJECTS_FIELD_NUMBER: _ClassVar[int]
    SAMPLED_FIELD_NUMBER: _ClassVar[int]
    COLLIDED_FIELD_NUMBER: _ClassVar[int]
    EMPTY_FIELD_NUMBER: _ClassVar[int]
    OUT_OF_RANGE_FIELD_NUMBER: _ClassVar[int]
    APPROACH_REJECTED_FIELD_NUMBER: _ClassVar[int]
    UNREACHABLE_FIELD_NUMBER: _ClassVar[int]
    SUPPRESSED_FIELD_NUMBER: _ClassVar[int]
    KEPT_FIELD_NUMBER: _ClassVar[int]
    WORKSPACE_REJECTED_FIELD_NUMBER: _ClassVar[int]
    CANDIDATES_FIELD_NUMBER: _ClassVar[int]
    UNSEEN_FIELD_NUMBER: _ClassVar[int]
    input_points: int
    invalid_points: int
    workspace_points: int
    voxel_points: int
    outlier_points: int
    table_points: int
    objects: int
    sampled: int
    collided: int
    empty: int
    out_of_range: int
    approach_rejected: int
    unreachable: int
    suppressed: int
    kept: int
    workspace_rejected: int
    candidates: int
    unseen: int
    def __init__(self, input_points: _Optional[int] = ..., invalid_points: _Optional[int] = ..., workspace_points: _Optional[int] = ..., voxel_points: _Optional[int] = ..., outlier_points: _Optional[int] = ..., table_points: _Optional[int] = ..., objects: _Optional[int] = ..., sampled: _Optional[int] = ..., collided: _Optional[int] = ..., empty: _Optional[int] = ..., out_of_range: _Optional[int] = ..., approach_rejected: _Optional[int] = ..., unreachable: _Optional[int] = ..., suppressed: _Optional[int] = ..., kept: _Optional[int] = ..., workspace_rejected: _Optional[int] = ..., candidates: _Optional[int] = ..., unseen: _Optional[int] = ...) -> None: ...

class PlanGraspsResponse(_message.Message):
    __slots__ = ("grasps", "timings", "counts", "plane_a", "plane_b", "plane_c", "plane_d", "ranking", "gripper_name", "gripper", "feature_spec", "grasp_model", "depth_scale", "depth_scale_points")
    GRASPS_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    COUNTS_FIELD_NUMBER: _ClassVar[int]
    PLANE_A_FIELD_NUMBER: _ClassVar[int]
    PLANE_B_FIELD_NUMBER: _ClassVar[int]
    PLANE_C_FIELD_NUMBER: _ClassVar[int]
    PLANE_D_FIELD_NUMBER: _ClassVar[int]
    RANKING_FIELD_NUMBER: _ClassVar[int]
    GRIPPER_NAME_FIELD_NUMBER: _ClassVar[int]
    GRIPPER_FIELD_NUMBER: _ClassVar[int]
    FEATURE_SPEC_FIELD_NUMBER: _ClassVar[int]
    GRASP_MODEL_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_POINTS_FIELD_NUMBER: _ClassVar[int]
    grasps: _containers.RepeatedCompositeFieldContainer[Grasp]
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    counts: PlanCounts
    plane_a: float
    plane_b: float
    plane_c: float
    plane_d: float
    ranking: Ranking
    gripper_name: str
    gripper: GripperGeometry
    feature_spec: str
    grasp_model: str
    depth_scale: float
    depth_scale_points: int
    def __init__(self, grasps: _Optional[_Iterable[_Union[Grasp, _Mapping]]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ..., counts: _Optional[_Union[PlanCounts, _Mapping]] = ..., plane_a: _Optional[float] = ..., plane_b: _Optional[float] = ..., plane_c: _Optional[float] = ..., plane_d: _Optional[float] = ..., ranking: _Optional[_Union[Ranking, str]] = ..., gripper_name: _Optional[str] = ..., gripper: _Optional[_Union[GripperGeometry, _Mapping]] = ..., feature_spec: _Optional[str] = ..., grasp_model: _Optional[str] = ..., depth_scale: _Optional[float] = ..., depth_scale_points: _Optional[int] = ...) -> None: ...
