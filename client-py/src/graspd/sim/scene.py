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

import enum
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
    "PACKED_CLEARANCE",
    "PILE_WALL_HEIGHT",
    "TABLE_TOP_Z",
    "Physics",
    "Scene",
    "SceneObject",
    "SceneStyle",
    "make_scene",
    "release_pile",
]

FloatArray = npt.NDArray[np.float64]

TABLE_TOP_Z = 0.0
"""Height of the table's top face in the world frame (m)."""

_RING_SEGMENTS = 12
# A PyBullet compound holds at most 16 shapes (MAX_COMPOUND_COLLISION_SHAPES; a 17th crashes
# the process): a cup is 10 wall boxes, its bottom and 4 handle capsules.
_CUP_SEGMENTS = 10
_HANDLE_SEGMENTS = 4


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
        self.walls: list[int] = []
        """Static walls on the table (the pile style's box while it stands)."""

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

    def orientation(self, spec: ObjectSpec, placement: Placement | None = None) -> FloatArray:
        """A rotation drawn from the scene's generator: uniform for :attr:`Placement.RANDOM`, the
        spec's rest orientation turned about the vertical for :attr:`Placement.UPRIGHT`.

        ``placement`` overrides the spec's own (the pile style drops everything at random, the
        packed style stands everything upright).
        """
        how = spec.placement if placement is None else placement
        if how is Placement.UPRIGHT:
            yaw = float(self.rng.uniform(-np.pi, np.pi))
            rest: FloatArray = np.array(p.getMatrixFromQuaternion(
                p.getQuaternionFromEuler(spec.rest_rpy)), dtype=np.float64).reshape(3, 3)
            c, s = np.cos(yaw), np.sin(yaw)
            turn: FloatArray = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            return turn @ rest
        return random_rotation(self.rng)

    def add_object(self, spec: ObjectSpec, *, xy: tuple[float, float] = (0.0, 0.0),
                   settle: bool = True, placement: Placement | None = None) -> SceneObject:
        """Drop ``spec`` at ``xy`` (world, m), 1–2 cm above whatever is below it.

        The orientation is drawn from the scene's generator (uniform, or upright with a random
        turn about z, as the spec says or ``placement`` overrides). With ``settle`` the scene
        then settles.
        """
        rotation = self.orientation(spec, placement)
        body_id, points, mass = self._new_body(spec)
        lo, hi = _extent(points, rotation)
        centre = np.asarray(xy, dtype=np.float64)
        support = self._support_height(centre + lo[:2], centre + hi[:2])
        return self._drop(spec, body_id, points, mass, rotation, xy, support, settle=settle)

    def add_object_within(self, spec: ObjectSpec, half: float, *,
                          placement: Placement | None = None,
                          settle: bool = True) -> SceneObject:
        """Drop ``spec`` at a uniform position that keeps its footprint inside the square
        ``|x|, |y| <= half`` (centred if it does not fit), 1–2 cm above whatever is below it."""
        rotation = self.orientation(spec, placement)
        body_id, points, mass = self._new_body(spec)
        lo, hi = _extent(points, rotation)
        xy = _position_within(self.rng, lo[:2], hi[:2], half)
        centre = np.asarray(xy)
        support = self._support_height(centre + lo[:2], centre + hi[:2])
        return self._drop(spec, body_id, points, mass, rotation, xy, support, settle=settle)

    def add_object_apart(self, spec: ObjectSpec, half: float, *, clearance: float = 0.01,
                         tries: int = 50, placement: Placement | None = Placement.UPRIGHT,
                         ) -> SceneObject | None:
        """Stand ``spec`` on the table, its centre in ``|x|, |y| <= half``, at least ``clearance``
        (m) from every other object, drop it from 1–2 cm and let it settle.

        Positions are drawn uniformly until one is clear, at most ``tries`` times. Returns
        ``None``, and leaves the scene without it, when no position was clear or the object
        touches another once it has settled.
        """
        rotation = self.orientation(spec, placement)
        body_id, points, mass = self._new_body(spec)
        lo, _ = _extent(points, rotation)
        gap = float(self.rng.uniform(*self.physics.drop_height))
        for _ in range(tries):
            x, y = self.rng.uniform(-half, half, size=2)
            xy = (float(x), float(y))
            self._pose(body_id, rotation, lo, xy, TABLE_TOP_Z + gap)
            if not any(self._near(body_id, other, clearance) for other in self.objects):
                break
        else:
            p.removeBody(body_id, physicsClientId=self.client_id)
            return None
        obj = SceneObject(body_id, spec, mass, points)
        self.objects[body_id] = obj
        self.settle()
        if self.touching(body_id):
            self.remove_object(body_id)
            return None
        return obj

    def _new_body(self, spec: ObjectSpec) -> tuple[int, FloatArray, float]:
        body_id, points = self._build(spec)
        return body_id, points, self._set_mass(body_id, points)

    def _pose(self, body_id: int, rotation: FloatArray, lo: FloatArray,
              xy: tuple[float, float], bottom_z: float) -> None:
        """Put a body with ``rotation`` at ``xy``, its lowest point (``lo[2]``) at ``bottom_z``."""
        pose = np.eye(4)
        pose[:3, :3] = rotation
        pose[:3, 3] = [xy[0], xy[1], bottom_z - lo[2]]
        position, quaternion = position_quaternion_from_matrix(pose)
        p.resetBasePositionAndOrientation(body_id, position, quaternion,
                                          physicsClientId=self.client_id)

    def _drop(self, spec: ObjectSpec, body_id: int, points: FloatArray, mass: float,
              rotation: FloatArray, xy: tuple[float, float], support: float, *,
              settle: bool) -> SceneObject:
        gap = float(self.rng.uniform(*self.physics.drop_height))
        lo = (points @ rotation.T).min(axis=0)
        self._pose(body_id, rotation, lo, xy, support + gap)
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

    def add_walls(self, inner: float, *, height: float = 0.25, thickness: float = 0.01) -> None:
        """A bottomless square box on the table, ``inner`` × ``inner`` (m) inside, centred on
        the origin: four static walls, listed in :attr:`walls` (the pile style's box)."""
        cid = self.client_id
        half_inner = inner / 2
        centre = half_inner + thickness / 2
        for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)):
            half = [thickness / 2, half_inner + thickness, height / 2]
            position = [0.0, 0.0, TABLE_TOP_Z + height / 2]
            if axis == 1:
                half[0], half[1] = half[1], half[0]
            position[axis] = sign * centre
            wall = p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=half, physicsClientId=cid),
                basePosition=position, physicsClientId=cid)
            p.changeDynamics(wall, -1, lateralFriction=self.physics.table_friction,
                             physicsClientId=cid)
            self.walls.append(wall)

    def remove_walls(self) -> None:
        """Take the walls of :meth:`add_walls` away (the objects are then free to spill)."""
        for wall in self.walls:
            p.removeBody(wall, physicsClientId=self.client_id)
        self.walls.clear()

    def touching(self, body_id: int, *, distance: float = 0.002) -> bool:
        """Whether another object is within ``distance`` (m) of this one (or in contact)."""
        return any(self._near(body_id, other, distance)
                   for other in self.objects if other != body_id)

    def _near(self, a: int, b: int, distance: float) -> bool:
        return bool(p.getClosestPoints(a, b, distance, physicsClientId=self.client_id))

    def strays(self, *, within: float | None = None) -> list[int]:
        """Objects off the table, and with ``within`` those whose centre left the square
        ``|x|, |y| <= within`` (m)."""
        out = []
        for body_id in self.objects:
            if not self.on_table(body_id):
                out.append(body_id)
            elif within is not None:
                x, y = self.world_from_object(body_id)[:2, 3]
                if max(abs(x), abs(y)) > within:
                    out.append(body_id)
        return out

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
    elif prim.kind is PrimitiveKind.CUP:
        collision, visual, points = _cup_shapes(cid, prim, colour)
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


