"""Simulation: scenes, the simulated D435, the Franka Hand and grasp trials (PyBullet)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from graspd.sim._geometry import hull_mass_properties, random_rotation  # noqa: E402
from graspd.sim.camera import (  # noqa: E402
    D435,
    FIELD_DEPTH_SCALE_SIGMA,
    D435Options,
    SimulatedD435,
    depth_scale_factor,
    look_at,
    sample_camera_pose,
)
from graspd.sim.frames import load_frame, main, save_frame  # noqa: E402
from graspd.sim.hand import (  # noqa: E402
    FINGER_JOINTS,
    HAND_TCP_Z,
    FrankaHand,
    hand_urdf,
    tcp_of_grasp,
    world_from_hand_of_grasp,
    world_from_hand_of_tcp,
)
from graspd.sim.objects import (  # noqa: E402
    HARD_KINDS,
    ObjectSet,
    ObjectSpec,
    Placement,
    Primitive,
    PrimitiveKind,
    cups,
    data_path,
    hard_set,
    named_set,
    object_specs,
    parse_index_range,
    random_urdfs,
)
from graspd.sim.scene import (  # noqa: E402
    PILE_WALL_HEIGHT,
    TABLE_TOP_Z,
    Scene,
    SceneStyle,
    make_scene,
    release_pile,
)
from graspd.sim.trial import Failure, run_grasp_trial  # noqa: E402


def _box(size: float, name: str = "box") -> ObjectSpec:
    return ObjectSpec(name, ObjectSet.HARD, primitive=Primitive(PrimitiveKind.BOX, (size,) * 3),
                      placement=Placement.UPRIGHT)


def _top_down_grasp(centre: np.ndarray, yaw: float) -> np.ndarray:
    """Grasp frame approaching straight down, closing along the horizontal direction ``yaw``."""
    g = np.eye(4)
    g[:3, 0] = [0.0, 0.0, -1.0]
    g[:3, 1] = [np.cos(yaw), np.sin(yaw), 0.0]
    g[:3, 2] = np.cross(g[:3, 0], g[:3, 1])
    g[:3, 3] = centre
    return g


def _ray_depth(client_id: int, world_from_camera: np.ndarray, u: np.ndarray,
               v: np.ndarray) -> np.ndarray:
    """z-depth along the textbook pinhole rays through (u, v) by ``rayTestBatch`` (NaN: miss)."""
    k = D435
    rotation, origin = world_from_camera[:3, :3], world_from_camera[:3, 3]
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=1)
    length = 6.0
    ends = origin + (rays * length) @ rotation.T
    out = []
    for i in range(0, len(ends), 5000):
        chunk = ends[i : i + 5000]
        hits = p.rayTestBatch([origin.tolist()] * len(chunk), chunk.tolist(),
                              physicsClientId=client_id)
        out += [h[2] * length if h[0] >= 0 else np.nan for h in hits]
    return np.asarray(out)


# -- objects and scenes ----------------------------------------------------------------------


def test_index_ranges_and_sets() -> None:
    assert parse_index_range("700-702,5") == [700, 701, 702, 5]
    with pytest.raises(ValueError, match="index range"):
        parse_index_range("seven")
    specs = random_urdfs("700-999")
    assert len(specs) == 300
    assert all(s.urdf is not None and s.urdf.exists() for s in specs)
    assert {s.name for s in named_set()} == {"duck", "teddy", "mug", "soccerball", "lego",
                                             "jenga"}
    assert all(s.urdf is not None and s.urdf.exists() for s in named_set())
    assert hard_set(seed=4, count=20) == hard_set(seed=4, count=20)
    assert hard_set(seed=4, count=20) != hard_set(seed=5, count=20)
    kinds = {s.primitive.kind for s in hard_set(seed=0, count=10) if s.primitive}
    assert kinds == set(HARD_KINDS)  # the hard set is the protocol's: no cups in it
    assert hard_set(seed=0, count=5)[4].primitive.kind is PrimitiveKind.RING
    assert len(object_specs("0-9+hard+named", hard_count=5)) == 10 + 5 + 6
    assert object_specs("cups", seed=3, hard_count=4) == cups(seed=3, count=4)


def test_hull_mass_properties_of_a_box() -> None:
    rng = np.random.default_rng(0)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-2, 2) for z in (-3, 3)], float)
    inside = rng.uniform(-0.9, 0.9, size=(200, 3))
    rotation = random_rotation(rng)
    props = hull_mass_properties(np.vstack([corners, inside]) @ rotation.T)
    assert props.volume == pytest.approx(48.0)
    np.testing.assert_allclose(props.centroid, 0.0, atol=1e-12)
    inertia = rotation.T @ props.inertia_about_origin @ rotation
    np.testing.assert_allclose(inertia, np.diag([16 + 36, 4 + 36, 4 + 16]) * 48 / 12, atol=1e-9)


def test_scenes_are_deterministic_for_a_seed() -> None:
    specs = random_urdfs("0-699") + hard_set(seed=0, count=50)
    poses = []
    for seed in (3, 3, 4):
        with make_scene(specs, seed=seed, count=5) as scene:
            names = [scene.objects[b].name for b in scene.object_ids]
            poses.append((names, [scene.world_from_object(b) for b in scene.object_ids]))
            for body_id in scene.object_ids:
                xy = scene.world_from_object(body_id)[:2, 3]
                assert np.all(np.abs(xy) < 0.3)
                assert scene.lowest_point_z(body_id) == pytest.approx(TABLE_TOP_Z, abs=0.08)
    assert poses[0][0] == poses[1][0]
    for a, b in zip(poses[0][1], poses[1][1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert poses[0][0] != poses[2][0]


def test_scenes_coexist_and_objects_can_be_removed() -> None:
    with Scene(seed=0) as one, Scene(seed=0) as two:
        assert one.client_id != two.client_id
        a = one.add_object(_box(0.07))
        two.add_object(_box(0.04))
        assert len(one.objects) == len(two.objects) == 1
        assert a.mass == pytest.approx(500 * 0.07**3)  # 0.1715 kg from the hull volume
        assert two.objects[two.object_ids[0]].mass == pytest.approx(0.05)  # the floor
        info = p.getDynamicsInfo(a.body_id, -1, physicsClientId=one.client_id)
        assert info[0] == pytest.approx(a.mass)
        assert info[1] == pytest.approx(1.0)  # object friction; × 0.5 at the fingers
        # at rest on the table; velocities zeroed
        assert one.lowest_point_z(a.body_id) == pytest.approx(TABLE_TOP_Z, abs=2e-3)
        linear, angular = p.getBaseVelocity(a.body_id, physicsClientId=one.client_id)
        assert np.allclose(linear, 0.0)
        assert np.allclose(angular, 0.0)
        one.remove_object(a.body_id)
        assert one.object_ids == []
        with pytest.raises(KeyError):
            one.remove_object(a.body_id)


def test_drop_scenes_are_as_they_were() -> None:
    """Our headline style (``drop``, the default) builds the same scene for a seed as before the
    pile and packed styles came: values recorded from the code before that change."""
    specs = random_urdfs("700-999") + hard_set(seed=7, count=100)
    for style in (None, SceneStyle.DROP, "drop"):
        kwargs = {} if style is None else {"style": style}
        with make_scene(specs, seed=1234, count=5, **kwargs) as scene:
            names = [scene.objects[b].name for b in scene.object_ids]
            assert names == ["hard/096-cylinder-standing", "hard/093-plate", "random_urdfs/851",
                             "hard/087-sphere", "random_urdfs/768"]
            positions = [scene.world_from_object(b)[:3, 3] for b in scene.object_ids]
            np.testing.assert_allclose(positions, [
                [-0.114573, -0.077473, 0.043733], [0.109086, 0.109127, 0.004509],
                [0.111119, -0.131958, 0.064012], [-0.018315, 0.009779, 0.029794],
                [-0.094391, 0.132865, 0.034067]], atol=2e-6)
            assert scene.walls == []
            frame = SimulatedD435(scene.client_id).capture(
                sample_camera_pose(np.random.default_rng(5)), seed=9)
            # The default D435 model (no depth-scale factor): the same noisy frame as before.
            assert frame.depth_scale == 1.0
            assert int(frame.valid.sum()) == 275697
            assert int(frame.depth_mm.astype(np.int64).sum()) == 184212552


def _footprint(scene: Scene, body_id: int) -> np.ndarray:
    """max |x|, |y| of the object's collision vertices."""
    return np.abs(scene.points_in_world(body_id)[:, :2]).max(axis=0)


