"""``graspd/Pick-v0``: pick an object off a table with a free-floating Franka Hand, conditioned
on a planned grasp.

An episode is a scene of the protocol's objects (:mod:`graspd.sim`): a target dropped at the
centre and 0-3 distractors around it. The episode starts as a robot cell starts one: a simulated
D435 frame from a random viewpoint goes to a grasp source (:class:`ServerPlanner`, one
PlanGrasps call; or :class:`OraclePlanner`, a top-down grasp from the true geometry) and the
hand is put 10 cm back along the approach of the first grasp, opened to its checked opening.
From there the policy drives the hand, 20 times a second, until an object is held 10 cm above
the table for 0.5 s (success), a lifted object falls back below 3 cm, out of the hand (failure),
or :attr:`PickConfig.max_steps`.

Observation (float32, everything in the **current hand frame**: z along the fingers, y the
closing axis; the policy knows its own pose and gripper, and the plan, never the object):

====  ========================================================================================
idx   meaning
====  ========================================================================================
0-2   planned TCP position − TCP position, / 0.1 m
3-8   first two columns of the planned TCP's rotation
9     planned width at the contacts, / 0.08 m
10    planned opening (the one the planner checked), / 0.08 m
11    finger opening now, / 0.08 m
12-13 left / right finger in contact with anything (0 or 1)
14-16 gravity direction
17    TCP height above the table, / 0.1 m
18-20 TCP linear velocity, / 0.5 m/s
21    gripper command of the last step (−1 … 1)
22    control steps since the gripper was told to close, / 20 (clipped to 1; 0 while open)
23    fraction of the episode elapsed
24    times the gripper has been told to close this episode, / 3 (clipped to 1)
====  ========================================================================================

The ``truth`` observation (the privileged baseline) appends the target object's state, which no
cell has: 25-27 its centre − TCP / 0.1 m, 28 its lowest point above the table / 0.1 m, 29-31 its
linear velocity / 0.5 m/s (hand frame). See :data:`OBSERVATION_LAYOUTS`.

Action (float32, 5 values in [−1, 1]): ``Δx, Δy, Δz`` of the hand target in the hand frame ×
1 cm, ``Δθ`` about the approach (hand z) × 0.1 rad, gripper: below 0 closes with the grip force,
``g ≥ 0`` drives the opening to ``g`` × 8 cm.

Reward: ``−0.01`` a step; ``5 ×`` the progress of the TCP toward the planned TCP while the
gripper is open; ``10 ×`` the progress of a held object's lowest point toward 12 cm; ``−1`` a
step the hand touches the table; ``+10`` on success; ``−3`` when a lifted object drops. (The
reward reads the simulator; the observation does not.)

Randomisation from the episode's seed (:meth:`PickEnv.reset`): the objects and their order,
scale ×0.85-1.15, mass ×0.5-2, friction 0.6-1.2; the camera viewpoint. With ``noise``: the
field's depth-scale factor (σ 3 %) on the frame, the planned grasp's pose (σ 4 mm per axis,
σ 3° about a random axis) and width (σ 3 mm), the start pose (±1 cm), and the action timing:
10-14 physics steps a control step, and one step in five executes the previous action
(latency).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import pybullet as p
from gymnasium import spaces
from gymnasium.utils import seeding

from graspd.sim.camera import D435Options, DepthFrame, SimulatedD435, sample_camera_pose
from graspd.sim.hand import (
    FINGER_JOINTS,
    HAND_TCP_Z,
    MAX_WIDTH,
    FrankaHand,
    world_from_hand_of_tcp,
)
from graspd.sim.objects import ObjectSpec, PrimitiveKind, hard_set, object_specs
from graspd.sim.scene import TABLE_TOP_Z, Scene, make_scene

__all__ = [
    "ACTION_DIM",
    "ENV_ID",
    "ENV_VERSION",
    "OBSERVATION_LAYOUTS",
    "Observation",
    "OraclePlanner",
    "PickConfig",
    "PickEnv",
    "PlannedGrasp",
    "Planner",
    "ServerPlanner",
    "episode_seed_of",
    "object_set",
    "obs_dim",
    "scripted_pick_action",
    "setup_episode",
]

FloatArray = npt.NDArray[np.float64]

ENV_ID = "graspd/Pick-v0"
ENV_VERSION = 0
PHYSICS_HZ = 240
CONTROL_HZ = 20
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ
ACTION_DIM = 5
STEP_M = 0.01
STEP_RAD = 0.1
PREGRASP_M = 0.10
SUCCESS_HEIGHT = 0.10
TARGET_HEIGHT = 0.12
HOLD_STEPS = round(0.5 * CONTROL_HZ)
DROP_AFTER = 0.03
#: Where the hand target may go (world, m): the table's middle, up to 40 cm above it.
WORKSPACE_LO = np.array([-0.3, -0.3, TABLE_TOP_Z])
WORKSPACE_HI = np.array([0.3, 0.3, TABLE_TOP_Z + 0.4])
_HAND_FROM_TCP = np.eye(4)
_HAND_FROM_TCP[2, 3] = HAND_TCP_Z
#: The region PlanGrasps is asked to plan in (as the grasp protocol does).
PLAN_WORKSPACE = ((-0.3, -0.3, -0.05), (0.3, 0.3, 0.4))
#: Procedural shapes of training: the hard set's boxes, cylinders and spheres of these seeds.
TRAIN_SHAPE_SEED = 101
EVAL_SHAPE_SEED = 907


class Observation(enum.StrEnum):
    """What the policy reads: the plan and proprioception, or that plus the object's truth."""

    PLANNED = "planned"
    TRUTH = "truth"


