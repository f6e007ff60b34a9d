"""PyBullet scenes of the grasp-success protocol: a table, and objects dropped on it from a seed.

World frame: z up, the table's top face is the plane z = 0 and the scene centre (where single
objects go and clutter is centred) is the world origin. Every :class:`Scene` owns its own physics
client (DIRECT unless ``gui=True``), so several scenes can live side by side; nothing is global.

Physics (PROTOCOLS §2, see :class:`Physics`): object mass from the convex-hull volume at
500 kg/m³ (at least 0.05 kg), drops from 1–2 cm above rest, settling for up to 4 s, then all
velocities zeroed. Bullet multiplies the friction coefficients of two touching bodies, so objects
carry a friction of 1.0 and the fingers 0.5: finger–object contacts see μ = 0.5.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pybullet as p

from graspd.sim._geometry import (
    fibonacci_sphere,
    hull_mass_properties,
    matrix_from_position_quaternion,
    position_quaternion_from_matrix,
    random_rotation,
    transform_points,
)
from graspd.sim._urdf import build_urdf_object, cylinder_points
from graspd.sim.objects import ObjectSpec, Placement, Primitive, PrimitiveKind

__all__ = [
    "TABLE_TOP_Z",
    "Physics",
    "Scene",
    "SceneObject",
    "make_scene",
]

FloatArray = npt.NDArray[np.float64]

TABLE_TOP_Z = 0.0
"""Height of the table's top face in the world frame (m)."""

_RING_SEGMENTS = 12


@dataclass(frozen=True)
class Physics:
    """Physical constants of a scene (the values every grasp report states)."""

    time_step_s: float = 1.0 / 240.0
    gravity: float = 9.81
    object_density: float = 500.0
    """kg/m³, applied to each object's convex-hull volume."""
    min_object_mass: float = 0.05
    object_friction: float = 1.0
    """Lateral friction of objects; Bullet multiplies it with the other body's."""
    table_friction: float = 1.0
    table_rolling_friction: float = 0.001
    """Keeps balls and lying cylinders from rolling off the table for ever."""
    finger_friction: float = 0.5
    grip_force: float = 20.0
    """Newtons per finger."""
    drop_height: tuple[float, float] = (0.01, 0.02)
    """Gap between an object's lowest point and what it is dropped on (m)."""
    settle_time_s: float = 4.0
    solver_iterations: int = 100


@dataclass
class SceneObject:
    """An object in a scene: its body id, what it was built from, and its collision points.

    ``points_in_body`` are vertices of the collision geometry in the body's PyBullet frame (its
    centre of mass frame, the one ``getBasePositionAndOrientation`` reports).
    """

    body_id: int
    spec: ObjectSpec
    mass: float
    points_in_body: FloatArray = field(repr=False)

    @property
    def name(self) -> str:
        """Name of the spec, e.g. ``random_urdfs/712`` or ``hard/003-sphere``."""
        return self.spec.name