def test_pile_scenes_fill_a_box_that_is_then_removed() -> None:
    specs = random_urdfs("700-999") + hard_set(seed=7, count=100)
    spread = []
    for seed in (0, 1, 2):
        with make_scene(specs, seed=seed, count=5, style="pile", release=False) as scene:
            # Before release: four walls around a 20 × 20 cm square, every object inside it.
            assert len(scene.walls) == 4
            assert len(scene.objects) == 5
            for body_id in scene.object_ids:
                assert np.all(_footprint(scene, body_id) <= 0.1 + 3e-3), scene.objects[body_id]
                assert scene.on_table(body_id)
            for wall in scene.walls:
                lo, hi = p.getAABB(wall, physicsClientId=scene.client_id)
                assert hi[2] >= PILE_WALL_HEIGHT - 1e-3
                # the inner face of each wall lies on the square's edge
                inner = min(np.abs(lo[:2]).min(), np.abs(hi[:2]).min())
                assert inner == pytest.approx(0.1, abs=2e-3)
            before = {b: scene.world_from_object(b) for b in scene.object_ids}
            # Stacked: something rests on something else (a pile, not a layer).
            assert max(scene.lowest_point_z(b) for b in scene.object_ids) > 0.01
            walls = list(scene.walls)
            release_pile(scene)
            # After: the box is gone from the physics client, the objects spilled and rest on
            # the table, none outside the kept square.
            assert scene.walls == []
            bodies = {p.getBodyUniqueId(i, physicsClientId=scene.client_id)
                      for i in range(p.getNumBodies(physicsClientId=scene.client_id))}
            assert bodies == {scene.table_id, *scene.object_ids}
            assert not bodies & set(walls)
            for body_id in scene.object_ids:
                assert scene.on_table(body_id)
                assert np.all(np.abs(scene.world_from_object(body_id)[:2, 3]) <= 0.25)
            moved = [np.linalg.norm(scene.world_from_object(b)[:3, 3] - before[b][:3, 3])
                     for b in scene.object_ids]
            assert max(moved) > 0.005  # leaning objects fell when the walls went
            spread.append(max(_footprint(scene, b).max() for b in scene.object_ids))
    assert max(spread) > 0.1  # some object spilled beyond the box
    # The same seed builds the same pile (release included).
    with make_scene(specs, seed=0, count=5, style="pile") as one, \
            make_scene(specs, seed=0, count=5, style="pile") as two:
        assert [one.objects[b].name for b in one.object_ids] == \
            [two.objects[b].name for b in two.object_ids]
        for a, b in zip(one.object_ids, two.object_ids, strict=True):
            np.testing.assert_array_equal(one.world_from_object(a), two.world_from_object(b))