_PLANNED_LAYOUT = (
    ("planned_tcp_minus_tcp_in_hand", 3, "m / 0.1"),
    ("planned_rotation_in_hand_cols_xy", 6, "unit"),
    ("planned_width", 1, "m / 0.08"),
    ("planned_opening", 1, "m / 0.08"),
    ("finger_opening", 1, "m / 0.08"),
    ("finger_contact_left_right", 2, "0 or 1"),
    ("gravity_in_hand", 3, "unit"),
    ("tcp_height_above_table", 1, "m / 0.1"),
    ("tcp_velocity_in_hand", 3, "m/s / 0.5"),
    ("last_gripper_command", 1, "-1 .. 1"),
    ("steps_since_close", 1, "steps / 20, clipped to 1"),
    ("episode_fraction", 1, "0 .. 1"),
    ("closures_so_far", 1, "count / 3, clipped to 1"),
)
_TRUTH_EXTRA = (
    ("object_centre_minus_tcp_in_hand", 3, "m / 0.1"),
    ("object_lowest_point_above_table", 1, "m / 0.1"),
    ("object_velocity_in_hand", 3, "m/s / 0.5"),
)
#: Name, width and unit of each observation field, per observation variant.
OBSERVATION_LAYOUTS: dict[Observation, tuple[tuple[str, int, str], ...]] = {
    Observation.PLANNED: _PLANNED_LAYOUT,
    Observation.TRUTH: _PLANNED_LAYOUT + _TRUTH_EXTRA,
}


def obs_dim(observation: Observation | str) -> int:
    """Number of values of an observation variant."""
    return sum(width for _, width, _ in OBSERVATION_LAYOUTS[Observation(observation)])


def object_set(name: str) -> list[ObjectSpec]:
    """The objects of a named split.

    ``train``: ``random_urdfs`` 000-699 and the boxes, cylinders (standing and lying) and spheres
    of the hard set drawn from the training seed; ``eval-shapes``: those shapes from the
    evaluation seed; otherwise :func:`graspd.sim.objects.object_specs` (``700-999``, ``named``,
    ``0-99``, ...).
    """
    if name in ("train", "eval-shapes"):
        seed = TRAIN_SHAPE_SEED if name == "train" else EVAL_SHAPE_SEED
        kinds = (PrimitiveKind.BOX, PrimitiveKind.CYLINDER, PrimitiveKind.SPHERE)
        # Named by their seed: the hard set's names repeat from one seed to the next.
        shapes = [replace(s, name=s.name.replace("hard/", f"shapes-{seed}/"))
                  for s in hard_set(seed=seed, count=500)
                  if s.primitive is not None and s.primitive.kind in kinds]
        return (object_specs("0-699") if name == "train" else []) + shapes
    return object_specs(name)


