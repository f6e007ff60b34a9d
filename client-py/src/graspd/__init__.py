"""graspd: Python client of the grasp-planning service for robot cells.

``graspd.Client`` speaks to a server; ``graspctl`` is the command line. The generated protobuf
stubs live in ``graspd.v1``.
"""

from graspd.client import (
    DEFAULT_ADDRESS,
    Client,
    GripperGeometry,
    JointInfo,
    ModelInfo,
    PlanResult,
    PolicySession,
    RobotInfo,
)
from graspd.errors import GraspdError

__all__ = [
    "DEFAULT_ADDRESS",
    "Client",
    "GraspdError",
    "GripperGeometry",
    "JointInfo",
    "ModelInfo",
    "PlanResult",
    "PolicySession",
    "RobotInfo",
]
__version__ = "0.1.0"
