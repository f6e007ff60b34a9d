"""A simulated Intel RealSense D435 depth camera over PyBullet's TinyRenderer.

Camera optical frame (as for a real RealSense): z forward, x right, y down; pixel (u, v) has
its centre at column u, row v, and a point (x, y, z) in the camera frame projects to
u = fx·x/z + cx, v = fy·y/z + cy (the textbook pinhole).

TinyRenderer samples each pixel at integer window coordinates rather than at pixel centres, which
puts the image half a pixel off the OpenGL projection it is given. :func:`projection_matrix`
builds the OpenGL matrix from the intrinsics with that offset taken out, so rendered depth agrees
with ``rayTest`` along the textbook rays (checked in the tests).

The depth model of the D435 (PROTOCOLS §2, :class:`D435Options`): σ(z) = 0.001·z² m Gaussian
noise, 1 mm quantisation (the uint16 millimetre stream), no depth outside 0.1–3 m, and no depth
where the second imager, 50 mm along the camera's +x axis, cannot see the point (the stereo
shadow beside near edges, and the band at the left of the image the second imager does not see).

On top of it, for the field's clutter-removal runs (PROTOCOLS §2), an optional per-frame
**depth-scale factor** (``D435Options.depth_scale_sigma``, off by default): every depth of a frame
is multiplied by one factor s ~ N(1, σ²) drawn from the frame's seed
(:func:`depth_scale_factor`), as a real camera's depth calibration bias shifts the whole cloud
(σ = 3 % moves it by ~2 cm at 0.6 m). The factor has its own stream of the seed, so turning it
on leaves the per-pixel noise draws as they were.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypedDict

import numpy as np
import numpy.typing as npt
import pybullet as p

from graspd.sim._geometry import transform_points

__all__ = [
    "D435",
    "FIELD_DEPTH_SCALE_SIGMA",
    "D435Options",
    "DepthFrame",
    "Intrinsics",
    "PlanInput",
    "SimulatedD435",
    "depth_from_buffer",
    "depth_scale_factor",
    "look_at",
    "projection_matrix",
    "render_depth",
    "sample_camera_pose",
]

FloatArray = npt.NDArray[np.float64]

_GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenGL eye frame (x right, y up, looking along −z) from the optical frame (z fwd, y down)."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image (pixels), pixel centres at integer coordinates."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> FloatArray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


D435 = Intrinsics(width=640, height=480, fx=385.0, fy=385.0, cx=320.0, cy=240.0)
"""The D435's 640×480 depth stream, as PROTOCOLS §2 states it."""


@dataclass(frozen=True)
class D435Options:
    """Depth model of the simulated D435; every field can be turned off or changed."""

    noise_coefficient: float = 0.001
    """σ(z) = noise_coefficient · z² (m); 0 for noiseless depth."""
    depth_unit: float = 0.001
    """Quantisation step of the uint16 stream (m)."""
    min_range: float = 0.1
    max_range: float = 3.0
    baseline: float = 0.05
    """Offset of the second imager along the camera's +x axis (m); 0 disables stereo shadow."""
    shadow_tolerance: float = 0.002
    """Slack (m, plus 0.5 % of depth) before a point counts as hidden from the second imager."""
    near: float = 0.05
    far: float = 5.0
    """Clipping planes of the renderer (m)."""
    depth_scale_sigma: float = 0.0
    """σ of the per-frame multiplicative depth-scale factor (mean 1); 0 turns it off. The
    field's protocol uses :data:`FIELD_DEPTH_SCALE_SIGMA` (3 %)."""


FIELD_DEPTH_SCALE_SIGMA = 0.03
"""σ of the depth-scale factor in the field's clutter-removal runs (PROTOCOLS §2)."""
_SCALE_STREAM = 0x5CA1E
"""Second word of the depth-scale factor's seed (keeps it apart from the per-pixel noise)."""


def depth_scale_factor(seed: int, sigma: float) -> float:
    """The depth-scale factor of the frame drawn with ``seed``: 1 + σ·N(0, 1) (exactly 1 for
    σ = 0), from a stream of its own (the per-pixel noise of the same seed is independent)."""
    if sigma < 0.0:
        raise ValueError(f"depth_scale_sigma: expected >= 0, got {sigma}")
    if sigma == 0.0:
        return 1.0
    return float(1.0 + sigma * np.random.default_rng([seed, _SCALE_STREAM]).normal())



class PlanInput(TypedDict):
    """A depth frame as :meth:`graspd.Client.plan_grasps` takes it:
    ``client.plan_grasps(**frame.plan_input(), workspace=..., ...)``."""

    depth: npt.NDArray[np.uint16]
    intrinsics: tuple[float, float, float, float]
    depth_scale: float
    world_from_camera: FloatArray