@dataclass(frozen=True)
class PlannedGrasp:
    """What an episode is conditioned on: a TCP pose (z = approach, y = closing axis), the width
    at the contacts and the opening the planner checked the hand at (m)."""

    tcp_in_world: FloatArray
    width: float
    opening: float


class Planner(Protocol):
    """A grasp source: ranked grasps for a scene seen in ``frame`` (``None`` for a source that
    reads no frame, ``needs_frame`` false)."""

    needs_frame: bool

    def __call__(self, scene: Scene, frame: DepthFrame | None, seed: int
                 ) -> list[PlannedGrasp]: ...


class ServerPlanner:
    """Grasps from a graspd server's PlanGrasps on the frame (what a cell does)."""

    needs_frame = True

    def __init__(self, client: Any, *, ranking: str = "auto", num_samples: int = 0) -> None:
        self.client = client
        self.ranking = ranking
        self.num_samples = num_samples

    def __call__(self, scene: Scene, frame: DepthFrame | None, seed: int
                 ) -> list[PlannedGrasp]:
        if frame is None:
            raise ValueError("ServerPlanner: plans from a depth frame, got none")
        plan = self.client.plan_grasps(
            **frame.plan_input(), workspace=PLAN_WORKSPACE, ranking=self.ranking, max_grasps=5,
            seed=seed, num_samples=self.num_samples)
        return [PlannedGrasp(np.asarray(g.tcp_in_world, dtype=np.float64), float(g.width),
                             float(g.opening or MAX_WIDTH)) for g in plan.grasps]


class OraclePlanner:
    """A top-down grasp of the centre object from its true geometry (no camera): the TCP over
    the object's centroid, closing across the narrower horizontal axis of its points, the pads
    2 cm below its top (at least 1.5 cm above the table)."""

    needs_frame = False

    def __call__(self, scene: Scene, frame: DepthFrame | None, seed: int
                 ) -> list[PlannedGrasp]:
        target = _centre_object(scene)
        if target is None:
            return []
        pts = scene.points_in_world(target)
        xy = pts[:, :2] - pts[:, :2].mean(axis=0)
        _, vecs = np.linalg.eigh(xy.T @ xy)
        closing = np.array([vecs[0, 0], vecs[1, 0], 0.0])  # the narrower axis
        width = float(np.ptp(xy @ vecs[:, 0]))
        if width > MAX_WIDTH - 0.005:
            return []
        centre = pts.mean(axis=0)
        top = float(pts[:, 2].max())
        z = max(TABLE_TOP_Z + 0.015, top - 0.02)
        approach = np.array([0.0, 0.0, -1.0])
        tcp = np.eye(4)
        tcp[:3, 1] = closing
        tcp[:3, 2] = approach
        tcp[:3, 0] = np.cross(closing, approach)
        tcp[:3, 3] = [centre[0], centre[1], z]
        return [PlannedGrasp(tcp, width, min(MAX_WIDTH, width + 0.02))]


def _centre_object(scene: Scene) -> int | None:
    best, best_d = None, math.inf
    for body in scene.objects:
        d = float(np.linalg.norm(scene.world_from_object(body)[:2, 3]))
        if d < best_d:
            best, best_d = body, d
    return best


@dataclass(frozen=True)
class PickConfig:
    """An environment variant (the manifest of a policy records it)."""

    objects: str = "train"
    """The object split (:func:`object_set`): ``train``, ``700-999``, ``named``, ..."""
    distractors: tuple[int, int] = (0, 0)
    """Fewest and most distractors beside the target (0-3)."""
    observation: Observation = Observation.PLANNED
    noise: bool = False
    """Perception noise (depth scale, planned pose and width) and action-timing noise."""
    max_steps: int = 80
    randomise_dynamics: bool = True
    pose_sigma_m: float = 0.004
    angle_sigma_rad: float = math.radians(3.0)
    width_sigma_m: float = 0.003

    def __post_init__(self) -> None:
        lo, hi = self.distractors
        if not 0 <= lo <= hi <= 3:
            raise ValueError(f"distractors: expected 0 <= min <= max <= 3, got {self.distractors}")
        object.__setattr__(self, "observation", Observation(self.observation))
        if self.max_steps < 1:
            raise ValueError(f"max_steps: expected at least 1, got {self.max_steps}")

    def as_dict(self) -> dict[str, Any]:
        """The variant as plain values (for manifests and summaries)."""
        return {"objects": self.objects, "distractors": list(self.distractors),
                "observation": str(self.observation), "noise": self.noise,
                "max_steps": self.max_steps, "randomise_dynamics": self.randomise_dynamics}


