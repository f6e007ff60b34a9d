"""``graspd-realsense``: depth frames from an Intel RealSense camera (D435, D415, L515) or a
RealSense recording, sent to PlanGrasps; the top grasps printed and optionally logged to rerun.

* :mod:`~graspd.realsense.capture`: :class:`RealSenseSource`, frames from a live camera through
  pyrealsense2 (the first one connected, or ``serial``; a depth stream, 640×480 z16 at 30 fps by
  default), optionally aligned to the colour stream and passed through the decimation, spatial
  and temporal filters; or from a recording (``playback``): a ROS1 ``.bag`` or the rosbag2
  ``.db3`` that pyrealsense2 2.59 writes, played once, every frame delivered (``real_time``
  plays at the recorded speed instead, dropping frames the planner cannot keep up with);
* :mod:`~graspd.realsense.recording`: :func:`write_recording` writes depth images (e.g.
  simulated frames) as a ``.db3`` recording through pyrealsense2's software device, which plays
  back like one from a camera;
* :mod:`~graspd.realsense.planning`: :func:`plan_stream`, PlanGrasps on a source's frames;
* :mod:`~graspd.realsense.view`: :class:`RerunLogger`, frames and grasps in rerun, the grippers
  drawn from the geometry the server reports;
* :mod:`~graspd.realsense.cli`: the ``graspd-realsense`` command line (also
  ``python -m graspd.realsense``).

Each planned frame goes to the server as a uint16 depth image with the intrinsics of the frame's
stream profile (after decimation or alignment) and the depth scale of the depth sensor; lens
distortion is not sent (the D4xx depth stream has none). ``--camera-pose FILE.npy`` supplies
the 4×4 ``world_from_camera`` (camera optical frame: z forward, x right, y down); without it
grasps are in the camera frame.

Command line::

    graspd-realsense --address 127.0.0.1:50051 --frames 10 --every 3
    graspd-realsense --playback scene.db3 --camera-pose world_from_camera.npy \\
        --workspace -0.25 -0.25 -0.02 0.25 0.25 0.3 --rerun save:recordings

``--rerun`` takes the server's forms (``off``, ``save:DIR``, ``connect:ADDR``; see
:mod:`graspd.viz`).
"""

from graspd.realsense.capture import (
    DepthCapture,
    RealSenseError,
    RealSenseSource,
    import_pyrealsense2,
)
from graspd.realsense.cli import main
from graspd.realsense.planning import plan_stream
from graspd.realsense.recording import write_recording
from graspd.realsense.view import RerunLogger
from graspd.viz import gripper_strips

__all__ = [
    "DepthCapture",
    "RealSenseError",
    "RealSenseSource",
    "RerunLogger",
    "gripper_strips",
    "import_pyrealsense2",
    "main",
    "plan_stream",
    "write_recording",
]
