from graspd.v1 import grasps_pb2 as _grasps_pb2
from graspd.v1 import kinematics_pb2 as _kinematics_pb2
from graspd.v1 import policy_pb2 as _policy_pb2
from google.protobuf import descriptor as _descriptor
from typing import ClassVar as _ClassVar

DESCRIPTOR: _descriptor.FileDescriptor