def test_pile_orientations_are_random_even_for_upright_specs() -> None:
    spec = ObjectSpec("standing", ObjectSet.HARD,
                      primitive=Primitive(PrimitiveKind.CYLINDER, (0.02, 0.08, 0.0)),
                      placement=Placement.UPRIGHT)
    with Scene(seed=3) as scene:
        tilts = [np.degrees(np.arccos(scene.orientation(spec, Placement.RANDOM)[2, 2]))
                 for _ in range(200)]
        upright = [scene.orientation(spec)[2, 2] for _ in range(20)]
    assert np.median(tilts) == pytest.approx(90.0, abs=15.0)  # uniform: median tilt 90°
    np.testing.assert_allclose(upright, 1.0, atol=1e-12)


def _min_gap(scene: Scene, a: int, b: int) -> float:
    points = p.getClosestPoints(a, b, 0.05, physicsClientId=scene.client_id)
    return min((c[8] for c in points), default=0.05)


def test_packed_scenes_stand_objects_upright_and_apart() -> None:
    # The protocol's set: five objects that do not touch, centres in the 20 × 20 cm square.
    specs = random_urdfs("700-999") + hard_set(seed=7, count=100)
    for seed in (0, 1, 2, 3):
        with make_scene(specs, seed=seed, count=5, style="packed") as scene:
            ids = scene.object_ids
            assert len(ids) == 5
            p.performCollisionDetection(physicsClientId=scene.client_id)
            for i, a in enumerate(ids):
                assert scene.on_table(a)
                assert scene.lowest_point_z(a) == pytest.approx(TABLE_TOP_Z, abs=3e-3)
                assert not scene.touching(a)
                for b in ids[i + 1 :]:
                    assert not p.getContactPoints(a, b, physicsClientId=scene.client_id)
                    assert _min_gap(scene, a, b) > 0.002
    # Upright: each object in its rest orientation, turned about the vertical only.
    shapes = [Primitive(PrimitiveKind.BOX, (0.05, 0.03, 0.07)),
              Primitive(PrimitiveKind.CYLINDER, (0.025, 0.09, 0.0)),
              Primitive(PrimitiveKind.PLATE, (0.08, 0.06, 0.006)),
              Primitive(PrimitiveKind.RING, (0.03, 0.008, 0.0)),
              Primitive(PrimitiveKind.BOX, (0.04, 0.04, 0.04))]
    upright = [ObjectSpec(f"u{i}", ObjectSet.HARD, primitive=shape)
               for i, shape in enumerate(shapes)]
    with make_scene(upright, seed=5, count=5, style=SceneStyle.PACKED) as scene:
        assert len(scene.objects) == 5
        yaws = []
        for body_id in scene.object_ids:
            rotation = scene.world_from_object(body_id)[:3, :3]
            assert rotation[2, 2] > np.cos(np.radians(2.0)), scene.objects[body_id].name
            yaws.append(np.arctan2(rotation[1, 0], rotation[0, 0]))
            assert np.all(_footprint(scene, body_id) <= 0.1 + 0.06)
        assert np.ptp(yaws) > 0.5  # random turns about the vertical


