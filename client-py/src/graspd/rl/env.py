"""``graspd/GraspLift-v0``: lift a box off a table with the Franka Panda from ``pybullet_data``.

The arm is driven in end-effector space: each action moves the commanded grasp frame
(``panda_grasptarget``, pointing straight down) by ``Δx, Δy, Δz, Δyaw`` and sets the finger
opening; PyBullet's null-space IK turns the commanded pose into joint targets that the arm's
position motors track at 240 Hz. The box is held only by the fingers' contact friction.

Observation (float32, :data:`OBS_DIM` values, each roughly in [-1, 1]):

====  ==========================================================================
idx   meaning
====  ==========================================================================
0-2   hand position relative to the workspace centre ``(0.55, 0, table)``, / 0.2 m
3-4   ``sin, cos`` of the hand yaw
5     finger opening (sum of both fingers), / 0.08 m
6-8   hand linear velocity, / 0.5 m/s
9-11  box centre relative to the grasp frame (world axes), / 0.1 m
12-13 ``sin 4θ, cos 4θ`` of the box yaw relative to the hand (a box is 90° symmetric)
14    box lift (height of its bottom above the table), / 0.1 m
15-17 box linear velocity, / 0.5 m/s
18-19 left / right finger touches the box (0 or 1)
====  ==========================================================================

Action (float32, 5 values in [-1, 1], scaled by :data:`ACTION_SCALE`):
``Δx, Δy, Δz`` × 2 cm, ``Δyaw`` × 0.15 rad per step, gripper: -1 closed … +1 open (8 cm).

Reward: ``-0.01`` per step, ``+10`` on success (box lifted ≥ 10 cm and held 0.5 s; the
episode ends), ``-5`` when a lifted box drops back (the episode ends), ``-2`` per step the hand
touches the table, plus shaping: ``4 ×`` the progress of the grasp frame toward the box and
``10 ×`` the progress of the box's lift toward 12 cm.

Domain randomisation (from ``self.np_random`` in :meth:`GraspLiftEnv.reset`): box footprint
4-5.5 cm, height 4-6 cm, mass 50-250 g, friction 0.7-1.2, position ±4 cm around the centre,
yaw ±0.4 rad; initial hand offset ±2 cm in x/y and 8-12 cm above the box, yaw ±0.2 rad.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import pybullet as pb
import pybullet_data
from gymnasium import spaces

__all__ = [
    "ACTION_DIM",
    "ACTION_SCALE",
    "CONTROL_HZ",
    "OBS_DIM",
    "PHYSICS_HZ",
    "GraspLiftEnv",
    "scripted_action",
]

PHYSICS_HZ = 240
CONTROL_HZ = 20
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ
OBS_DIM = 20
ACTION_DIM = 5
#: Physical size of a unit action: metres, metres, metres, radians per step; full opening (m).
ACTION_SCALE = np.array([0.02, 0.02, 0.02, 0.15, 0.08], dtype=np.float32)
MAX_OPENING = 0.08

TABLE_Z = 0.0
CENTRE = np.array([0.55, 0.0, TABLE_Z])
SUCCESS_LIFT = 0.10
HOLD_STEPS = round(0.5 * CONTROL_HZ)
TARGET_LIFT = 0.12
DROP_AFTER = 0.03

_EE = 11
_FINGERS = (9, 10)
_ARM = tuple(range(7))
_LOWER = [-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671]
_UPPER = [2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671]
_RANGES = [u - lo for u, lo in zip(_UPPER, _LOWER, strict=True)]
_REST = [0.0, 0.2, 0.0, -2.2, 0.0, 2.4, 0.785]
_ARM_FORCE = [87.0] * 4 + [12.0] * 3
_FINGER_FORCE = 40.0
# Hand workspace (world), so a policy cannot wander off.
_WS_LO = np.array([0.40, -0.15, TABLE_Z + 0.005])
_WS_HI = np.array([0.70, 0.15, TABLE_Z + 0.30])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class GraspLiftEnv(gym.Env[npt.NDArray[np.float32], npt.NDArray[np.float32]]):
    """Grasp-and-lift with the Panda in PyBullet (headless unless ``render_mode="human"``).

    >>> env = GraspLiftEnv()
    >>> obs, info = env.reset(seed=1)
    >>> obs.shape
    (20,)
    >>> env.close()
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": CONTROL_HZ}  # noqa: RUF012

    def __init__(self, *, render_mode: str | None = None, max_steps: int = 60) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.max_steps = max_steps
        self.observation_space = spaces.Box(-5.0, 5.0, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        mode = pb.GUI if render_mode == "human" else pb.DIRECT
        self._cid = pb.connect(mode)
        self._robot = -1
        self._box = -1
        self._table = -1
        self._state = -1
        self._steps = 0
        self._target = np.zeros(3)
        self._yaw = 0.0
        self._opening = MAX_OPENING
        self._held = 0
        self._was_lifted = False
        self._box_size = np.zeros(3)
        self._prev_dist = 0.0
        self._prev_lift = 0.0

    # --- simulation -------------------------------------------------------------------------

    def _build(self) -> None:
        """Loads the table and the robot once (``loadURDF`` of the Panda costs ~0.1 s)."""
        c = self._cid
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / PHYSICS_HZ, numSolverIterations=50, physicsClientId=c
        )
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        half = [0.4, 0.4, 0.025]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.5, 0.4, 1], physicsClientId=c
        )
        self._table = pb.createMultiBody(
            0, col, vis, [CENTRE[0], 0.0, TABLE_Z - half[2]], physicsClientId=c
        )
        self._robot = pb.loadURDF(
            "franka_panda/panda.urdf", [0, 0, TABLE_Z], useFixedBase=True, physicsClientId=c
        )
        for f in _FINGERS:
            pb.changeDynamics(
                self._robot, f, lateralFriction=1.5, spinningFriction=0.01,
                frictionAnchor=True, physicsClientId=c,
            )  # fmt: skip
        self._state = pb.saveState(physicsClientId=c)

    def _ik(self, pos: npt.NDArray[np.float64], yaw: float) -> list[float]:
        orn = pb.getQuaternionFromEuler([math.pi, 0.0, yaw])
        q = pb.calculateInverseKinematics(
            self._robot, _EE, pos.tolist(), orn,
            lowerLimits=_LOWER, upperLimits=_UPPER, jointRanges=_RANGES, restPoses=_REST,
            maxNumIterations=50, residualThreshold=1e-5, physicsClientId=self._cid,
        )  # fmt: skip
        return list(q[:7])

    def _command(self) -> None:
        c = self._cid
        q = self._ik(self._target, self._yaw)
        pb.setJointMotorControlArray(
            self._robot, list(_ARM), pb.POSITION_CONTROL, targetPositions=q,
            forces=_ARM_FORCE, positionGains=[0.3] * 7, physicsClientId=c,
        )  # fmt: skip
        half = self._opening / 2
        pb.setJointMotorControlArray(
            self._robot, list(_FINGERS), pb.POSITION_CONTROL, targetPositions=[half, half],
            forces=[_FINGER_FORCE] * 2, positionGains=[0.2] * 2, physicsClientId=c,
        )  # fmt: skip

    def _hand(self) -> tuple[npt.NDArray[np.float64], float, npt.NDArray[np.float64]]:
        s = pb.getLinkState(self._robot, _EE, computeLinkVelocity=1, physicsClientId=self._cid)
        pos = np.array(s[4])
        # The grasp frame's x axis in world, projected on the table: its heading is the yaw.
        m = np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        yaw = math.atan2(m[1, 0], m[0, 0])
        return pos, yaw, np.array(s[6])

    def _box_state(self) -> tuple[npt.NDArray[np.float64], float, npt.NDArray[np.float64]]:
        pos, orn = pb.getBasePositionAndOrientation(self._box, physicsClientId=self._cid)
        vel, _ = pb.getBaseVelocity(self._box, physicsClientId=self._cid)
        yaw = pb.getEulerFromQuaternion(orn)[2]
        return np.array(pos), yaw, np.array(vel)

    def _lift(self, box_pos: npt.NDArray[np.float64]) -> float:
        return float(box_pos[2] - self._box_size[2] / 2 - TABLE_Z)

    def _touches(self, a: int, link_a: int | None, b: int) -> bool:
        kw: dict[str, Any] = {"bodyA": a, "bodyB": b, "physicsClientId": self._cid}
        if link_a is not None:
            kw["linkIndexA"] = link_a
        return len(pb.getContactPoints(**kw)) > 0

    def _opening_now(self) -> float:
        return float(
            sum(pb.getJointState(self._robot, f, physicsClientId=self._cid)[0] for f in _FINGERS)
        )

    def _obs(self) -> npt.NDArray[np.float32]:
        hpos, hyaw, hvel = self._hand()
        bpos, byaw, bvel = self._box_state()
        rel = bpos - hpos
        ryaw = _wrap(byaw - hyaw)
        obs: npt.NDArray[np.float64] = np.concatenate(
            [
                (hpos - CENTRE) / 0.2,
                [math.sin(hyaw), math.cos(hyaw)],
                [self._opening_now() / MAX_OPENING],
                hvel / 0.5,
                rel / 0.1,
                [math.sin(4 * ryaw), math.cos(4 * ryaw)],
                [self._lift(bpos) / 0.1],
                bvel / 0.5,
                [
                    float(self._touches(self._robot, _FINGERS[0], self._box)),
                    float(self._touches(self._robot, _FINGERS[1], self._box)),
                ],
            ]
        )
        return np.clip(obs, -5.0, 5.0).astype(np.float32)

    # --- gymnasium API ----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        c = self._cid
        if self._robot < 0:
            self._build()
        if self._box >= 0:
            pb.removeBody(self._box, physicsClientId=c)
            self._box = -1
        pb.restoreState(stateId=self._state, physicsClientId=c)
        footprint = rng.uniform(0.04, 0.055)
        height = rng.uniform(0.04, 0.06)
        self._box_size = np.array([footprint, footprint, height])
        mass = rng.uniform(0.05, 0.25)
        friction = rng.uniform(0.7, 1.2)
        bxy = CENTRE[:2] + rng.uniform(-0.04, 0.04, size=2)
        byaw = rng.uniform(-0.4, 0.4)
        half = (self._box_size / 2).tolist()
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.2, 0.5, 0.9, 1], physicsClientId=c
        )
        self._box = pb.createMultiBody(
            mass, col, vis, [bxy[0], bxy[1], TABLE_Z + height / 2],
            pb.getQuaternionFromEuler([0, 0, byaw]), physicsClientId=c,
        )  # fmt: skip
        pb.changeDynamics(
            self._box, -1, lateralFriction=friction, spinningFriction=0.005,
            rollingFriction=0.0, physicsClientId=c,
        )  # fmt: skip
        # Start the hand above the box, open, teleported there (joint reset, not physics).
        self._target = np.array(
            [
                bxy[0] + rng.uniform(-0.02, 0.02),
                bxy[1] + rng.uniform(-0.02, 0.02),
                TABLE_Z + height + rng.uniform(0.08, 0.12),
            ]
        )
        self._yaw = float(rng.uniform(-0.2, 0.2))
        self._opening = MAX_OPENING
        q = _REST
        for _ in range(3):  # a few IK passes from the reset pose converge tightly
            for j, v in zip(_ARM, q, strict=True):
                pb.resetJointState(self._robot, j, v, physicsClientId=c)
            q = self._ik(self._target, self._yaw)
        for j, v in zip(_ARM, q, strict=True):
            pb.resetJointState(self._robot, j, v, physicsClientId=c)
        for f in _FINGERS:
            pb.resetJointState(self._robot, f, MAX_OPENING / 2, physicsClientId=c)
        self._command()
        for _ in range(SUBSTEPS):
            pb.stepSimulation(physicsClientId=c)
        self._steps = 0
        self._held = 0
        self._was_lifted = False
        self._prev_dist = self._grasp_dist()
        self._prev_lift = min(self._lift(self._box_state()[0]), TARGET_LIFT)
        return self._obs(), self._info(False)

    def _grasp_dist(self) -> float:
        hpos, _, _ = self._hand()
        bpos, _, _ = self._box_state()
        return float(np.linalg.norm(bpos - hpos))

    def _info(self, success: bool) -> dict[str, Any]:
        bpos, _, _ = self._box_state()
        return {
            "is_success": success,
            "lift": self._lift(bpos),
            "held_steps": self._held,
            "box_size": self._box_size.copy(),
        }

    def step(
        self, action: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * ACTION_SCALE
        self._target = np.clip(self._target + a[:3], _WS_LO, _WS_HI)
        self._yaw = float(np.clip(self._yaw + a[3], -math.pi / 2, math.pi / 2))
        self._opening = float((a[4] / ACTION_SCALE[4] + 1.0) / 2.0 * MAX_OPENING)
        self._command()
        c = self._cid
        table_hit = False
        for _ in range(SUBSTEPS):
            pb.stepSimulation(physicsClientId=c)
        table_hit = self._touches(self._robot, None, self._table)
        self._steps += 1

        bpos, _, _ = self._box_state()
        lift = self._lift(bpos)
        dist = self._grasp_dist()
        reward = -0.01
        reward += 4.0 * (self._prev_dist - dist)
        capped = min(lift, TARGET_LIFT)
        reward += 10.0 * (capped - self._prev_lift)
        self._prev_dist, self._prev_lift = dist, capped
        if table_hit:
            reward -= 2.0
        self._held = self._held + 1 if lift >= SUCCESS_LIFT else 0
        if lift >= DROP_AFTER:
            self._was_lifted = True
        success = self._held >= HOLD_STEPS
        dropped = self._was_lifted and lift < 0.01
        terminated = success or dropped
        if success:
            reward += 10.0
        elif dropped:
            reward -= 5.0
        truncated = self._steps >= self.max_steps and not terminated
        info = self._info(success)
        info["dropped"] = dropped
        info["table_contact"] = table_hit
        return self._obs(), float(reward), terminated, truncated, info

    def render(self) -> npt.NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        view = pb.computeViewMatrixFromYawPitchRoll(
            CENTRE.tolist(), 0.8, 45, -30, 0, 2, physicsClientId=self._cid
        )
        proj = pb.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 3.0, physicsClientId=self._cid)
        _, _, rgba, _, _ = pb.getCameraImage(
            320, 240, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=self._cid
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[..., :3]

    def close(self) -> None:
        if self._cid >= 0:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1


def scripted_action(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """A hand-written controller (descend, close, lift) from the observation alone.

    Used to check the environment is solvable and as an optional source of demonstrations.
    """
    rel = obs[9:12] * 0.1
    lift = obs[14] * 0.1
    opening = obs[5] * MAX_OPENING
    touching = obs[18] > 0.5 and obs[19] > 0.5
    ryaw = math.atan2(obs[12], obs[13]) / 4
    a = np.zeros(ACTION_DIM, dtype=np.float32)
    a[3] = np.clip(ryaw / ACTION_SCALE[3], -1, 1)
    aligned = np.linalg.norm(rel[:2]) < 0.006
    grasped = touching and opening < 0.06
    if grasped or lift > 0.01:
        a[4] = -1.0
        a[2] = 1.0 if lift < TARGET_LIFT + 0.02 else 0.0
        a[:2] = np.clip(rel[:2] / ACTION_SCALE[:2], -0.3, 0.3)
    elif aligned and rel[2] > -0.005:
        a[:2] = np.clip(rel[:2] / ACTION_SCALE[:2], -1, 1)
        a[4] = -1.0  # at grasp height: close
    else:
        a[:2] = np.clip(rel[:2] / ACTION_SCALE[:2], -1, 1)
        a[2] = np.clip(rel[2] / ACTION_SCALE[2], -1, 1) if aligned else 0.0
        a[4] = 1.0
    return a
