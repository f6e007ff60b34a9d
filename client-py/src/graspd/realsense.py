"""``graspd-realsense``: depth frames from an Intel RealSense camera (D435, D415, L515) or a
RealSense recording, sent to PlanGrasps; the top grasps printed and optionally logged to rerun.

Sources:

* a live camera through pyrealsense2 (the first one connected, or ``--serial``): a depth stream
  (640×480 z16 at 30 fps by default), optionally aligned to the colour stream and passed through
  the decimation, spatial and temporal filters;
* a recording (``--playback FILE``): a ROS1 ``.bag`` or the rosbag2 ``.db3`` that pyrealsense2
  2.59 writes, played once, every frame delivered (``--real-time`` plays at the recorded speed
  instead, dropping frames the planner cannot keep up with).

Each planned frame goes to the server as a uint16 depth image with the intrinsics of the frame's
stream profile (after decimation or alignment) and the depth scale of the depth sensor; lens
distortion is not sent (the D4xx depth stream has none). ``--camera-pose FILE.npy`` supplies
the 4×4 ``world_from_camera`` (camera optical frame: z forward, x right, y down); without it
grasps are in the camera frame.

Command line::

    graspd-realsense --address 127.0.0.1:50051 --frames 10 --every 3
    graspd-realsense --playback scene.db3 --camera-pose world_from_camera.npy \\
        --workspace -0.25 -0.25 -0.02 0.25 0.25 0.3 --rerun save:grasps.rrd

:func:`write_recording` writes depth images (e.g. simulated frames) as a ``.db3`` recording
through pyrealsense2's software device, which plays back like one from a camera.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any

import grpc
import numpy as np
import numpy.typing as npt

from graspd.client import DEFAULT_ADDRESS, Client, PlanResult
from graspd.cloud_io import _preload_libusb
from graspd.errors import GraspdError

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

_SQLITE_MAGIC = b"SQLite format 3\x00"
_ROSBAG_MAGIC = b"#ROSBAG"
_END_GRACE_MS = 200


class RealSenseError(RuntimeError):
    """No camera, an unreadable recording, a missing stream, or frames that stopped coming."""


def import_pyrealsense2() -> ModuleType:
    """``import pyrealsense2``, loading a bundled libusb first if the system lacks one."""
    try:
        import pyrealsense2
    except ImportError as error:
        if "libusb" not in str(error) or not _preload_libusb():
            raise
        import pyrealsense2
    return pyrealsense2


@dataclass(frozen=True)
class DepthCapture:
    """One depth frame as it is sent to PlanGrasps.

    ``index`` counts the frames the source delivered (0 first); ``frame_number`` and
    ``timestamp_ms`` are the camera's. ``depth`` is (H, W) uint16 in ``depth_scale`` metres per
    unit (0 = no depth); ``intrinsics`` is (fx, fy, cx, cy) in pixels for that image.
    """

    index: int
    frame_number: int
    timestamp_ms: float
    depth: npt.NDArray[np.uint16]
    intrinsics: tuple[float, float, float, float]
    depth_scale: float
    color: npt.NDArray[np.uint8] | None = None

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])

    def points(self, stride: int = 1) -> npt.NDArray[np.float32]:
        """The valid pixels deprojected to (N, 3) metres in the camera optical frame, every
        ``stride``-th row and column."""
        fx, fy, cx, cy = self.intrinsics
        d = self.depth[::stride, ::stride]
        v, u = np.nonzero(d)
        z = d[v, u].astype(np.float64) * self.depth_scale
        u = u * stride
        v = v * stride
        xyz = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)
        return xyz.astype(np.float32)


def _check_recording(path: Path) -> None:
    if not path.exists():
        raise RealSenseError(f"{path}: no such recording")
    if not path.is_file():
        raise RealSenseError(f"{path}: not a file")
    with path.open("rb") as f:
        head = f.read(16)
    suffix = path.suffix.lower()
    if suffix not in (".bag", ".db3"):
        raise RealSenseError(f"{path}: expected a RealSense recording (.bag or .db3)")
    if suffix == ".bag" and head.startswith(_SQLITE_MAGIC):
        raise RealSenseError(f"{path}: a rosbag2 (SQLite) recording; rename it to .db3")
    if suffix == ".db3" and head.startswith(_ROSBAG_MAGIC):
        raise RealSenseError(f"{path}: a ROS1 bag recording; rename it to .bag")


class RealSenseSource:
    """Depth frames from a live camera (``playback=None``) or a recording; a context manager
    whose :meth:`frames` yields :class:`DepthCapture` objects.

    ``width``, ``height`` and ``fps`` choose the live depth (and colour) stream; a recording
    plays whatever it holds. ``decimation`` (2–8; 0 or 1 = off), ``spatial`` and ``temporal``
    enable librealsense's post-processing filters (spatial and temporal in disparity space, as
    librealsense recommends); ``align_to_color`` maps depth into the colour camera, which the
    source then also streams. ``timeout_ms`` bounds the wait for each live frame.
    """

    def __init__(
        self,
        *,
        playback: str | Path | None = None,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        align_to_color: bool = False,
        decimation: int = 0,
        spatial: bool = False,
        temporal: bool = False,
        real_time: bool = False,
        timeout_ms: int = 5000,
    ) -> None:
        if decimation not in (0, 1) and not 2 <= decimation <= 8:
            raise ValueError(f"decimation: expected 2..8 (or 0/1 for off), got {decimation}")
        self.playback = Path(playback) if playback is not None else None
        self.serial = serial
        self.width, self.height, self.fps = width, height, fps
        self.align_to_color = align_to_color
        self.decimation = decimation
        self.spatial = spatial
        self.temporal = temporal
        self.real_time = real_time
        self.timeout_ms = timeout_ms
        self.rs: Any = None
        self._pipeline: Any = None
        self._playback_device: Any = None
        self._played = False
        self._ended = threading.Event()
        self.depth_scale = 0.0
        self.device_name = ""
        self.device_serial = ""

    # --- opening and closing ----------------------------------------------------------------

    def start(self) -> RealSenseSource:
        if self.playback is not None:
            _check_recording(self.playback)
        rs = self.rs = import_pyrealsense2()
        config = rs.config()
        if self.playback is not None:
            try:
                config.enable_device_from_file(str(self.playback), repeat_playback=False)
            except RuntimeError as error:
                raise RealSenseError(f"{self.playback}: {error}") from None
            config.enable_stream(rs.stream.depth)
            if self.align_to_color:
                config.enable_stream(rs.stream.color)
        else:
            self._select_live_device(config)
            config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16,
                                 self.fps)
            if self.align_to_color:
                config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8,
                                     self.fps)
        pipeline = rs.pipeline()
        try:
            if self.playback is not None:
                # Real time off before the first frame is read: a pipeline keeps only the
                # newest frames, so a recording played faster than it is consumed loses some.
                playback = config.resolve(pipeline).get_device().as_playback()
                playback.set_real_time(self.real_time)
                self._played = False
                self._ended.clear()
                playback.set_status_changed_callback(self._on_status)
                self._playback_device = playback
            profile = pipeline.start(config)
        except RuntimeError as error:
            self._playback_device = None
            raise RealSenseError(self._start_error(error)) from None
        self._pipeline = pipeline
        device = profile.get_device()
        self.device_name = _info(rs, device, rs.camera_info.name)
        self.device_serial = _info(rs, device, rs.camera_info.serial_number)
        self.depth_scale = self._sensor_depth_scale(device)
        return self

    def _on_status(self, status: Any) -> None:
        # Called on librealsense's thread. A playback reads "stopped" before it starts too, so
        # only a stop after playing ends it.
        if status == self.rs.playback_status.playing:
            self._played = True
        elif status == self.rs.playback_status.stopped and self._played:
            self._ended.set()

    def _select_live_device(self, config: Any) -> None:
        rs = self.rs
        devices = list(rs.context().query_devices())
        serials = [_info(rs, d, rs.camera_info.serial_number) for d in devices]
        if not devices:
            raise RealSenseError("no RealSense camera connected (check the USB cable and that "
                                 "no other process holds the camera)")
        if self.serial is not None:
            if self.serial not in serials:
                raise RealSenseError(f"no RealSense camera with serial {self.serial}; "
                                     f"connected: {', '.join(serials)}")
            config.enable_device(self.serial)

    def _start_error(self, error: RuntimeError) -> str:
        where = str(self.playback) if self.playback is not None else "camera"
        text = str(error)
        if self.playback is not None and "Reason:" in text:
            return f"{where}: cannot read the recording: {text.split('Reason:', 1)[1].strip()}"
        streams = "depth and colour" if self.align_to_color else "depth"
        return f"{where}: cannot stream {streams}: {text}"

    def _sensor_depth_scale(self, device: Any) -> float:
        rs = self.rs
        try:
            return _float32_value(device.first_depth_sensor().get_depth_scale())
        except RuntimeError:
            pass
        for sensor in device.query_sensors():
            if sensor.supports(rs.option.depth_units):
                return _float32_value(sensor.get_option(rs.option.depth_units))
        return 0.0  # the frames' own units are used then

    def stop(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
            self._pipeline = None
        self._playback_device = None

    def __enter__(self) -> RealSenseSource:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # --- frames ------------------------------------------------------------------------------

    def _filters(self) -> list[Any]:
        rs = self.rs
        chain: list[Any] = []
        if self.decimation >= 2:
            decimate = rs.decimation_filter()
            decimate.set_option(rs.option.filter_magnitude, self.decimation)
            chain.append(decimate)
        if self.spatial or self.temporal:
            chain.append(rs.disparity_transform(True))
            if self.spatial:
                chain.append(rs.spatial_filter())
            if self.temporal:
                chain.append(rs.temporal_filter())
            chain.append(rs.disparity_transform(False))
        return chain

    def _next_frameset(self) -> Any | None:
        """The next frameset, or ``None`` at the end of a recording."""
        if self._playback_device is None:
            ok, frames = self._pipeline.try_wait_for_frames(self.timeout_ms)
            if not ok:
                raise RealSenseError(f"no frame from the camera within {self.timeout_ms} ms")
            return frames
        deadline = time.monotonic() + self.timeout_ms / 1000.0
        while True:
            ok, frames = self._pipeline.try_wait_for_frames(50)
            if ok:
                return frames
            if self._ended.is_set():
                # The last frames may still be on their way through the pipeline.
                ok, frames = self._pipeline.try_wait_for_frames(_END_GRACE_MS)
                return frames if ok else None
            if time.monotonic() > deadline:
                raise RealSenseError(f"{self.playback}: no frame within {self.timeout_ms} ms "
                                     "and the playback did not end")

    def frames(self) -> Iterator[DepthCapture]:
        """Depth frames until the recording ends (a live camera never ends)."""
        if self._pipeline is None:
            raise RuntimeError("RealSenseSource not started (use it as a context manager)")
        rs = self.rs
        chain = self._filters()
        align = rs.align(rs.stream.color) if self.align_to_color else None
        index = 0
        while True:
            frames = self._next_frameset()
            if frames is None:
                return
            for block in chain:
                frames = block.process(frames).as_frameset()
            if align is not None:
                frames = align.process(frames)
            depth = frames.get_depth_frame()
            if not depth:
                continue
            color = None
            if align is not None:
                color_frame = frames.get_color_frame()
                if color_frame:
                    color = np.asanyarray(color_frame.get_data()).copy()
            k = depth.profile.as_video_stream_profile().get_intrinsics()
            scale = self.depth_scale or _float32_value(depth.get_units())
            yield DepthCapture(
                index=index,
                frame_number=int(depth.get_frame_number()),
                timestamp_ms=float(depth.get_timestamp()),
                depth=np.asanyarray(depth.get_data()).astype(np.uint16, copy=True),
                intrinsics=(float(k.fx), float(k.fy), float(k.ppx), float(k.ppy)),
                depth_scale=scale,
                color=color,
            )
            index += 1


def _float32_value(value: float) -> float:
    """A float32 option (depth units) as the decimal it was set to: 0.001, not 0.0010000000475."""
    return float(f"{float(value):.7g}")


def _info(rs: Any, device: Any, key: Any) -> str:
    return str(device.get_info(key)) if device.supports(key) else ""


# --- writing recordings --------------------------------------------------------------------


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
    sensors = [(depth_sensor, depth_profile, 2, images)]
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


# --- planning ------------------------------------------------------------------------------


def plan_stream(
    source: RealSenseSource,
    client: Client,
    *,
    frames: int | None = None,
    every: int = 1,
    **plan_kwargs: Any,
) -> Iterator[tuple[DepthCapture, PlanResult | GraspdError]]:
    """PlanGrasps for every ``every``-th frame of a started ``source`` (the first included),
    until ``frames`` frames were planned or the source ends. ``plan_kwargs`` go to
    :meth:`graspd.Client.plan_grasps` (``world_from_camera``, ``workspace``, ``max_grasps``,
    …). A frame the server refuses yields its :class:`GraspdError`; an unreachable server
    (``UNAVAILABLE``) raises it."""
    if every < 1:
        raise ValueError(f"every: expected >= 1, got {every}")
    if frames is not None and frames < 1:
        return
    planned = 0
    for capture in source.frames():
        if capture.index % every:
            continue
        planned += 1
        try:
            result: PlanResult | GraspdError = client.plan_grasps(
                depth=capture.depth, intrinsics=capture.intrinsics,
                depth_scale=capture.depth_scale, **plan_kwargs)
        except GraspdError as error:
            if error.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.UNIMPLEMENTED):
                raise
            result = error
        yield capture, result
        if frames is not None and planned >= frames:
            return


# --- rerun ---------------------------------------------------------------------------------


def gripper_strips(
    pose: npt.ArrayLike,
    width: float,
    depth: float,
    *,
    finger_length: float = 0.045,
    stem: float = 0.04,
) -> list[npt.NDArray[np.float64]]:
    """A parallel-jaw gripper as 3D line strips for a grasp ``pose`` (4×4; x = approach,
    y = closing axis, origin between the contacts): the two fingers and the palm as one U whose
    tips sit ``depth`` past the contacts, and a stem back along the approach."""
    m = np.asarray(pose, dtype=np.float64)
    half = max(width, 0.005) / 2.0
    tip = max(depth, 0.0)
    base = tip - finger_length
    local_u = np.array([[tip, -half, 0.0], [base, -half, 0.0], [base, half, 0.0],
                        [tip, half, 0.0]])
    local_stem = np.array([[base, 0.0, 0.0], [base - stem, 0.0, 0.0]])
    return [local @ m[:3, :3].T + m[:3, 3] for local in (local_u, local_stem)]


def _rank_colors(n: int) -> npt.NDArray[np.uint8]:
    """Green (best) to red (worst) over ``n`` grasps."""
    t = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)
    return np.stack([255 * t, 220 * (1 - t) + 35 * t, 40 + 0 * t], axis=1).astype(np.uint8)


class RerunLogger:
    """Logs frames and grasps to rerun: ``spec`` is ``save:FILE.rrd``, ``spawn`` (a local
    viewer) or ``connect[:URL]`` (a running viewer, default its gRPC address).

    Entities: ``world/camera`` (pose and pinhole), ``world/camera/depth`` (depth image),
    ``world/camera/points`` (the cloud), ``world/grasps`` (one gripper per grasp, coloured by
    rank, best green); on the timeline ``frame`` (the source's frame index)."""

    def __init__(self, spec: str, *, application_id: str = "graspd-realsense",
                 point_stride: int = 2) -> None:
        import rerun as rr

        self.rr = rr
        self.point_stride = point_stride
        self.recording = rr.RecordingStream(application_id)
        kind, _, target = spec.partition(":")
        if kind == "save" and target:
            self.recording.save(target)
        elif kind == "spawn" and not target:
            self.recording.spawn()
        elif kind == "connect":
            if target:
                url = target if "://" in target else f"rerun+http://{target}/proxy"
                self.recording.connect_grpc(url)
            else:
                self.recording.connect_grpc()
        else:
            raise ValueError(f"--rerun: expected save:FILE.rrd, spawn or connect[:URL], "
                             f"got {spec!r}")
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
        grasps = result.grasps if result is not None else []
        strips: list[npt.NDArray[np.float64]] = []
        colors: list[npt.NDArray[np.uint8]] = []
        labels: list[str] = []
        for i, (grasp, color) in enumerate(zip(grasps, _rank_colors(len(grasps)), strict=True)):
            for strip in gripper_strips(grasp.pose_in_world, grasp.width, grasp.depth):
                strips.append(strip)
                colors.append(color)
                labels.append(f"#{i + 1} {grasp.rank:.3f}")
        if strips:
            rec.log("world/grasps", rr.LineStrips3D(strips, colors=colors, labels=labels,
                                                    radii=0.001))
        else:
            rec.log("world/grasps", rr.Clear(recursive=False))

    def close(self) -> None:
        self.recording.flush()
        self.recording.disconnect()


# --- command line --------------------------------------------------------------------------


def _grasp_row(i: int, grasp: Any) -> str:
    p = grasp.pose_in_world[:3, 3]
    a = grasp.pose_in_world[:3, 0]
    return (f"  {i:>3}  {grasp.rank:7.4f}  {grasp.width * 1000:6.1f}  "
            f"[{p[0]:+.3f} {p[1]:+.3f} {p[2]:+.3f}]  [{a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f}]")


def _grasp_json(i: int, grasp: Any) -> dict[str, Any]:
    return {"index": i, "rank": grasp.rank, "width": grasp.width,
            "position": grasp.pose_in_world[:3, 3].tolist(),
            "approach": grasp.pose_in_world[:3, 0].tolist(), "object_id": grasp.object_id}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspd-realsense",
        description="Plan grasps on depth frames from a RealSense camera or recording.")
    parser.add_argument("--address", default=DEFAULT_ADDRESS, help="graspd server host:port")
    source = parser.add_argument_group("source")
    where = source.add_mutually_exclusive_group()
    where.add_argument("--playback", type=Path, metavar="FILE",
                       help="play a recording (.bag or .db3) instead of a live camera")
    where.add_argument("--serial", help="serial number of the camera (default: the first)")
    source.add_argument("--width", type=int, default=640, help="live depth width (640)")
    source.add_argument("--height", type=int, default=480, help="live depth height (480)")
    source.add_argument("--fps", type=int, default=30, help="live frame rate (30)")
    source.add_argument("--align-to-color", action="store_true",
                        help="align depth to the colour stream")
    source.add_argument("--decimation", type=int, default=0, metavar="N",
                        help="decimation filter magnitude 2..8 (off by default)")
    source.add_argument("--spatial", action="store_true", help="spatial (edge-preserving) filter")
    source.add_argument("--temporal", action="store_true", help="temporal filter")
    source.add_argument("--real-time", action="store_true",
                        help="play a recording at its recorded speed (may skip frames)")
    source.add_argument("--timeout-ms", type=int, default=5000,
                        help="longest wait for a frame (5000)")
    run = parser.add_argument_group("planning")
    run.add_argument("--frames", type=int, default=None, metavar="N",
                     help="stop after planning N frames (default: until the recording ends)")
    run.add_argument("--every", type=int, default=1, metavar="K",
                     help="plan every K-th frame (1)")
    run.add_argument("--camera-pose", type=Path, metavar="FILE.npy",
                     help="4x4 world_from_camera (camera optical frame) as a .npy")
    run.add_argument("--workspace", type=float, nargs=6,
                     metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                     help="workspace box in the world frame, metres")
    run.add_argument("--max-grasps", type=int, default=10, help="grasps asked for (10)")
    run.add_argument("--top", type=int, default=5, help="grasps printed per frame (5)")
    run.add_argument("--gripper", default="franka_hand", help="gripper name (franka_hand)")
    run.add_argument("--ranking", default="auto",
                     choices=["auto", "analytic", "learned", "random"])
    run.add_argument("--seed", type=int, default=0, help="sampling seed (0)")
    run.add_argument("--rpc-timeout", type=float, default=30.0,
                     help="deadline of each PlanGrasps call, seconds (30)")
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="one JSON object per planned frame")
    out.add_argument("--rerun", metavar="SPEC",
                     help="log to rerun: save:FILE.rrd, spawn, or connect[:URL]")
    return parser