def test_cups_are_open_containers_resting_on_the_table() -> None:
    made = cups(seed=3, count=12)
    assert made == cups(seed=3, count=12) and made != cups(seed=4, count=12)
    assert {s.primitive.handle for s in made if s.primitive} == {True, False}
    standing = 0
    for spec in made[:4]:
        with Scene(seed=2) as scene:
            obj = scene.add_object(spec, placement=Placement.UPRIGHT)
            scene.settle(max_time_s=2.0)
            assert scene.lowest_point_z(obj.body_id) == pytest.approx(TABLE_TOP_Z, abs=2.5e-3)
            assert obj.mass >= 0.05
            assert spec.primitive is not None
            radius, height, wall = spec.primitive.size
            world = scene.world_from_object(obj.body_id)
            centre = world[:3, 3]
            cid = scene.client_id
            if world[2, 2] > 0.99:  # standing: a ray down the middle meets the bottom...
                standing += 1
                hit = p.rayTest([*centre[:2], 0.5], [*centre[:2], -0.1], physicsClientId=cid)[0]
                assert hit[0] == obj.body_id
                assert hit[3][2] == pytest.approx(TABLE_TOP_Z + wall, abs=2e-3)
                # ...and one down through the wall meets its rim at the cup's height.
                side = -world[:3, 0] * (radius - wall / 2)  # a wall box's middle
                rim = centre + side
                hit = p.rayTest([*rim[:2], 0.5], [*rim[:2], -0.1], physicsClientId=cid)[0]
                assert hit[0] == obj.body_id
                assert hit[3][2] == pytest.approx(TABLE_TOP_Z + height, abs=2e-3)
    assert standing >= 2


def test_every_named_and_hard_object_rests_on_the_table() -> None:
    for spec in named_set() + hard_set(seed=1, count=5):
        with Scene(seed=2) as scene:
            obj = scene.add_object(spec)
            # the lowest collision vertex touches the table (within the 1 mm hull margin)
            assert scene.lowest_point_z(obj.body_id) == pytest.approx(TABLE_TOP_Z, abs=2.5e-3)
            assert obj.mass >= 0.05


# -- camera -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def clutter() -> Scene:
    scene = make_scene(random_urdfs("0-699") + hard_set(seed=0, count=50), seed=11, count=5)
    yield scene
    scene.close()