class Scene:
    """A table and objects in a physics client of their own.

    >>> from graspd.sim.objects import random_urdfs
    >>> with Scene(seed=1) as scene:
    ...     obj = scene.add_object(random_urdfs("700")[0])
    ...     round(scene.lowest_point_z(obj.body_id), 2) >= 0.0
    True
    """

    def __init__(self, *, seed: int = 0, physics: Physics | None = None, gui: bool = False,
                 table_size: tuple[float, float] = (1.2, 1.2)) -> None:
        self.physics = physics if physics is not None else Physics()
        self.rng = np.random.default_rng(seed)
        self.client_id: int = p.connect(p.GUI if gui else p.DIRECT)
        if self.client_id < 0:
            raise RuntimeError("PyBullet: could not connect a physics client")
        cid = self.client_id
        ph = self.physics
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -ph.gravity, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=ph.time_step_s,
            numSolverIterations=ph.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        half = [table_size[0] / 2, table_size[1] / 2, 0.025]
        self.table_id: int = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=p.createCollisionShape(
                p.GEOM_BOX, halfExtents=half, physicsClientId=cid),
            baseVisualShapeIndex=p.createVisualShape(
                p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.5, 0.45, 1.0],
                physicsClientId=cid),
            basePosition=[0.0, 0.0, TABLE_TOP_Z - half[2]],
            physicsClientId=cid,
        )
        p.changeDynamics(self.table_id, -1, lateralFriction=ph.table_friction,
                         rollingFriction=ph.table_rolling_friction,
                         spinningFriction=ph.table_rolling_friction, physicsClientId=cid)
        self.objects: dict[int, SceneObject] = {}

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client_id >= 0:
            p.disconnect(physicsClientId=self.client_id)
            self.client_id = -1

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- objects ---------------------------------------------------------------------------

    def add_object(self, spec: ObjectSpec, *, xy: tuple[float, float] = (0.0, 0.0),
                   settle: bool = True) -> SceneObject:
        """Drop ``spec`` at ``xy`` (world, m), 1–2 cm above whatever is below it.

        The orientation is drawn from the scene's generator (uniform, or upright with a random
        turn about z, as the spec says). With ``settle`` the scene then settles.
        """
        rng = self.rng
        if spec.placement is Placement.UPRIGHT:
            yaw = float(rng.uniform(-np.pi, np.pi))
            rest = np.array(p.getMatrixFromQuaternion(
                p.getQuaternionFromEuler(spec.rest_rpy))).reshape(3, 3)
            c, s = np.cos(yaw), np.sin(yaw)
            rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rest
        else:
            rotation = random_rotation(rng)
        body_id, points = self._build(spec)
        mass = self._set_mass(body_id, points)
        rotated = points @ rotation.T
        lo, hi = rotated.min(axis=0), rotated.max(axis=0)
        support = self._support_height(np.asarray(xy) + lo[:2], np.asarray(xy) + hi[:2])
        gap = float(rng.uniform(*self.physics.drop_height))
        pose = np.eye(4)
        pose[:3, :3] = rotation
        pose[:3, 3] = [xy[0], xy[1], support + gap - lo[2]]
        position, quaternion = position_quaternion_from_matrix(pose)
        p.resetBasePositionAndOrientation(body_id, position, quaternion,
                                          physicsClientId=self.client_id)
        obj = SceneObject(body_id, spec, mass, points)
        self.objects[body_id] = obj
        if settle:
            self.settle()
        return obj

    def remove_object(self, body_id: int) -> None:
        """Take an object out of the scene (a cleared object, in clutter clearing)."""
        if body_id not in self.objects:
            raise KeyError(f"body_id: no object {body_id} in this scene")
        del self.objects[body_id]
        p.removeBody(body_id, physicsClientId=self.client_id)

    @property
    def object_ids(self) -> list[int]:
        """Body ids of the objects, in the order they were added."""
        return list(self.objects)

    def _build(self, spec: ObjectSpec) -> tuple[int, FloatArray]:
        cid = self.client_id
        friction = self.physics.object_friction
        if spec.urdf is not None:
            shapes = build_urdf_object(cid, spec.urdf, scaling=spec.global_scaling)
            centroid = hull_mass_properties(shapes.points_in_link).centroid
            body_id = p.createMultiBody(
                baseMass=0.1, baseCollisionShapeIndex=shapes.collision,
                baseVisualShapeIndex=shapes.visual, basePosition=[0.0, 0.0, 1.0],
                baseInertialFramePosition=centroid.tolist(), physicsClientId=cid)
            points = shapes.points_in_link - centroid
        elif spec.primitive is not None:
            colour = [*self.rng.uniform(0.2, 0.9, size=3).tolist(), 1.0]
            body_id, points = _build_primitive(cid, spec.primitive, colour)
        else:
            raise ValueError(f"spec {spec.name!r}: neither a urdf nor a primitive")
        p.changeDynamics(body_id, -1, lateralFriction=friction, rollingFriction=0.0,
                         spinningFriction=0.0, physicsClientId=cid)
        return body_id, points

    def _set_mass(self, body_id: int, points_in_body: FloatArray) -> float:
        ph = self.physics
        props = hull_mass_properties(points_in_body)
        mass = max(ph.min_object_mass, ph.object_density * props.volume)
        if props.volume > 0.0:
            inertia = np.diag(props.inertia_about_origin) * (mass / props.volume)
        else:
            inertia = np.full(3, mass * 1e-4)
        p.changeDynamics(body_id, -1, mass=mass, localInertiaDiagonal=inertia.tolist(),
                         physicsClientId=self.client_id)
        return float(mass)

    def _support_height(self, lo_xy: FloatArray, hi_xy: FloatArray) -> float:
        top = TABLE_TOP_Z
        for body_id in self.objects:
            a_lo, a_hi = p.getAABB(body_id, physicsClientId=self.client_id)
            if (a_lo[0] <= hi_xy[0] and lo_xy[0] <= a_hi[0]
                    and a_lo[1] <= hi_xy[1] and lo_xy[1] <= a_hi[1]):
                top = max(top, a_hi[2])
        return top

    # -- physics ---------------------------------------------------------------------------

    def step(self, steps: int = 1) -> None:
        """Advance the simulation ``steps`` fixed time steps."""
        for _ in range(steps):
            p.stepSimulation(physicsClientId=self.client_id)

    def settle(self, *, max_time_s: float | None = None, linear_tol: float = 0.002,
               angular_tol: float = 0.02) -> float:
        """Step until every object rests (or ``max_time_s``, default 4 s), then zero velocities.

        Returns the simulated time it took (s).
        """
        limit = self.physics.settle_time_s if max_time_s is None else max_time_s
        dt = self.physics.time_step_s
        check_every = max(1, round(0.05 / dt))
        steps = 0
        while steps * dt < limit:
            self.step(check_every)
            steps += check_every
            if steps * dt >= 0.1 and self._at_rest(linear_tol, angular_tol):
                break
        for body_id in self.objects:
            p.resetBaseVelocity(body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                physicsClientId=self.client_id)
        return steps * dt

    def _at_rest(self, linear_tol: float, angular_tol: float) -> bool:
        for body_id in self.objects:
            linear, angular = p.getBaseVelocity(body_id, physicsClientId=self.client_id)
            if np.linalg.norm(linear) > linear_tol or np.linalg.norm(angular) > angular_tol:
                return False
        return True

    # -- queries ---------------------------------------------------------------------------

    def world_from_object(self, body_id: int) -> FloatArray:
        """4×4 pose of an object's body (centre of mass) frame in the world."""
        position, quaternion = p.getBasePositionAndOrientation(
            body_id, physicsClientId=self.client_id)
        return matrix_from_position_quaternion(position, quaternion)

    def points_in_world(self, body_id: int) -> FloatArray:
        """The object's collision vertices in the world frame (N×3)."""
        return transform_points(self.world_from_object(body_id),
                                self.objects[body_id].points_in_body)

    def lowest_point_z(self, body_id: int) -> float:
        """World height of the object's lowest collision vertex (not its AABB)."""
        return float(self.points_in_world(body_id)[:, 2].min())

    def on_table(self, body_id: int, *, tolerance: float = 0.01) -> bool:
        """Whether the object rests on the table (not fallen off it)."""
        return self.lowest_point_z(body_id) > TABLE_TOP_Z - tolerance

    def snapshot(self) -> dict[int, FloatArray]:
        """Poses of all objects, for comparing runs (body id → 4×4)."""
        return {body_id: self.world_from_object(body_id) for body_id in self.objects}