@dataclass
class Episode:
    """A scene and the grasp the episode is conditioned on (the planner's, with noise applied)."""

    scene: Scene
    grasp: PlannedGrasp
    planned: PlannedGrasp
    """The planner's grasp before the perception noise."""
    target: int | None
    """The object nearest the planned TCP at the start (the truth observation's object)."""
    seed: int
    names: dict[int, str] = field(default_factory=dict)


def _rotation(axis: FloatArray, angle: float) -> FloatArray:
    axis = axis / max(float(np.linalg.norm(axis)), 1e-12)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    out: FloatArray = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
    return out


def _randomise(scene: Scene, rng: np.random.Generator) -> None:
    for body, obj in scene.objects.items():
        p.changeDynamics(body, -1, mass=obj.mass * float(rng.uniform(0.5, 2.0)),
                         lateralFriction=float(rng.uniform(0.6, 1.2)),
                         physicsClientId=scene.client_id)


def setup_episode(config: PickConfig, specs: Sequence[ObjectSpec], planner: Planner,
                  seed: int, *, tries: int = 20) -> Episode:
    """The scene and conditioning grasp of episode ``seed`` (the environment's reset and the
    open-loop baseline both start from it, so their scenes and plans are the same).

    A scene whose frames give no grasp within the hand's opening (three viewpoints) is replaced
    by the next one drawn from the seed; after ``tries`` scenes it raises ``RuntimeError``.
    """
    root = np.random.default_rng([seed, 0x9_1C])
    sigma = 0.03 if config.noise else 0.0
    for attempt in range(tries):
        rng = np.random.default_rng([seed, attempt])
        count = 1 + int(rng.integers(config.distractors[0], config.distractors[1] + 1))
        chosen = [specs[int(i)] for i in rng.choice(len(specs), size=count, replace=False)]
        if config.randomise_dynamics:
            chosen = [replace(s, global_scaling=s.global_scaling * float(rng.uniform(0.85, 1.15)))
                      if s.urdf is not None else s for s in chosen]
        scene = make_scene(chosen, seed=int(rng.integers(2**31)), count=count)
        try:
            if config.randomise_dynamics:
                _randomise(scene, rng)
            camera = SimulatedD435(scene.client_id, options=D435Options(depth_scale_sigma=sigma))
            grasps: list[PlannedGrasp] = []
            for _view in range(3 if planner.needs_frame else 1):
                pose = sample_camera_pose(rng)
                frame_seed = int(rng.integers(2**31))
                frame = camera.capture(pose, seed=frame_seed) if planner.needs_frame else None
                grasps = [g for g in planner(scene, frame, int(rng.integers(2**31)))
                          if g.width <= MAX_WIDTH]
                if grasps or not scene.objects:
                    break
            if grasps:
                planned = grasps[0]
                grasp = _perturb(planned, config, root) if config.noise else planned
                target = _nearest_object(scene, planned.tcp_in_world[:3, 3])
                names = {b: o.name for b, o in scene.objects.items()}
                return Episode(scene, grasp, planned, target, seed, names)
        except BaseException:
            scene.close()
            raise
        scene.close()
    raise RuntimeError(f"episode {seed}: no grasp planned in {tries} scenes")


def episode_seed_of(seed: int) -> int:
    """The episode (scene, view, plan) that ``PickEnv.reset(seed=seed)`` sets up."""
    rng, _ = seeding.np_random(seed)
    return int(rng.integers(2**31))