def _rolled(world_from_camera: np.ndarray, angle: float) -> np.ndarray:
    roll = np.eye(4)
    roll[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    return world_from_camera @ roll


def test_rendered_depth_matches_ray_test_without_half_pixel_offset(clutter: Scene) -> None:
    pose = _rolled(sample_camera_pose(np.random.default_rng(5)), 0.7)
    camera = SimulatedD435(clutter.client_id)
    depth = camera.ideal_depth(pose)
    v, u = np.mgrid[0 : D435.height : 4, 0 : D435.width : 4]
    v, u = v.ravel(), u.ravel()
    keep = np.isfinite(depth[v, u])
    v, u = v[keep], u[keep]
    rendered = depth[v, u]
    errors = {}
    for du, dv in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (-0.5, 0.0), (0.0, -0.5)]:
        ray = _ray_depth(clutter.client_id, pose, u + du, v + dv)
        errors[du, dv] = np.nanmedian(np.abs(ray - rendered))
    assert errors[0.0, 0.0] < 2e-5  # micrometres: the half pixel is corrected
    assert all(e > 5 * errors[0.0, 0.0] for k, e in errors.items() if k != (0.0, 0.0))


def test_deprojected_points_agree_with_ray_test(clutter: Scene) -> None:
    pose = sample_camera_pose(np.random.default_rng(6))
    options = D435Options(noise_coefficient=0.0)
    frame = SimulatedD435(clutter.client_id, options=options).capture(pose)
    assert frame.depth_mm.shape == (480, 640)
    assert frame.depth_mm.dtype == np.uint16
    assert frame.depth_m.dtype == np.float32
    points = frame.deproject()
    v, u = np.nonzero(frame.valid)
    assert points.shape == (len(v), 3)
    assert points.dtype == np.float32
    sample = slice(None, None, 13)
    ray = _ray_depth(clutter.client_id, pose, u[sample].astype(float), v[sample].astype(float))
    rays = np.stack([(u[sample] - 320.0) / 385.0, (v[sample] - 240.0) / 385.0,
                     np.ones(len(ray))], axis=1)
    error = np.linalg.norm(points[sample] - rays * ray[:, None], axis=1)
    hit = np.isfinite(error)
    assert hit.mean() > 0.995  # a few rays graze past silhouettes
    table = (frame.segmentation[v, u] == clutter.table_id)[sample]
    assert np.median(error[hit & table]) < 0.6e-3  # the 1 mm quantisation
    # objects: their convex hulls are drawn; collision adds Bullet's ~1 mm margin around them
    assert np.median(error[hit & ~table]) < 2.5e-3
    assert np.percentile(error[hit], 99) < 5e-3  # a few mm, at depth edges only
    # and in the world frame, the table top is at z = 0
    world = frame.points_in_world()
    table = frame.segmentation[v, u] == clutter.table_id
    assert np.abs(world[table, 2] - TABLE_TOP_Z).max() < 2e-3


@pytest.fixture(scope="module")
def tower() -> tuple[Scene, int]:
    """A 10 cm tall, 5 cm wide box on the table, seen from 0.6 m straight above."""
    scene = Scene(seed=0)
    spec = ObjectSpec("tower", ObjectSet.HARD,
                      primitive=Primitive(PrimitiveKind.BOX, (0.05, 0.05, 0.1)),
                      placement=Placement.UPRIGHT)
    obj = scene.add_object(spec)
    yaw = np.eye(4)
    yaw[:3, :3] = scene.world_from_object(obj.body_id)[:3, :3]
    p.resetBasePositionAndOrientation(obj.body_id, [0, 0, 0.05], [0, 0, 0, 1],
                                      physicsClientId=scene.client_id)
    yield scene, obj.body_id
    scene.close()


def _overhead() -> np.ndarray:
    return look_at([0.0, 0.0, 0.6], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0))


