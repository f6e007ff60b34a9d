"""Depth frames from a RealSense camera or recording: :class:`RealSenseSource` yields
:class:`DepthCapture` frames (uint16 depth, the stream's intrinsics, the sensor's depth scale).

A live camera streams through pyrealsense2 (the first one connected, or ``serial``); a recording
(``playback``) is a ROS1 ``.bag`` or the rosbag2 ``.db3`` that pyrealsense2 2.59 writes, played
once with every frame delivered (``real_time`` plays at the recorded speed instead, dropping
frames the consumer cannot keep up with). Optionally depth is aligned to the colour stream and
passed through the decimation, spatial and temporal filters.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.cloud_io import _preload_libusb

__all__ = ["DepthCapture", "RealSenseError", "RealSenseSource", "import_pyrealsense2"]

_SQLITE_MAGIC = b"SQLite format 3\x00"
_ROSBAG_MAGIC = b"#ROSBAG"
_END_GRACE_MS = 200


class RealSenseError(RuntimeError):
    """No camera, an unreadable recording, a missing stream, or frames that stopped coming."""


def import_pyrealsense2() -> ModuleType:
    """``import pyrealsense2``, loading a bundled libusb first if the system lacks one."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as error:
        if "libusb" not in str(error) or not _preload_libusb():
            raise
        return importlib.import_module("pyrealsense2")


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