def _load_pose(path: Path) -> npt.NDArray[np.float64]:
    if not path.exists():
        raise RealSenseError(f"{path}: no such camera pose file")
    pose = np.load(path).astype(np.float64)
    if pose.shape != (4, 4):
        raise RealSenseError(f"{path}: expected a 4x4 matrix, got shape {pose.shape}")
    if not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(
            pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-4):
        raise RealSenseError(f"{path}: not a rigid transform")
    return pose


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``graspd-realsense``; returns the exit status (0: at least one frame
    planned, 1: an error or no frame planned)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error("--every: expected >= 1")
    if args.frames is not None and args.frames < 1:
        parser.error("--frames: expected >= 1")
    write = sys.stdout.write
    logger: RerunLogger | None = None
    planned = failed = 0
    try:
        pose = _load_pose(args.camera_pose) if args.camera_pose else None
        plan_kwargs: dict[str, Any] = {
            "max_grasps": args.max_grasps, "gripper": args.gripper, "ranking": args.ranking,
            "seed": args.seed, "timeout": args.rpc_timeout}
        if pose is not None:
            plan_kwargs["world_from_camera"] = pose
        if args.workspace:
            plan_kwargs["workspace"] = np.reshape(args.workspace, (2, 3))
        if args.rerun:
            logger = RerunLogger(args.rerun)
        source = RealSenseSource(
            playback=args.playback, serial=args.serial, width=args.width, height=args.height,
            fps=args.fps, align_to_color=args.align_to_color, decimation=args.decimation,
            spatial=args.spatial, temporal=args.temporal, real_time=args.real_time,
            timeout_ms=args.timeout_ms)
        with source, Client(args.address, timeout=args.rpc_timeout) as client:
            if not args.json:
                origin = str(args.playback) if args.playback else "camera"
                write(f"{origin}: {source.device_name or 'RealSense'} "
                      f"{source.device_serial}, depth scale {source.depth_scale:.6g} m\n")
            for capture, result in plan_stream(source, client, frames=args.frames,
                                               every=args.every, **plan_kwargs):
                planned += 1
                ok = isinstance(result, PlanResult)
                if not ok:
                    failed += 1
                if logger is not None:
                    logger.log(capture, result if ok else None, pose)
                if args.json:
                    record: dict[str, Any] = {
                        "frame": capture.index, "frame_number": capture.frame_number,
                        "timestamp_ms": capture.timestamp_ms,
                        "size": [capture.width, capture.height],
                        "intrinsics": list(capture.intrinsics),
                        "depth_scale": capture.depth_scale}
                    if ok:
                        record["grasps"] = [_grasp_json(i + 1, g)
                                            for i, g in enumerate(result.grasps[:args.top])]
                        record["num_grasps"] = len(result.grasps)
                        record["total_ms"] = sum(result.timings_ms.values())
                    else:
                        record["error"] = str(result)
                    write(json.dumps(record) + "\n")
                    continue
                head = (f"frame {capture.index} (#{capture.frame_number}, "
                        f"{capture.width}x{capture.height})")
                if not ok:
                    write(f"{head}: {result}\n")
                    continue
                write(f"{head}: {len(result.grasps)} grasps\n")
                if result.grasps:
                    write("    #     rank  width/mm  position/m                approach\n")
                for i, grasp in enumerate(result.grasps[:args.top]):
                    write(_grasp_row(i + 1, grasp) + "\n")
    except (RealSenseError, GraspdError, ValueError) as error:
        sys.stderr.write(f"graspd-realsense: error: {error}\n")
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        if logger is not None:
            logger.close()
    if planned == 0:
        sys.stderr.write("graspd-realsense: error: no frame was planned\n")
        return 1
    return 0 if planned > failed else 1


if __name__ == "__main__":
    sys.exit(main())