def test_noise_model_and_quantisation(tower: tuple[Scene, int]) -> None:
    scene, _ = tower
    camera = SimulatedD435(scene.client_id)
    ideal = camera.ideal_depth(_overhead())
    clean = camera.capture(_overhead(), noise=False)
    valid = clean.valid
    np.testing.assert_array_equal(clean.depth_mm[valid], np.rint(ideal[valid] * 1000))
    table = valid & (np.abs(ideal - 0.6) < 1e-4)
    assert table.sum() > 100_000
    frame = camera.capture(_overhead(), seed=1)
    residual = frame.depth_m[table].astype(np.float64) - ideal[table]
    # σ(z) = 0.001·z² of Gaussian noise, then 1 mm steps (not independent at z = 600 mm exactly)
    draws = np.random.default_rng(0).normal(0.6, 0.001 * 0.6**2, size=1_000_000)
    sigma = np.std(np.rint(draws * 1000.0) / 1000.0 - 0.6)
    assert sigma == pytest.approx(0.4e-3, abs=0.05e-3)
    assert np.std(residual) == pytest.approx(sigma, rel=0.1)
    assert abs(np.mean(residual)) < 5e-5
    np.testing.assert_allclose(frame.depth_m * 1000.0, np.rint(frame.depth_m * 1000.0),
                               atol=1e-3)
    np.testing.assert_array_equal(camera.capture(_overhead(), seed=1).depth_mm, frame.depth_mm)
    assert not np.array_equal(camera.capture(_overhead(), seed=2).depth_mm, frame.depth_mm)


def test_depth_scale_factor_statistics() -> None:
    factors = np.array([depth_scale_factor(seed, 0.03) for seed in range(20_000)])
    assert abs(factors.mean() - 1.0) < 0.0015  # 7 standard errors
    assert factors.std() == pytest.approx(0.03, rel=0.03)
    assert FIELD_DEPTH_SCALE_SIGMA == 0.03
    assert depth_scale_factor(11, 0.03) == depth_scale_factor(11, 0.03)  # seeded
    assert depth_scale_factor(11, 0.0) == 1.0
    assert D435Options().depth_scale_sigma == 0.0  # off in the default model
    with pytest.raises(ValueError, match="depth_scale_sigma"):
        depth_scale_factor(0, -0.01)


def test_depth_scales_by_the_frame_factor(tower: tuple[Scene, int]) -> None:
    scene, _ = tower
    ideal = SimulatedD435(scene.client_id).ideal_depth(_overhead())
    options = D435Options(noise_coefficient=0.0, depth_scale_sigma=0.03, baseline=0.0)
    camera = SimulatedD435(scene.client_id, options=options)
    scales = []
    for seed in (1, 2, 3):
        frame = camera.capture(_overhead(), seed=seed)
        scale = frame.depth_scale
        assert scale == depth_scale_factor(seed, 0.03) != 1.0
        valid = frame.valid
        assert valid.sum() > 250_000
        np.testing.assert_array_equal(frame.depth_mm[valid], np.rint(ideal[valid] * scale * 1000))
        scales.append(scale)
    assert len(set(scales)) == 3  # one factor per frame
    # The whole cloud moves with the factor: the table 0.6 m away reads 0.6·s.
    frame = camera.capture(_overhead(), seed=1)
    table = frame.valid & (np.abs(ideal - 0.6) < 1e-4)
    assert np.median(frame.depth_m[table]) == pytest.approx(0.6 * frame.depth_scale, abs=1e-3)
    # noise=False leaves the factor out; the default model never applies one.
    assert camera.capture(_overhead(), seed=1, noise=False).depth_scale == 1.0
    assert SimulatedD435(scene.client_id).capture(_overhead(), seed=1).depth_scale == 1.0


def test_range_limits(tower: tuple[Scene, int]) -> None:
    scene, _ = tower
    ideal = SimulatedD435(scene.client_id).ideal_depth(_overhead())
    options = D435Options(min_range=0.55, max_range=0.65, baseline=0.0, noise_coefficient=0.0)
    frame = SimulatedD435(scene.client_id, options=options).capture(_overhead())
    inside = np.isfinite(ideal) & (ideal >= 0.55) & (ideal <= 0.65)
    np.testing.assert_array_equal(frame.valid, inside)
    assert not frame.valid[ideal < 0.51].any()  # the tower's top, 0.5 m away
    assert inside.any()
    assert (~inside).any()