def _cup_shapes(cid: int, prim: Primitive, colour: Sequence[float]) -> tuple[int, int, FloatArray]:
    """A cup's compound shape: wall boxes on a circle, a bottom disc, and the handle's capsules
    along a half circle in the x-z plane; and points of its outer surface (for hull and mass)."""
    radius, height, wall = prim.size
    k = _CUP_SEGMENTS
    angles = 2.0 * np.pi * np.arange(k) / k
    middle = radius - wall / 2
    # The boxes' outer faces are the sides of the 10-gon around the outer circle, so
    # neighbours meet at its corners and the wall is closed.
    half_wall = [wall / 2, radius * np.tan(np.pi / k), height / 2]
    kinds = [p.GEOM_BOX] * k + [p.GEOM_CYLINDER]
    half_extents = [half_wall] * k + [[0.0, 0.0, 0.0]]
    radii = [0.0] * k + [radius - wall / 2]
    lengths = [0.0] * k + [wall]
    positions = [[middle * np.cos(t), middle * np.sin(t), 0.0] for t in angles]
    positions.append([0.0, 0.0, -height / 2 + wall / 2])
    orientations = [p.getQuaternionFromEuler([0.0, 0.0, t]) for t in angles] + [[0, 0, 0, 1]]
    handle_points = np.zeros((0, 3))
    if prim.handle:
        # A half ring on the wall's +x side: radius a third of the height, tube 3.8-5 mm.
        loop = height / 3
        tube = min(0.005, 0.6 * wall + 0.002)
        centre_x = radius
        m = _HANDLE_SEGMENTS
        chord = 2.0 * loop * np.sin(np.pi / (2 * m))
        for j in range(m):
            phi = -np.pi / 2 + np.pi * (j + 0.5) / m
            kinds.append(p.GEOM_CAPSULE)
            half_extents.append([0.0, 0.0, 0.0])
            radii.append(tube)
            lengths.append(chord)
            positions.append([centre_x + loop * np.cos(phi) * np.cos(np.pi / (2 * m)), 0.0,
                              loop * np.sin(phi) * np.cos(np.pi / (2 * m))])
            # The capsule's axis (z) along the tangent of the half circle at phi.
            orientations.append(p.getQuaternionFromEuler([0.0, -phi, 0.0]))
        t = np.linspace(-np.pi / 2, np.pi / 2, 24)
        handle_points = np.stack([centre_x + (loop + tube) * np.cos(t), np.zeros_like(t),
                                  (loop + tube) * np.sin(t)], axis=-1)
    count = len(kinds)
    collision = p.createCollisionShapeArray(
        kinds, radii=radii, halfExtents=half_extents, lengths=lengths,
        collisionFramePositions=positions, collisionFrameOrientations=orientations,
        physicsClientId=cid)
    visual = p.createVisualShapeArray(
        kinds, radii=radii, halfExtents=half_extents, lengths=lengths,
        visualFramePositions=positions, visualFrameOrientations=orientations,
        rgbaColors=[list(colour)] * count, physicsClientId=cid)
    points = np.vstack([cylinder_points(radius, height), handle_points])
    return collision, visual, np.asarray(points, dtype=np.float64)