def _perturb(g: PlannedGrasp, config: PickConfig, rng: np.random.Generator) -> PlannedGrasp:
    tcp = g.tcp_in_world.copy()
    tcp[:3, 3] += rng.normal(0.0, config.pose_sigma_m, size=3)
    turn = _rotation(rng.normal(size=3), float(rng.normal(0.0, config.angle_sigma_rad)))
    tcp[:3, :3] = turn @ tcp[:3, :3]
    width = float(np.clip(g.width + rng.normal(0.0, config.width_sigma_m), 0.0, MAX_WIDTH))
    return PlannedGrasp(tcp, width, g.opening)


def _nearest_object(scene: Scene, point: FloatArray) -> int | None:
    best, best_d = None, math.inf
    for body in scene.objects:
        d = float(np.min(np.linalg.norm(scene.points_in_world(body) - point, axis=1)))
        if d < best_d:
            best, best_d = body, d
    return best


class PickEnv(gym.Env[npt.NDArray[np.float32], npt.NDArray[np.float32]]):
    """The pick environment; ``planner`` is the grasp source (default :class:`OraclePlanner`).

    Each :meth:`reset` builds a new scene in a physics client of its own and closes the last.
    """

    metadata = {"render_modes": [], "render_fps": CONTROL_HZ}  # noqa: RUF012

    def __init__(self, config: PickConfig | None = None, *, planner: Planner | None = None,
                 specs: Sequence[ObjectSpec] | None = None, **overrides: Any) -> None:
        base = config if config is not None else PickConfig()
        self.config = replace(base, **overrides) if overrides else base
        self.planner: Planner = planner if planner is not None else OraclePlanner()
        self.specs = list(specs) if specs is not None else object_set(self.config.objects)
        n = obs_dim(self.config.observation)
        self.observation_space = spaces.Box(-5.0, 5.0, shape=(n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self.episode: Episode | None = None
        self._hand: FrankaHand | None = None
        self._noise_rng = np.random.default_rng(0)
        self._reset_state()

    def _reset_state(self) -> None:
        self._steps = 0
        self._held_steps = 0
        self._lifted: int | None = None
        self._last_grip = 1.0
        self._closed_steps = 0
        self._closures = 0
        self._prev_action = np.zeros(ACTION_DIM)
        self._prev_dist = 0.0
        self._prev_height = 0.0

    # --- geometry ---------------------------------------------------------------------------

    @property
    def hand(self) -> FrankaHand:
        if self._hand is None:
            raise RuntimeError("PickEnv: call reset() first")
        return self._hand

    @property
    def scene(self) -> Scene:
        if self.episode is None:
            raise RuntimeError("PickEnv: call reset() first")
        return self.episode.scene

    def _tcp(self) -> FloatArray:
        out: FloatArray = self.hand.world_from_hand() @ _HAND_FROM_TCP
        return out

    def _contacts(self) -> tuple[bool, bool]:
        cid = self.scene.client_id
        contacts = p.getContactPoints(bodyA=self.hand.body_id, physicsClientId=cid)
        left = any(c[3] == FINGER_JOINTS[0] and c[2] != self.hand.body_id for c in contacts)
        right = any(c[3] == FINGER_JOINTS[1] and c[2] != self.hand.body_id for c in contacts)
        return left, right

    def _held(self) -> int | None:
        hand = self.hand
        left, right = FINGER_JOINTS
        for body in self.scene.objects:
            if hand.touches(body, links=(left,)) and hand.touches(body, links=(right,)):
                return body
        return None

    def _obs(self) -> npt.NDArray[np.float32]:
        assert self.episode is not None
        tcp = self._tcp()
        r = tcp[:3, :3]
        rt = r.T
        g = self.episode.grasp
        rel_p = rt @ (g.tcp_in_world[:3, 3] - tcp[:3, 3])
        rel_r = rt @ g.tcp_in_world[:3, :3]
        left, right = self._contacts()
        vel, _ = p.getBaseVelocity(self.hand.body_id, physicsClientId=self.scene.client_id)
        parts: list[Any] = [
            rel_p / 0.1, rel_r[:, 0], rel_r[:, 1],
            [g.width / MAX_WIDTH, g.opening / MAX_WIDTH, self.hand.width() / MAX_WIDTH],
            [float(left), float(right)],
            rt @ np.array([0.0, 0.0, -1.0]),
            [(tcp[2, 3] - TABLE_TOP_Z) / 0.1],
            rt @ np.asarray(vel) / 0.5,
            [self._last_grip, min(self._closed_steps / 20.0, 1.0),
             self._steps / self.config.max_steps, min(self._closures / 3.0, 1.0)],
        ]
        if self.config.observation is Observation.TRUTH:
            target = self.episode.target
            if target is not None and target in self.scene.objects:
                pose = self.scene.world_from_object(target)
                ovel, _ = p.getBaseVelocity(target, physicsClientId=self.scene.client_id)
                low = self.scene.lowest_point_z(target) - TABLE_TOP_Z
                parts += [rt @ (pose[:3, 3] - tcp[:3, 3]) / 0.1, [low / 0.1],
                          rt @ np.asarray(ovel) / 0.5]
            else:
                parts += [np.zeros(3), [0.0], np.zeros(3)]
        obs = np.concatenate([np.asarray(x, dtype=np.float64).ravel() for x in parts])
        out: npt.NDArray[np.float32] = np.clip(obs, -5.0, 5.0).astype(np.float32)
        return out

    def _dist(self) -> float:
        assert self.episode is not None
        return float(np.linalg.norm(self.episode.grasp.tcp_in_world[:3, 3] - self._tcp()[:3, 3]))

    def _held_height(self) -> float:
        held = self._held()
        if held is None:
            return 0.0
        return min(self.scene.lowest_point_z(held) - TABLE_TOP_Z, TARGET_HEIGHT)

    # --- gymnasium API ----------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        self._close_episode()
        episode_seed = int(self.np_random.integers(2**31))  # episode_seed_of(seed) when seeded
        self.episode = setup_episode(self.config, self.specs, self.planner, episode_seed)
        self._noise_rng = np.random.default_rng([episode_seed, 0x7A7E])
        g = self.episode.grasp
        start = world_from_hand_of_tcp(g.tcp_in_world)
        start[:3, 3] -= PREGRASP_M * g.tcp_in_world[:3, 2]
        if self.config.noise:
            start[:3, 3] += self._noise_rng.uniform(-0.01, 0.01, size=3)
        start[:3, 3] = np.clip(start[:3, 3], WORKSPACE_LO, WORKSPACE_HI)
        sc = self.episode.scene
        self._hand = FrankaHand(sc.client_id, start, width=g.opening,
                                finger_friction=sc.physics.finger_friction,
                                grip_force=sc.physics.grip_force)
        self._reset_state()
        for _ in range(SUBSTEPS):
            sc.step()
        self._prev_dist = self._dist()
        return self._obs(), self._info(False)

    def _info(self, success: bool) -> dict[str, Any]:
        assert self.episode is not None
        return {"is_success": success, "episode_seed": self.episode.seed,
                "objects": sorted(self.episode.names.values()),
                "target": self.episode.names.get(self.episode.target or -1, "")}

    def step(self, action: npt.NDArray[np.float32]
             ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action: expected {ACTION_DIM} values, got {a.shape}")
        substeps = SUBSTEPS
        if self.config.noise:
            substeps = int(self._noise_rng.integers(SUBSTEPS - 2, SUBSTEPS + 3))
            if self._noise_rng.random() < 0.2:
                a, self._prev_action = self._prev_action, a
            else:
                self._prev_action = a
        hand = self.hand
        start = hand.target
        move = np.eye(4)
        move[:3, 3] = a[:3] * STEP_M
        end = start @ move
        end[:3, 3] = np.clip(end[:3, 3], WORKSPACE_LO, WORKSPACE_HI)
        if a[4] < 0.0:
            if self._last_grip >= 0.0:
                hand.close()
                self._closures += 1
            self._closed_steps += 1
        else:
            hand.set_width(float(a[4]) * MAX_WIDTH)
            self._closed_steps = 0
        self._last_grip = float(a[4])
        table_hit = False
        sc = self.scene
        z = np.array([0.0, 0.0, 1.0])
        for i in range(1, substeps + 1):
            # The target moves smoothly over the control step, as a cell's interpolator does.
            pose = start.copy()
            pose[:3, :3] = start[:3, :3] @ _rotation(z, a[3] * STEP_RAD * i / substeps)
            pose[:3, 3] = start[:3, 3] + (end[:3, 3] - start[:3, 3]) * (i / substeps)
            hand.set_target(pose)
            sc.step()
            table_hit = table_hit or hand.touches(sc.table_id)
        self._steps += 1

        reward = -0.01
        if self._closed_steps == 0:
            dist = self._dist()
            reward += 5.0 * (self._prev_dist - dist)
            self._prev_dist = dist
        height = self._held_height()
        reward += 10.0 * (height - self._prev_height)
        self._prev_height = height
        if table_hit:
            reward -= 1.0
        held = self._held()
        if held is not None and height >= DROP_AFTER:
            self._lifted = held
        # Judged on the lifted body, not on contacts, which flicker while it is carried.
        body_height = (sc.lowest_point_z(self._lifted) - TABLE_TOP_Z
                       if self._lifted is not None and self._lifted in sc.objects else 0.0)
        carried = self._lifted is not None and self.hand.touches(self._lifted)
        up = carried and body_height >= SUCCESS_HEIGHT
        self._held_steps = self._held_steps + 1 if up else 0
        success = self._held_steps >= HOLD_STEPS
        dropped = self._lifted is not None and not carried and body_height < DROP_AFTER
        if success:
            reward += 10.0
        elif dropped:
            reward -= 3.0
        terminated = success or dropped
        truncated = self._steps >= self.config.max_steps and not terminated
        info = self._info(success)
        info["dropped"] = dropped
        info["table_contact"] = table_hit
        return self._obs(), float(reward), terminated, truncated, info

    def _close_episode(self) -> None:
        if self.episode is not None:
            self.episode.scene.close()
        self.episode = None
        self._hand = None

    def close(self) -> None:
        self._close_episode()


def scripted_pick_action(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """Executes the plan from the observation alone, with the feedback a cell has: move to the
    planned TCP (a further 1.5 cm along the approach for each closure that found nothing), close
    early if a finger touches something on the way, lift once the fingers have closed for 0.6 s
    on something (as the grasp protocol's executor waits), and open again to retry when they
    closed on nothing. Demonstrations for training come from it, with noise."""
    rel = obs[0:3] * 0.1
    col_x = obs[3:6]
    yaw = math.atan2(float(col_x[1]), float(col_x[0]))
    planned_opening = float(obs[10])
    opening = float(obs[11]) * MAX_WIDTH
    touching = obs[12] > 0.5 or obs[13] > 0.5
    tcp_height = float(obs[17]) * 0.1
    closing = obs[21] < 0.0
    closed_for = float(obs[22]) * 20.0
    closures = round(float(obs[24]) * 3.0)
    up = -obs[14:17]
    speed = float(np.linalg.norm(obs[18:21])) * 0.5
    a = np.zeros(ACTION_DIM, dtype=np.float32)
    if closing:
        a[4] = -1.0
        if closed_for >= 12 and opening >= 0.004:
            a[:3] = up  # something is between the fingers: lift
        elif closed_for >= 10 and opening < 0.004 and closures < 3:
            a[4] = 1.0  # closed on nothing: open and try deeper
        return a
    # Deeper along the approach (hand z) after each empty closure, never into the table.
    goal = rel + np.array([0.0, 0.0, 0.015 * closures])
    if tcp_height + goal[2] * float(up[2]) < 0.01:
        goal[2] = rel[2]
    near = np.linalg.norm(goal) < 0.004 and abs(yaw) < 0.05
    stuck = speed < 0.02 and np.linalg.norm(goal) < 0.03 and float(obs[23]) > 0.1
    if near or stuck:
        a[4] = -1.0
    elif touching and np.linalg.norm(goal) < 0.03:
        a[2] = -0.5  # a finger met something short of the goal: back off 5 mm and close
        a[4] = -1.0
    else:
        a[:3] = np.clip(goal / STEP_M, -1.0, 1.0)
        a[3] = float(np.clip(yaw / STEP_RAD, -1.0, 1.0))
        a[4] = min(1.0, planned_opening)
    return a