@dataclass
class DepthFrame:
    """One simulated depth frame.

    ``depth_mm`` is the uint16 millimetre stream (0 = no depth); ``world_from_camera`` the 4×4
    pose of the camera optical frame (z forward, x right, y down) in the world.
    ``segmentation`` holds PyBullet body ids per pixel (−1 where nothing was hit), before the
    invalid-pixel rules.
    """

    depth_mm: npt.NDArray[np.uint16]
    intrinsics: Intrinsics
    world_from_camera: FloatArray
    rgb: npt.NDArray[np.uint8] | None = None
    segmentation: npt.NDArray[np.int32] | None = field(default=None, repr=False)
    depth_unit: float = 0.001
    depth_scale: float = 1.0
    """The depth-scale factor the frame's depths were multiplied by (1 when off)."""

    @property
    def depth_m(self) -> npt.NDArray[np.float32]:
        """Depth in metres (float32, 0 where invalid)."""
        return (self.depth_mm.astype(np.float32) * np.float32(self.depth_unit)).astype(np.float32)

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Mask of pixels that carry depth."""
        return self.depth_mm > 0

    def plan_input(self) -> PlanInput:
        """The frame as PlanGrasps input: the depth stream, its intrinsics and unit, and the
        camera's pose."""
        k = self.intrinsics
        return {"depth": self.depth_mm, "intrinsics": (k.fx, k.fy, k.cx, k.cy),
                "depth_scale": self.depth_unit, "world_from_camera": self.world_from_camera}

    def deproject(self) -> npt.NDArray[np.float32]:
        """Points (N×3 float32, camera optical frame) of the valid pixels, in row-major order."""
        k = self.intrinsics
        v, u = np.nonzero(self.valid)
        z = self.depth_m[v, u].astype(np.float64)
        x = (u - k.cx) / k.fx * z
        y = (v - k.cy) / k.fy * z
        return np.stack([x, y, z], axis=1).astype(np.float32)

    def points_in_world(self) -> npt.NDArray[np.float32]:
        """The deprojected points in the world frame (N×3 float32)."""
        return transform_points(self.world_from_camera, self.deproject()).astype(np.float32)


def look_at(eye: npt.ArrayLike, target: npt.ArrayLike,
            up: npt.ArrayLike = (0.0, 0.0, 1.0)) -> FloatArray:
    """``world_from_camera`` of an optical frame at ``eye`` looking at ``target``.

    The image's "up" (−y) leans towards ``up``.
    """
    eye_w = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye_w
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, :3] = np.stack([x, y, z], axis=1)
    m[:3, 3] = eye_w
    return m


def sample_camera_pose(rng: np.random.Generator, *, target: npt.ArrayLike = (0.0, 0.0, 0.0),
                       distance: tuple[float, float] = (0.5, 0.7),
                       elevation: tuple[float, float] = (np.radians(40), np.radians(70)),
                       ) -> FloatArray:
    """A random ``world_from_camera`` looking at ``target``: distance (m) and elevation above
    the table (rad) uniform in their ranges, azimuth uniform in [0, 2π)."""
    d = rng.uniform(*distance)
    el = rng.uniform(*elevation)
    az = rng.uniform(0.0, 2.0 * np.pi)
    offset = d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    target_w = np.asarray(target, dtype=np.float64)
    return look_at(target_w + offset, target_w)


def projection_matrix(k: Intrinsics, *, near: float, far: float) -> FloatArray:
    """OpenGL projection (4×4, row-major) of the intrinsics, for TinyRenderer.

    Rows of the rendered image run top to bottom. TinyRenderer samples pixel (i, j) at window
    coordinates (i, j) instead of (i + ½, j + ½); this matrix maps the textbook pixel centre
    u = fx·x/z + cx to window x = u and v to window y = H − 1 − v, so that sample lands on it.
    """
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * k.fx / k.width
    m[0, 2] = 1.0 - 2.0 * k.cx / k.width
    m[1, 1] = 2.0 * k.fy / k.height
    m[1, 2] = 2.0 * (k.cy + 1.0) / k.height - 1.0
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def depth_from_buffer(buffer: npt.ArrayLike, *, near: float, far: float) -> FloatArray:
    """Metric z-depth (along the optical axis) of an OpenGL depth buffer in [0, 1]."""
    d = np.asarray(buffer, dtype=np.float64)
    return far * near / (far - (far - near) * d)