def test_stereo_shadow_of_the_baseline(tower: tuple[Scene, int]) -> None:
    scene, tower_id = tower
    no_stereo = D435Options(baseline=0.0, noise_coefficient=0.0)
    full = SimulatedD435(scene.client_id, options=no_stereo).capture(_overhead())
    stereo = SimulatedD435(scene.client_id, options=D435Options(noise_coefficient=0.0))
    frame = stereo.capture(_overhead())
    assert full.valid.all()  # the table fills the view
    lost = full.valid & ~frame.valid
    # the band at the left the second imager (50 mm to the right) does not see: fx·b/z
    band = 385.0 * 0.05 / 0.6
    assert lost[:, : int(band) - 1].all()
    assert not lost[:, int(band) + 2 :][frame.segmentation[:, int(band) + 2 :] < 0].any()
    # the shadow: table beside the tower's left edge, b·h/(H − h) = 1 cm ≈ 6.4 px wide
    assert not lost[:, int(band) + 2 :][frame.segmentation[:, int(band) + 2 :] == tower_id].any()
    row = 240
    columns = np.flatnonzero(frame.segmentation[row] == tower_id)
    left, right = columns.min(), columns.max()
    shadow = np.flatnonzero(lost[row, int(band) + 2 :]) + int(band) + 2
    assert len(shadow) == pytest.approx(385.0 * 0.05 * 0.1 / 0.5 / 0.6, abs=1.5)
    assert shadow.max() == left - 1
    assert shadow.min() > left - 10
    assert not lost[row, right + 1 :].any()


def test_save_and_load_frames(tmp_path: Path, clutter: Scene) -> None:
    pose = sample_camera_pose(np.random.default_rng(8))
    frame = SimulatedD435(clutter.client_id).capture(pose, seed=3, rgb=True)
    assert frame.rgb is not None
    assert frame.rgb.shape == (480, 640, 3)
    back = load_frame(save_frame(tmp_path / "frame.npz", frame))
    np.testing.assert_array_equal(back.depth_mm, frame.depth_mm)
    np.testing.assert_array_equal(back.world_from_camera, frame.world_from_camera)
    assert back.intrinsics == D435
    np.testing.assert_array_equal(back.deproject(), frame.deproject())
    with np.load(tmp_path / "frame.npz") as data:
        assert data["depth_mm"].dtype == np.uint16
        np.testing.assert_array_equal(data["intrinsics"], [385.0, 385.0, 320.0, 240.0])
    out = tmp_path / "cli.npz"
    assert main(["--seed", "2", "--objects", "700-999", "--clutter", "3", "--out", str(out)]) == 0
    cli = load_frame(out)
    assert cli.valid.mean() > 0.5
    distance = np.linalg.norm(cli.world_from_camera[:3, 3])
    assert 0.5 <= distance <= 0.7
    elevation = np.degrees(np.arcsin(cli.world_from_camera[2, 3] / distance))
    assert 40.0 <= elevation <= 70.0


# -- hand and trials --------------------------------------------------------------------------


def test_hand_tcp_matches_the_urdf_geometry() -> None:
    text = hand_urdf().read_text()
    assert "mimic" not in text
    assert 'lateral_friction value="0.5"' in text
    mesh = data_path() / "franka_panda" / "meshes" / "collision" / "finger.obj"
    vertices = np.array([[float(x) for x in line.split()[1:4]]
                         for line in mesh.read_text().splitlines() if line.startswith("v ")])
    pad = vertices[vertices[:, 1] < 1e-3]  # the inner face of the finger
    joint_z = 0.0584  # panda_finger_joint1 origin
    assert joint_z + (pad[:, 2].min() + pad[:, 2].max()) / 2 == pytest.approx(HAND_TCP_Z,
                                                                              abs=1e-3)


def test_hand_closes_along_the_grasp_y_axis() -> None:
    rng = np.random.default_rng(1)
    with Scene(seed=0) as scene:
        for _ in range(3):
            grasp = np.eye(4)
            grasp[:3, :3] = random_rotation(rng)
            grasp[:3, 3] = [0.0, 0.0, 0.5]
            hand = FrankaHand(scene.client_id, world_from_hand_of_grasp(grasp), width=0.06)
            scene.step(5)
            pads = []
            for joint in FINGER_JOINTS:
                state = p.getLinkState(hand.body_id, joint, computeForwardKinematics=True,
                                       physicsClientId=scene.client_id)
                finger = np.array(state[4])
                pads.append(finger + grasp[:3, 0] * (HAND_TCP_Z - 0.0584))
            left, right = pads
            np.testing.assert_allclose((left + right) / 2, grasp[:3, 3], atol=1e-3)
            across = left - right
            assert np.linalg.norm(across) == pytest.approx(0.06, abs=1e-3)
            assert abs(across @ grasp[:3, 1]) / np.linalg.norm(across) > 0.9999
            palm = hand.world_from_hand()[:3, 3]
            assert (grasp[:3, 3] - palm) @ grasp[:3, 0] == pytest.approx(HAND_TCP_Z, abs=1e-3)
            hand.remove()


