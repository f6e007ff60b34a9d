"""Writing RealSense recordings: :func:`write_recording` records depth images (e.g. simulated
frames), optionally with colour, as a ``.db3`` through pyrealsense2's software device; it plays
back like a recording from a camera."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.realsense.capture import import_pyrealsense2

__all__ = ["write_recording"]


def write_recording(
    path: str | Path,
    depths: Sequence[npt.ArrayLike],
    intrinsics: tuple[float, float, float, float],
    *,
    depth_scale: float = 0.001,
    fps: int = 30,
    colors: Sequence[npt.ArrayLike] | None = None,
    name: str = "graspd software D435",
    serial: str = "000000000000",
) -> Path:
    """Records uint16 depth images (all (H, W), ``depth_scale`` metres per unit, with pinhole
    ``intrinsics`` (fx, fy, cx, cy)) as a RealSense ``.db3`` through pyrealsense2's software
    device; ``colors`` adds an rgb8 (H, W, 3) colour stream registered to the depth camera
    (identity extrinsics). Returns the path."""
    out = Path(path)
    if out.suffix.lower() != ".db3":
        raise ValueError(f"{out}: pyrealsense2 records .db3 files only")
    images = [np.ascontiguousarray(d, dtype=np.uint16) for d in depths]
    if not images:
        raise ValueError("depths: no frames to record")
    height, width = images[0].shape
    if any(d.shape != (height, width) for d in images):
        raise ValueError("depths: every frame must have the same shape")
    rgb = None
    if colors is not None:
        rgb = [np.ascontiguousarray(c, dtype=np.uint8) for c in colors]
        if len(rgb) != len(images) or any(c.shape != (height, width, 3) for c in rgb):
            raise ValueError(f"colors: expected {len(images)} images of ({height}, {width}, 3)")
    if out.exists():
        out.unlink()
    rs = import_pyrealsense2()
    fx, fy, cx, cy = intrinsics

    def stream(kind: Any, fmt: Any, bpp: int, uid: int) -> Any:
        k = rs.intrinsics()
        k.width, k.height = width, height
        k.fx, k.fy, k.ppx, k.ppy = fx, fy, cx, cy
        k.model = rs.distortion.brown_conrady
        k.coeffs = [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = kind, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = width, height, fps, bpp, fmt
        vs.intrinsics = k
        return vs

    device = rs.software_device()
    device.register_info(rs.camera_info.name, name)
    device.register_info(rs.camera_info.serial_number, serial)
    depth_sensor = device.add_sensor("Stereo Module")
    depth_profile = depth_sensor.add_video_stream(stream(rs.stream.depth, rs.format.z16, 2, 0))
    depth_sensor.add_read_only_option(rs.option.depth_units, float(depth_scale))
    sensors: list[tuple[Any, Any, int, Sequence[npt.NDArray[np.generic]]]] = [
        (depth_sensor, depth_profile, 2, images)]
    if rgb is not None:
        color_sensor = device.add_sensor("RGB Camera")
        color_profile = color_sensor.add_video_stream(
            stream(rs.stream.color, rs.format.rgb8, 3, 1))
        identity = rs.extrinsics()
        identity.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        identity.translation = [0.0, 0.0, 0.0]
        depth_profile.register_extrinsics_to(color_profile, identity)
        sensors.append((color_sensor, color_profile, 3, rgb))

    recorder = rs.recorder(str(out), device)
    queues = []
    for sensor, profile, _, _ in sensors:
        queue = rs.frame_queue(4)
        sensor.open(profile)
        sensor.start(queue)
        queues.append(queue)
    try:
        for i in range(len(images)):
            for (sensor, profile, bpp, data), queue in zip(sensors, queues, strict=True):
                frame = rs.software_video_frame()
                frame.pixels = data[i]
                frame.stride = width * bpp
                frame.bpp = bpp
                frame.timestamp = i * 1000.0 / fps
                frame.domain = rs.timestamp_domain.hardware_clock
                frame.frame_number = i
                frame.profile = profile.as_video_stream_profile()
                if bpp == 2:
                    frame.depth_units = float(depth_scale)
                sensor.on_video_frame(frame)
                queue.wait_for_frame(5000)
    finally:
        for sensor, _, _, _ in sensors:
            sensor.stop()
            sensor.close()
        del recorder  # closes the file
    return out
