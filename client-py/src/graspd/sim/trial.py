"""Grasp trials: execute one grasp with a free-floating Franka Hand and judge it (PROTOCOLS §2).

Procedure of :func:`run_grasp_trial`: open the hand at the pre-grasp pose 10 cm back along the
approach; move to the grasp pose with collisions on (an obstacle that stops the hand is
``blocked``; touching the table before closing is ``touched_table``); close with the grip force;
lift 20 cm; hold 1 s; shake ±5 cm along the world x, y and z axes, 0.5 s each. Success: the
grasped object's lowest collision vertex is at least 10 cm above the table and the object is
between the fingers (touching both).

A trial executes a grasp's TCP pose as the server returns it (``tcp_in_world``: z = approach,
y = closing axis), which is where the planner checked the hand, plus the width at the contacts;
:func:`graspd.sim.hand.tcp_of_grasp` turns a grasp frame into the TCP pose that centres the pads
on its contacts (see :mod:`graspd.sim.hand`).
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pybullet as p

from graspd.sim.hand import FINGER_JOINTS, MAX_WIDTH, FrankaHand, world_from_hand_of_tcp
from graspd.sim.scene import TABLE_TOP_Z, Scene

__all__ = [
    "Failure",
    "PlannedMotion",
    "TrialOptions",
    "TrialResult",
    "run_grasp_trial",
]

FloatArray = npt.NDArray[np.float64]


class Failure(enum.StrEnum):
    """Why a grasp trial failed."""

    TOO_WIDE = "too_wide"
    """The grasp's width is beyond the hand's opening."""
    TOUCHED_TABLE = "touched_table"
    """The hand touched the table before closing (at the pre-grasp or on the approach)."""
    BLOCKED = "blocked"
    """An object was in the way at the pre-grasp or stopped the hand before the grasp pose."""
    EMPTY = "empty"
    """The fingers closed on no object."""
    DROPPED = "dropped"
    """The object fell out during the lift or the hold."""
    SLIPPED_IN_SHAKE = "slipped_in_shake"
    """The object was held after the hold but not after the shake."""


class PlannedMotion(Protocol):
    """What a trial reads of a planned grasp to move as it says (``graspd.Grasp`` has it)."""

    @property
    def approach_distance(self) -> float: ...

    @property
    def lift_distance(self) -> float: ...

    @property
    def opening(self) -> float: ...


@dataclass(frozen=True)
class TrialOptions:
    """Motions and thresholds of a trial (defaults: PROTOCOLS §2)."""

    pre_grasp_distance: float = 0.10
    approach_speed: float = 0.1
    """m/s along the approach."""
    open_width: float = MAX_WIDTH
    """Opening of the hand before the approach (m); at least the grasp's width."""
    close_time_s: float = 0.6
    lift_height: float = 0.20
    lift_speed: float = 0.2
    hold_time_s: float = 1.0
    shake_amplitude: float = 0.05
    shake_period_s: float = 0.5
    success_height: float = 0.10
    """Lowest vertex above the table for success (m)."""
    blocked_tolerance: float = 0.01
    """Distance (m) from the grasp pose beyond which the stopped hand counts as blocked."""
    max_force: float = 100.0

    @classmethod
    def executing(cls, grasp: PlannedMotion) -> TrialOptions:
        """The protocol's options moved as the plan says: its approach distance, lift and
        opening (each grasp of PlanGrasps carries them). A field a server left at 0 (one that
        does not report it) keeps the protocol's value."""
        defaults = cls()
        return replace(
            defaults,
            pre_grasp_distance=grasp.approach_distance or defaults.pre_grasp_distance,
            lift_height=grasp.lift_distance or defaults.lift_height,
            open_width=grasp.opening or defaults.open_width,
        )
    """Force limit (N) of the constraint that moves the hand."""


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one grasp trial.

    ``object_id`` is the body the fingers closed on (``None`` if none); ``object_height`` the
    height of its lowest vertex above the table at the end (m, NaN if none); ``width`` the
    opening after closing (m).
    """

    success: bool
    failure: Failure | None
    object_id: int | None
    object_height: float
    width: float
    sim_time_s: float
    wall_time_s: float


class _Run:
    """Book-keeping of a trial: the scene, the hand, and simulated time."""

    def __init__(self, scene: Scene, hand: FrankaHand) -> None:
        self.scene = scene
        self.hand = hand
        self.dt = scene.physics.time_step_s
        self.steps = 0
        self.touched_table = False

    def step(self, count: int = 1, *, watch_table: bool = False) -> None:
        for _ in range(count):
            self.scene.step()
            self.steps += 1
            if watch_table and self.hand.touches(self.scene.table_id):
                self.touched_table = True

    def move(self, world_from_target: FloatArray, duration_s: float, *,
             watch_table: bool = False) -> None:
        """Pull the hand along a straight line to a pose (same orientation)."""
        start = self.hand.target
        count = max(1, round(duration_s / self.dt))
        for i in range(1, count + 1):
            pose = world_from_target.copy()
            pose[:3, 3] = start[:3, 3] + (world_from_target[:3, 3] - start[:3, 3]) * (i / count)
            self.hand.set_target(pose)
            self.step(watch_table=watch_table)
            if watch_table and self.touched_table:
                return

    def shake(self, axis: int, amplitude: float, period_s: float) -> None:
        centre = self.hand.target
        count = max(1, round(period_s / self.dt))
        for i in range(1, count + 1):
            pose = centre.copy()
            pose[axis, 3] += amplitude * np.sin(2.0 * np.pi * i / count)
            self.hand.set_target(pose)
            self.step()
        self.hand.set_target(centre)


def _held_object(scene: Scene, hand: FrankaHand) -> int | None:
    """The object touching both fingers (the one with most contacts if several)."""
    left, right = FINGER_JOINTS
    best, best_count = None, 0
    for body_id in scene.objects:
        if hand.touches(body_id, links=(left,)) and hand.touches(body_id, links=(right,)):
            count = len(p.getContactPoints(hand.body_id, body_id,
                                           physicsClientId=scene.client_id))
            if count > best_count:
                best, best_count = body_id, count
    return best


def run_grasp_trial(scene: Scene, world_from_tcp: npt.ArrayLike, width: float, *,
                    options: TrialOptions | None = None, keep_hand: bool = False) -> TrialResult:
    """Execute a grasp: the hand's TCP at ``world_from_tcp`` (4×4), opening ``width`` (m).

    The scene is changed by the trial (objects may be pushed or lifted); the hand is removed
    afterwards unless ``keep_hand``. Remove a lifted object with ``scene.remove_object``.
    """
    o = options if options is not None else TrialOptions()
    started = time.perf_counter()
    tcp = np.asarray(world_from_tcp, dtype=np.float64)
    if tcp.shape != (4, 4):
        raise ValueError(f"world_from_tcp: expected a 4x4 matrix, got shape {tcp.shape}")
    ph = scene.physics

    def result(failure: Failure | None, run: _Run | None, hand: FrankaHand | None,
               object_id: int | None = None) -> TrialResult:
        height = float("nan")
        if object_id is not None and object_id in scene.objects:
            height = scene.lowest_point_z(object_id) - TABLE_TOP_Z
        opening = hand.width() if hand is not None else float("nan")
        sim_time = run.steps * run.dt if run is not None else 0.0
        if hand is not None and not keep_hand:
            hand.remove()
        return TrialResult(success=failure is None, failure=failure, object_id=object_id,
                           object_height=height, width=opening, sim_time_s=sim_time,
                           wall_time_s=time.perf_counter() - started)

    if width > MAX_WIDTH:
        return result(Failure.TOO_WIDE, None, None)
    world_from_hand = world_from_hand_of_tcp(tcp)
    pre_grasp = world_from_hand.copy()
    pre_grasp[:3, 3] -= o.pre_grasp_distance * tcp[:3, 2]
    hand = FrankaHand(scene.client_id, pre_grasp, width=max(o.open_width, width),
                      finger_friction=ph.finger_friction, grip_force=ph.grip_force,
                      max_force=o.max_force)
    run = _Run(scene, hand)

    p.performCollisionDetection(physicsClientId=scene.client_id)
    if hand.touches(scene.table_id):
        return result(Failure.TOUCHED_TABLE, run, hand)
    if any(hand.touches(body_id) for body_id in scene.objects):
        return result(Failure.BLOCKED, run, hand)

    run.move(world_from_hand, o.pre_grasp_distance / o.approach_speed, watch_table=True)
    if not run.touched_table:
        run.step(round(0.1 / run.dt), watch_table=True)
    if run.touched_table:
        return result(Failure.TOUCHED_TABLE, run, hand)
    error = np.linalg.norm(hand.world_from_hand()[:3, 3] - world_from_hand[:3, 3])
    if error > o.blocked_tolerance:
        return result(Failure.BLOCKED, run, hand)

    hand.close()
    run.step(round(o.close_time_s / run.dt))
    held = _held_object(scene, hand)
    if held is None:
        return result(Failure.EMPTY, run, hand)

    lifted = hand.target
    lifted[2, 3] += o.lift_height
    run.move(lifted, o.lift_height / o.lift_speed)
    run.step(round(o.hold_time_s / run.dt))
    if _held_object(scene, hand) != held:
        return result(Failure.DROPPED, run, hand, held)
    for axis in range(3):
        run.shake(axis, o.shake_amplitude, o.shake_period_s)
    run.step(round(0.1 / run.dt))
    height = scene.lowest_point_z(held) - TABLE_TOP_Z
    if _held_object(scene, hand) != held or height < o.success_height:
        return result(Failure.SLIPPED_IN_SHAKE, run, hand, held)
    return result(None, run, hand, held)