def _box_grasp(scene: Scene, body_id: int, offset: tuple[float, float, float] = (0, 0, 0),
               turn: float = 0.0) -> np.ndarray:
    """The TCP pose of a top-down grasp centred on the box (pads on its centre)."""
    pose = scene.world_from_object(body_id)
    yaw = np.arctan2(pose[1, 0], pose[0, 0]) + turn
    return tcp_of_grasp(_top_down_grasp(pose[:3, 3] + np.asarray(offset), yaw))


def test_a_tcp_pose_and_its_grasp_frame_put_the_hand_in_one_place() -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        grasp = np.eye(4)
        grasp[:3, :3] = random_rotation(rng)
        grasp[:3, 3] = rng.uniform(-0.5, 0.5, 3)
        tcp = tcp_of_grasp(grasp)
        # Tool axes: z = approach (grasp x), y = closing axis, origin on the contacts' midpoint.
        np.testing.assert_allclose(tcp[:3, 2], grasp[:3, 0], atol=1e-12)
        np.testing.assert_allclose(tcp[:3, 1], grasp[:3, 1], atol=1e-12)
        np.testing.assert_allclose(tcp[:3, 3], grasp[:3, 3], atol=1e-12)
        np.testing.assert_allclose(world_from_hand_of_tcp(tcp), world_from_hand_of_grasp(grasp),
                                   atol=1e-12)


def test_top_down_grasp_of_a_box_succeeds_and_beside_it_fails() -> None:
    with Scene(seed=0) as scene:
        box = scene.add_object(_box(0.04))
        result = run_grasp_trial(scene, _box_grasp(scene, box.body_id), 0.04)
        assert result.success, result
        assert result.failure is None
        assert result.object_id == box.body_id
        assert result.object_height > 0.18
        assert result.width == pytest.approx(0.04, abs=3e-3)
        assert p.getNumBodies(physicsClientId=scene.client_id) == 2  # hand removed
    with Scene(seed=0) as scene:
        box = scene.add_object(_box(0.04))
        result = run_grasp_trial(scene, _box_grasp(scene, box.body_id, (0.1, 0.0, 0.0)), 0.04)
        assert not result.success
        assert result.failure is Failure.EMPTY


def test_grasp_failures_touched_table_blocked_too_wide() -> None:
    with Scene(seed=0) as scene:
        box = scene.add_object(_box(0.04))
        low = _box_grasp(scene, box.body_id, (0.0, 0.0, -0.015))  # fingertips in the table
        assert run_grasp_trial(scene, low, 0.04).failure is Failure.TOUCHED_TABLE
        assert run_grasp_trial(scene, low, 0.1).failure is Failure.TOO_WIDE
    with Scene(seed=0) as scene:
        wide = scene.add_object(_box(0.1))  # wider than the opening: the fingers land on it
        result = run_grasp_trial(scene, _box_grasp(scene, wide.body_id), 0.08)
        assert result.failure is Failure.BLOCKED


@pytest.mark.slow
def test_clutter_clearing_runs() -> None:
    with make_scene(random_urdfs("0-699"), seed=2, count=5) as scene:
        for body_id in scene.object_ids:
            pose = scene.world_from_object(body_id)
            result = run_grasp_trial(scene, tcp_of_grasp(_top_down_grasp(pose[:3, 3], 0.0)),
                                     0.05)
            assert result.failure is None or isinstance(result.failure, Failure)
            if result.success:
                scene.remove_object(body_id)
            scene.settle()


def test_trials_move_as_the_plan_says() -> None:
    from types import SimpleNamespace

    from graspd.sim.trial import TrialOptions

    planned = SimpleNamespace(approach_distance=0.05, lift_distance=0.3, opening=0.07)
    options = TrialOptions.executing(planned)
    assert (options.pre_grasp_distance, options.lift_height, options.open_width) == (
        0.05, 0.3, 0.07)
    # A server that does not report the motion leaves the protocol's.
    old = TrialOptions.executing(SimpleNamespace(approach_distance=0.0, lift_distance=0.0,
                                                 opening=0.0))
    assert old == TrialOptions()