def _extent(points: FloatArray, rotation: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Lowest and highest corner of the rotated points' axis-aligned box (about the centre)."""
    rotated = points @ rotation.T
    return rotated.min(axis=0), rotated.max(axis=0)


def _position_within(rng: np.random.Generator, lo: FloatArray, hi: FloatArray,
                     half: float) -> tuple[float, float]:
    """A uniform centre that keeps the footprint [centre + lo, centre + hi] inside
    ``|x|, |y| <= half`` (per axis: centred where the footprint is wider than the square)."""
    xy = []
    for axis in range(2):
        low, high = -half - lo[axis], half - hi[axis]
        if high > low:
            xy.append(float(rng.uniform(low, high)))
        else:
            xy.append(float(-(lo[axis] + hi[axis]) / 2))
    return (xy[0], xy[1])


class SceneStyle(enum.StrEnum):
    """How :func:`make_scene` arranges its objects.

    ``DROP`` (our headline): one object at the centre, the others dropped one by one at uniform
    positions in the area, each in the spec's own placement. ``PILE`` (the field's pile):
    objects at random orientations dropped into a bottomless box of ``box`` × ``box`` on the
    table, which is then removed, so they spill and lean on each other. ``PACKED`` (the field's
    packed): objects upright at a random yaw, centres inside the ``box`` square, placed so that
    none touch another.
    """

    DROP = "drop"
    PILE = "pile"
    PACKED = "packed"


PILE_WALL_HEIGHT = 0.25
"""Height of the pile style's box (m): above any pile of the protocol's objects."""
PACKED_CLEARANCE = 0.01
"""Gap (m) the packed style keeps between an object being placed and every other object."""


def make_scene(specs: Sequence[ObjectSpec], *, seed: int = 0, count: int = 1,
               area: float = 0.3, physics: Physics | None = None, gui: bool = False,
               style: SceneStyle | str = SceneStyle.DROP, box: float = 0.2,
               keep_within: float = 0.25, release: bool = True) -> Scene:
    """A scene of ``count`` objects drawn (without replacement) from ``specs`` by ``seed``.

    ``style`` (see :class:`SceneStyle`) says how they are arranged. ``drop``: one object is
    dropped at the scene centre; clutter is dropped one by one at uniform positions in an
    ``area`` × ``area`` square (m) around it, each settling before the next; objects that end up
    off the table are removed.

    ``pile``: each object, at a uniform random orientation, is dropped at a uniform position
    that keeps its footprint inside the ``box`` × ``box`` walls, and settles before the next;
    then the walls go (:func:`release_pile`, unless ``release`` is false: the walls then stay
    until the caller releases them) and the pile settles for up to 4 s. Objects off the table
    or whose centre left ``|x|, |y| <= keep_within`` are removed (as the field removes objects
    outside its workspace).

    ``packed``: objects are stood upright (the spec's rest orientation, a random turn about the
    vertical) with their centre inside the ``box`` square and at least 1 cm from every other
    object, dropped from 1–2 cm and settled; one that finds no clear place in 50 draws, or
    touches another once settled, is taken out and the next spec of the seeded order is tried
    (at most ``4 · count`` specs in all), so the scene may hold fewer than ``count``. No two
    objects of the finished scene are within 2 mm of each other.

    Close the scene (or use it in ``with``).
    """
    if count < 1:
        raise ValueError(f"count: expected at least 1 object, got {count}")
    if count > len(specs):
        raise ValueError(f"count: {count} objects asked of a set of {len(specs)}")
    style = SceneStyle(style)
    scene = Scene(seed=seed, physics=physics, gui=gui)
    try:
        if style is SceneStyle.PILE:
            _pile(scene, specs, count, box)
            if release:
                release_pile(scene, keep_within=keep_within)
        elif style is SceneStyle.PACKED:
            _packed(scene, specs, count, box)
            for body_id in scene.strays(within=keep_within):
                scene.remove_object(body_id)
        else:
            _drop_clutter(scene, specs, count, area)
    except BaseException:
        scene.close()
        raise
    return scene


def _drop_clutter(scene: Scene, specs: Sequence[ObjectSpec], count: int, area: float) -> None:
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


def _pile(scene: Scene, specs: Sequence[ObjectSpec], count: int, box: float) -> None:
    scene.add_walls(box, height=PILE_WALL_HEIGHT)
    chosen = scene.rng.choice(len(specs), size=count, replace=False)
    for index in chosen:
        scene.add_object_within(specs[int(index)], box / 2, placement=Placement.RANDOM)


def release_pile(scene: Scene, *, keep_within: float | None = 0.25) -> None:
    """Remove the pile's walls, let the objects spill and settle (up to 4 s), then remove the
    objects off the table or, with ``keep_within``, whose centre left ``|x|, |y| <=
    keep_within``."""
    scene.remove_walls()
    scene.settle()
    for body_id in scene.strays(within=keep_within):
        scene.remove_object(body_id)


def _packed(scene: Scene, specs: Sequence[ObjectSpec], count: int, box: float) -> None:
    order = scene.rng.permutation(len(specs))[: 4 * count]
    for index in order:
        if len(scene.objects) >= count:
            break
        scene.add_object_apart(specs[int(index)], box / 2, clearance=PACKED_CLEARANCE,
                               placement=Placement.UPRIGHT)
    # An object that rolled into a neighbour was taken out as it settled; one it pushed into a
    # third goes here, so that in the end no two touch.
    for body_id in list(scene.objects):
        if scene.touching(body_id):
            scene.remove_object(body_id)