def render_depth(client_id: int, world_from_camera: npt.ArrayLike, k: Intrinsics, *,
                 near: float = 0.05, far: float = 5.0, rgb: bool = False,
                 ) -> tuple[FloatArray, npt.NDArray[np.int32], npt.NDArray[np.uint8] | None]:
    """Ideal z-depth (m, ``inf`` where nothing was hit), segmentation and optional RGB."""
    camera_from_world = np.linalg.inv(np.asarray(world_from_camera, dtype=np.float64))
    view = _GL_FROM_OPTICAL @ camera_from_world
    proj = projection_matrix(k, near=near, far=far)
    _, _, colour, buffer, seg = p.getCameraImage(
        k.width, k.height,
        viewMatrix=view.T.reshape(-1).tolist(),
        projectionMatrix=proj.T.reshape(-1).tolist(),
        renderer=p.ER_TINY_RENDERER, physicsClientId=client_id)
    buf = np.asarray(buffer, dtype=np.float64).reshape(k.height, k.width)
    depth = depth_from_buffer(buf, near=near, far=far)
    segmentation = np.asarray(seg, dtype=np.int32).reshape(k.height, k.width)
    depth[(buf >= 1.0) | (segmentation < 0)] = np.inf
    image = None
    if rgb:
        image = np.asarray(colour, dtype=np.uint8).reshape(k.height, k.width, 4)[..., :3].copy()
    return depth, segmentation, image


class SimulatedD435:
    """A D435 in a PyBullet client: renders :class:`DepthFrame` s with the D435's depth model.

    >>> from graspd.sim.scene import Scene
    >>> with Scene() as scene:
    ...     camera = SimulatedD435(scene.client_id)
    ...     frame = camera.capture(sample_camera_pose(np.random.default_rng(0)), seed=0)
    ...     frame.depth_mm.shape, frame.depth_mm.dtype.name
    ((480, 640), 'uint16')
    """

    def __init__(self, client_id: int, *, intrinsics: Intrinsics = D435,
                 options: D435Options | None = None) -> None:
        self.client_id = client_id
        self.intrinsics = intrinsics
        self.options = options if options is not None else D435Options()

    def ideal_depth(self, world_from_camera: npt.ArrayLike) -> FloatArray:
        """Noiseless z-depth (m, ``inf`` where nothing was hit) without invalid-pixel rules."""
        o = self.options
        depth, _, _ = render_depth(self.client_id, world_from_camera, self.intrinsics,
                                   near=o.near, far=o.far)
        return depth

    def capture(self, world_from_camera: npt.ArrayLike, *, seed: int = 0, rgb: bool = False,
                noise: bool = True, invalid: bool = True) -> DepthFrame:
        """Render one frame from ``world_from_camera`` (noise drawn from ``seed``).

        With ``noise``: the per-pixel noise and, if ``depth_scale_sigma`` > 0, the frame's
        depth-scale factor (applied to the true depth before the per-pixel noise; the valid
        range is judged on the true depth, as the sensor sees it)."""
        o = self.options
        k = self.intrinsics
        pose = np.asarray(world_from_camera, dtype=np.float64)
        depth, seg, image = render_depth(self.client_id, pose, k, near=o.near, far=o.far,
                                         rgb=rgb)
        missing = ~np.isfinite(depth)
        if invalid:
            missing |= (depth < o.min_range) | (depth > o.max_range)
            if o.baseline > 0.0:
                missing |= self._hidden_from_second_imager(pose, depth)
        z = np.where(missing, 0.0, depth)
        scale = depth_scale_factor(seed, o.depth_scale_sigma) if noise else 1.0
        if scale != 1.0:
            z = z * scale
        if noise and o.noise_coefficient > 0.0:
            rng = np.random.default_rng(seed)
            z = z + rng.normal(size=z.shape) * (o.noise_coefficient * z * z)
        mm = np.rint(z / o.depth_unit)
        mm[missing | (mm < 1)] = 0
        depth_mm = np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)
        return DepthFrame(depth_mm=depth_mm, intrinsics=k, world_from_camera=pose, rgb=image,
                          segmentation=seg, depth_unit=o.depth_unit, depth_scale=scale)

    def _hidden_from_second_imager(self, world_from_camera: FloatArray,
                                   depth: FloatArray) -> npt.NDArray[np.bool_]:
        """Pixels whose surface point the second imager (``baseline`` along +x) cannot see."""
        o = self.options
        k = self.intrinsics
        camera_from_second = np.eye(4)
        camera_from_second[0, 3] = o.baseline
        second_depth = self.ideal_depth(world_from_camera @ camera_from_second)
        v, u = np.nonzero(np.isfinite(depth))
        z = depth[v, u]
        x = (u - k.cx) / k.fx * z - o.baseline
        y = (v - k.cy) / k.fy * z
        u2 = np.rint(k.fx * x / z + k.cx).astype(np.int64)
        v2 = np.rint(k.fy * y / z + k.cy).astype(np.int64)
        hidden = np.ones(len(z), dtype=bool)
        inside = (u2 >= 0) & (u2 < k.width) & (v2 >= 0) & (v2 < k.height)
        seen = second_depth[v2[inside], u2[inside]]
        hidden[inside] = seen < z[inside] - (o.shadow_tolerance + 0.005 * z[inside])
        mask = np.zeros(depth.shape, dtype=bool)
        mask[v, u] = hidden
        return mask