def _build_primitive(client_id: int, prim: Primitive,
                     colour: Sequence[float]) -> tuple[int, FloatArray]:
    cid = client_id
    a, b, c = prim.size
    if prim.kind in (PrimitiveKind.BOX, PrimitiveKind.PLATE):
        half = [a / 2, b / 2, c / 2]
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=colour,
                                     physicsClientId=cid)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        points = corners * np.asarray(half)
    elif prim.kind is PrimitiveKind.CYLINDER:
        collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=a, height=b,
                                           physicsClientId=cid)
        visual = p.createVisualShape(p.GEOM_CYLINDER, radius=a, length=b, rgbaColor=colour,
                                     physicsClientId=cid)
        points = cylinder_points(a, b)
    elif prim.kind is PrimitiveKind.SPHERE:
        collision = p.createCollisionShape(p.GEOM_SPHERE, radius=a, physicsClientId=cid)
        visual = p.createVisualShape(p.GEOM_SPHERE, radius=a, rgbaColor=colour,
                                     physicsClientId=cid)
        points = fibonacci_sphere(400, a)
    else:  # ring: capsules along the chords of a circle of radius a, tube radius b
        k = _RING_SEGMENTS
        angles = 2.0 * np.pi * np.arange(k) / k
        chord = 2.0 * a * np.sin(np.pi / k)
        centre = a * np.cos(np.pi / k)
        positions = [[centre * np.cos(t), centre * np.sin(t), 0.0] for t in angles]
        orientations = [p.getQuaternionFromEuler([np.pi / 2, 0.0, t]) for t in angles]
        collision = p.createCollisionShapeArray(
            [p.GEOM_CAPSULE] * k, radii=[b] * k, lengths=[chord] * k,
            collisionFramePositions=positions, collisionFrameOrientations=orientations,
            physicsClientId=cid)
        visual = p.createVisualShapeArray(
            [p.GEOM_CAPSULE] * k, radii=[b] * k, lengths=[chord] * k,
            visualFramePositions=positions, visualFrameOrientations=orientations,
            rgbaColors=[list(colour)] * k, physicsClientId=cid)
        theta, phi = np.meshgrid(np.linspace(0, 2 * np.pi, 48, endpoint=False),
                                 np.linspace(0, 2 * np.pi, 16, endpoint=False))
        radial = a + b * np.cos(phi)
        points = np.stack([radial * np.cos(theta), radial * np.sin(theta), b * np.sin(phi)],
                          axis=-1).reshape(-1, 3)
    body_id = p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=collision,
                                baseVisualShapeIndex=visual, basePosition=[0.0, 0.0, 1.0],
                                physicsClientId=cid)
    return body_id, np.asarray(points, dtype=np.float64)


def make_scene(specs: Sequence[ObjectSpec], *, seed: int = 0, count: int = 1,
               area: float = 0.3, physics: Physics | None = None, gui: bool = False) -> Scene:
    """A scene of ``count`` objects drawn (without replacement) from ``specs`` by ``seed``.

    One object is dropped at the scene centre; clutter is dropped one by one at uniform
    positions in an ``area`` × ``area`` square (m) around it, each settling before the next.
    Objects that end up off the table are removed. Close the scene (or use it in ``with``).
    """
    if count < 1:
        raise ValueError(f"count: expected at least 1 object, got {count}")
    if count > len(specs):
        raise ValueError(f"count: {count} objects asked of a set of {len(specs)}")
    scene = Scene(seed=seed, physics=physics, gui=gui)
    chosen = scene.rng.choice(len(specs), size=count, replace=False)
    for index in chosen:
        xy = (0.0, 0.0)
        if count > 1:
            x, y = scene.rng.uniform(-area / 2, area / 2, size=2)
            xy = (float(x), float(y))
        scene.add_object(specs[int(index)], xy=xy)
    for body_id in list(scene.objects):
        if not scene.on_table(body_id):
            scene.remove_object(body_id)
    return scene
