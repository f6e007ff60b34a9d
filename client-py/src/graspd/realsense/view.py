"""Frames and grasps logged to rerun: :class:`RerunLogger`, the ``--rerun`` of
``graspd-realsense``."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from graspd.client import PlanResult
from graspd.realsense.capture import DepthCapture
from graspd.viz import RerunTarget, gripper_strips, open_recording, parse_rerun_target

__all__ = ["RerunLogger"]


def _rank_colors(n: int) -> npt.NDArray[np.uint8]:
    """Green (best) to red (worst) over ``n`` grasps."""
    t = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)
    return np.stack([255 * t, 220 * (1 - t) + 35 * t, 40 + 0 * t], axis=1).astype(np.uint8)


class RerunLogger:
    """Logs frames and grasps to rerun; ``target`` is a ``--rerun`` value other than ``off``
    (see :mod:`graspd.viz`), as text or parsed.

    Entities: ``world/camera`` (pose and pinhole), ``world/camera/depth`` (depth image),
    ``world/camera/points`` (the cloud), ``world/grasps`` (one gripper per grasp, drawn from the
    geometry the server planned for, coloured by rank, best green); on the timeline ``frame``
    (the source's frame index)."""

    def __init__(self, target: RerunTarget | str, *, application_id: str = "graspd-realsense",
                 point_stride: int = 2) -> None:
        import rerun as rr

        parsed = parse_rerun_target(target) if isinstance(target, str) else target
        recording = open_recording(parsed, application_id)
        if recording is None:
            raise ValueError("rerun: `off` logs nothing")
        self.rr = rr
        self.recording = recording
        self.point_stride = point_stride
        self._view_logged = False

    def log(self, capture: DepthCapture, result: PlanResult | None,
            world_from_camera: npt.ArrayLike | None = None) -> None:
        rr, rec = self.rr, self.recording
        rec.set_time("frame", sequence=capture.index)
        if not self._view_logged:
            # Without a camera pose the world frame is the camera's optical frame.
            view = (rr.ViewCoordinates.RDF if world_from_camera is None
                    else rr.ViewCoordinates.RIGHT_HAND_Z_UP)
            rec.log("world", view, static=True)
            self._view_logged = True
        pose = np.eye(4) if world_from_camera is None else np.asarray(world_from_camera, float)
        fx, fy, cx, cy = capture.intrinsics
        rec.log("world/camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        rec.log("world/camera", rr.Pinhole(focal_length=[fx, fy], principal_point=[cx, cy],
                                           resolution=[capture.width, capture.height],
                                           camera_xyz=rr.ViewCoordinates.RDF,
                                           image_plane_distance=0.1))
        rec.log("world/camera/depth",
                rr.DepthImage(capture.depth, meter=1.0 / capture.depth_scale))
        if capture.color is not None:
            rec.log("world/camera/color", rr.Image(capture.color))
        rec.log("world/camera/points",
                rr.Points3D(capture.points(self.point_stride), radii=0.0015,
                            colors=[160, 160, 170]))
        self._log_grasps(result)

    def _log_grasps(self, result: PlanResult | None) -> None:
        rr, rec = self.rr, self.recording
        grasps = result.grasps if result is not None else []
        if not grasps:
            rec.log("world/grasps", rr.Clear(recursive=False))
            return
        colors = _rank_colors(len(grasps))
        labels = [f"#{i + 1} {grasp.rank:.3f}" for i, grasp in enumerate(grasps)]
        gripper = result.gripper if result is not None else None
        if gripper is None:
            # A server that does not report its gripper: the grasp centres only.
            rec.log("world/grasps", rr.Points3D([g.pose_in_world[:3, 3] for g in grasps],
                                                colors=colors, labels=labels, radii=0.003))
            return
        strips: list[npt.NDArray[np.float64]] = []
        strip_colors: list[npt.NDArray[np.uint8]] = []
        strip_labels: list[str] = []
        for grasp, color, label in zip(grasps, colors, labels, strict=True):
            for strip in gripper_strips(grasp.pose_in_world, grasp.width, grasp.depth, gripper):
                strips.append(strip)
                strip_colors.append(color)
                strip_labels.append(label)
        rec.log("world/grasps", rr.LineStrips3D(strips, colors=strip_colors, labels=strip_labels,
                                                radii=0.001))

    def close(self) -> None:
        self.recording.flush()
        self.recording.disconnect()
