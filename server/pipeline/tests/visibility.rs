//! Known answers of visibility: unknown space is not free space. Rendered frames of solids seen
//! from one side give no grasp whose hand sits, or comes in, where the camera could not see,
//! judged by the renderer's own noise-free ray cast ([`SyntheticScene::sees`]); an obstacle on
//! the approach refuses the grasps it stands in the way of; degenerate contacts never come back.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod common;

use graspd_grasp::metrics::MIN_CONTACT_SPAN;
use graspd_grasp::{Candidate, GraspScene, Gripper, PlanParams};
use graspd_perception::synthetic::{Primitive, SyntheticScene};
use graspd_perception::{Aabb, DepthEncoding, PerceptionParams, deproject_depth, perceive};
use graspd_pipeline::TargetSpec;
use nalgebra::{Isometry3, Point3, Vector3};

/// How deep behind the first surface on its ray a point of the hand may lie and still pass as
/// seen: the planner's margin (3 mm) and the depth noise and quantisation of the frame.
const TOLERANCE: f64 = 0.006;
/// Spacing of the points the judge checks through the hand's volume (finer than the planner's
/// face samples, and through the volume rather than on the faces: an independent check).
const JUDGE_SPACING: f64 = 0.004;
/// How far inside the hand's boxes the judge's points keep: the planner looks a point up at the
/// pixel nearest its projection, so a point within about a pixel (1.6 mm at 0.6 m) of an
/// occluding edge may pass as seen; the judge does not hold that against it.
const JUDGE_INSET: f64 = 0.002;
/// The pre-grasp stand-off of the default motion.
const APPROACH: f64 = 0.10;

/// Which boxes of the hand.
#[derive(Clone, Copy)]
enum Hand {
    /// The two fingers at the grasp.
    Fingers,
    /// Fingers and palm, swept from `APPROACH` back along the approach to the grasp.
    Swept,
    /// Fingers and palm at the grasp.
    AtGrasp,
}

/// Points through the volume of `hand`'s boxes for `candidate` (opened fully, as placed),
/// world frame.
fn hand_points(candidate: &Candidate, hand: Hand) -> Vec<Point3<f64>> {
    let gripper = Gripper::franka_hand();
    let boxes = gripper.boxes(candidate.depth, gripper.max_width, 0.0);
    let (parts, back) = match hand {
        Hand::Fingers => (boxes.fingers.to_vec(), 0.0),
        Hand::Swept => (
            vec![boxes.fingers[0], boxes.fingers[1], boxes.palm],
            APPROACH,
        ),
        Hand::AtGrasp => (vec![boxes.fingers[0], boxes.fingers[1], boxes.palm], 0.0),
    };
    let world_from_grasp: Isometry3<f64> = candidate.world_from_grasp.cast();
    let mut out = Vec::new();
    for (centre, half) in parts {
        let (centre, half) = (centre.cast::<f64>(), half.cast::<f64>());
        let inset = Vector3::repeat(JUDGE_INSET);
        let lo = centre - half + inset - Vector3::x() * back;
        let hi = centre + half - inset;
        let steps = |a: usize| (((hi[a] - lo[a]) / JUDGE_SPACING).ceil() as usize).max(1);
        let (nx, ny, nz) = (steps(0), steps(1), steps(2));
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let at = |a: usize, n: usize, s: usize| {
                        lo[a] + (hi[a] - lo[a]) * s as f64 / n as f64
                    };
                    let local = Point3::new(at(0, nx, i), at(1, ny, j), at(2, nz, k));
                    out.push(world_from_grasp * local);
                }
            }
        }
    }
    out
}

/// How many of `points` the camera of `scene` does not see.
fn hidden(scene: &SyntheticScene, points: &[Point3<f64>]) -> usize {
    points.iter().filter(|p| !scene.sees(p, TOLERANCE)).count()
}

/// The pipeline's grasps for the frame `scene` renders.
fn plan(scene: &SyntheticScene) -> Vec<Candidate> {
    plan_within(scene, None)
}

/// The pipeline's grasps for the frame `scene` renders of the object points inside `target`
/// (world frame; `None`: any object).
fn plan_within(scene: &SyntheticScene, target: Option<Aabb>) -> Vec<Candidate> {
    let mut request = common::request(common::render(scene));
    request.target = target.map(TargetSpec::BoxInWorld);
    let out = common::pipeline().plan(request).unwrap();
    out.grasps.into_iter().map(|g| g.grasp.candidate).collect()
}

/// The planner's grasps for the same frame with no depth view (nothing checks what the camera
/// saw): the control that shows what the check refuses.
fn plan_blind(scene: &SyntheticScene) -> Vec<Candidate> {
    let depth = scene.render().uint16_millimetres();
    let image = scene.depth_image(&depth, DepthEncoding::Uint16 { depth_scale: 0.001 });
    let cloud = deproject_depth(&image).unwrap();
    let perceived = perceive(
        cloud,
        &scene.world_from_camera,
        None,
        &PerceptionParams::default(),
    )
    .unwrap();
    let mut grasp_scene = GraspScene::new(
        perceived.points().to_vec(),
        perceived.normals().iter().map(|n| n.into_inner()).collect(),
        perceived.labels().to_vec(),
        perceived.table().copied(),
    )
    .unwrap();
    grasp_scene.sample_from = Some(
        (0..perceived.points().len() as u32)
            .filter(|&i| perceived.labels()[i as usize].is_some())
            .collect(),
    );
    graspd_grasp::plan(
        &grasp_scene,
        &Gripper::franka_hand(),
        &PlanParams::default(),
        &perceived.camera_in_world(),
        None,
    )
    .unwrap()
    .grasps
    .into_iter()
    .map(|g| g.candidate)
    .collect()
}

/// An eye `distance` from `target`, `elevation` above the table, at `azimuth` about world z
/// (0: on the −y side).
fn eye(target: &Point3<f64>, distance: f64, elevation: f64, azimuth: f64) -> Point3<f64> {
    let (e, a) = (elevation.to_radians(), azimuth);
    target + Vector3::new(e.cos() * a.sin(), -e.cos() * a.cos(), e.sin()) * distance
}

#[test]
fn a_box_seen_from_one_side_is_never_grasped_with_a_finger_where_the_camera_could_not_see() {
    // 5 × 4 × 6 cm, seen from four sides at 55° from 0.73 m.
    let boxed = vec![common::resting_box(0.025, 0.02, 0.03)];
    let target = Point3::new(0.0, 0.0, 0.03);
    let mut blind_hidden = 0;
    for azimuth in [0.0, 0.8, 2.0, 3.6] {
        let scene = common::scene_from(&eye(&target, 0.73, 55.0, azimuth), &target, boxed.clone());
        let grasps = plan(&scene);
        assert!(!grasps.is_empty(), "no grasp from azimuth {azimuth}");
        for g in &grasps {
            let fingers = hidden(&scene, &hand_points(g, Hand::Fingers));
            assert_eq!(
                fingers, 0,
                "azimuth {azimuth}: a finger in unseen space: {g:?}"
            );
            let swept = hidden(&scene, &hand_points(g, Hand::Swept));
            assert_eq!(
                swept, 0,
                "azimuth {azimuth}: the approach through unseen space: {g:?}"
            );
        }
        blind_hidden += plan_blind(&scene)
            .iter()
            .filter(|g| hidden(&scene, &hand_points(g, Hand::Fingers)) > 0)
            .count();
    }
    // Without the view the same frames give grasps with a finger behind the box.
    assert!(blind_hidden > 0);
}

#[test]
fn a_cube_seen_from_above_never_gives_coincident_contacts_or_a_zero_width() {
    // 20 seeded views of a 5 cm cube from 60–85° above the table, 0.5–0.7 m away, any side.
    let cube = vec![common::resting_box(0.025, 0.025, 0.025)];
    let target = Point3::new(0.0, 0.0, 0.025);
    let gripper = Gripper::franka_hand();
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut grasps = 0;
    for view in 0..20 {
        let (azimuth, elevation, distance) = (
            uniform() * std::f64::consts::TAU,
            60.0 + 25.0 * uniform(),
            0.5 + 0.2 * uniform(),
        );
        let scene = common::scene_from(
            &eye(&target, distance, elevation, azimuth),
            &target,
            cube.clone(),
        );
        for g in plan(&scene) {
            grasps += 1;
            let separation = (g.contacts[1] - g.contacts[0]).norm();
            assert!(
                g.width >= MIN_CONTACT_SPAN.max(gripper.min_width),
                "view {view}: width {}",
                g.width
            );
            assert!(
                separation >= MIN_CONTACT_SPAN,
                "view {view}: contacts {separation} apart"
            );
            assert_eq!(
                hidden(&scene, &hand_points(&g, Hand::Fingers)),
                0,
                "view {view}: {g:?}"
            );
        }
    }
    assert!(grasps >= 20, "{grasps} grasps over 20 views");
}

#[test]
fn a_mug_whose_inside_is_hidden_is_not_grasped_across_its_wall() {
    // 9 cm across (too wide for the 8 cm hand), 6 mm wall, 9 cm tall, 1 cm bottom.
    let (radius, wall, height, bottom) = (0.045, 0.006, 0.09, 0.01);
    let mug = vec![Primitive::Cup {
        base: Point3::origin(),
        radius,
        wall,
        height,
        bottom,
    }];
    let inner = radius - wall;
    // A finger point inside the mug, clear of its wall by 2 mm and more than 1.5 cm below its
    // rim (a hand across the wall; the lip of the rim is in view from any side).
    let inside = |p: &Point3<f64>| {
        p.x.hypot(p.y) < inner - 0.002 && p.z > bottom + 0.002 && p.z < height - 0.015
    };
    let fingers_inside = |g: &Candidate| {
        hand_points(g, Hand::Fingers)
            .iter()
            .filter(|p| inside(p))
            .count()
    };
    let target = Point3::new(0.0, 0.0, 0.045);
    // From 25° above the table the line of sight over the near rim drops 4 cm across the mug:
    // the inside is hidden, so no finger goes in, whatever the side.
    for azimuth in [0.0, 1.5, 4.0] {
        let scene = common::scene_from(&eye(&target, 0.6, 25.0, azimuth), &target, mug.clone());
        for g in plan(&scene) {
            assert_eq!(
                fingers_inside(&g),
                0,
                "azimuth {azimuth}: a finger in the mug: {g:?}"
            );
            let unseen = hidden(&scene, &hand_points(&g, Hand::Fingers));
            assert_eq!(
                unseen, 0,
                "azimuth {azimuth}: a finger in unseen space: {g:?}"
            );
        }
        let blind = plan_blind(&scene);
        assert!(
            blind.iter().any(|g| fingers_inside(g) > 0),
            "azimuth {azimuth}: without the view no grasp goes in either"
        );
    }
    // From 80° the inside is in view, and the wall is grasped from it.
    let scene = common::scene_from(&eye(&target, 0.6, 80.0, 0.5), &target, mug);
    let across_wall = plan(&scene)
        .iter()
        .filter(|g| fingers_inside(g) > 0)
        .count();
    assert!(
        across_wall > 0,
        "no grasp across the wall of a mug seen from above"
    );
}

#[test]
fn an_obstacle_on_the_approach_refuses_the_grasps_it_stands_in_the_way_of() {
    // A 4 × 6 × 5 cm box; a 2 cm bar floating 19–21 cm up across it, above any hand at the
    // grasp (a top-down palm reaches about 15 cm) and in the way of a top-down approach from
    // 10 cm back.
    let object = common::resting_box(0.02, 0.03, 0.025);
    let (bar_lo, bar_hi) = (
        Point3::new(-0.15, -0.01, 0.19),
        Point3::new(0.15, 0.01, 0.21),
    );
    let bar = Primitive::Box {
        min: bar_lo,
        max: bar_hi,
    };
    let in_bar = |p: &Point3<f64>| (0..3).all(|a| p[a] >= bar_lo[a] && p[a] <= bar_hi[a]);
    let meets_bar = |g: &Candidate, hand: Hand| hand_points(g, hand).iter().any(&in_bar);
    let on_object = |g: &Candidate| g.contacts.iter().all(|c| c.z < 0.06);
    let target = Point3::new(0.0, 0.0, 0.025);
    let eye = eye(&target, 0.73, 55.0, 0.3);

    let clear = plan(&common::scene_from(&eye, &target, vec![object]));
    let in_the_way: Vec<&Candidate> = clear
        .iter()
        .filter(|g| meets_bar(g, Hand::Swept) && !meets_bar(g, Hand::AtGrasp))
        .collect();
    assert!(
        !in_the_way.is_empty(),
        "no grasp of the clear scene comes in where the bar goes"
    );

    // The bar is an object too: ask for the box's grasps.
    let the_box = Aabb::from_corners(
        Point3::new(-0.03, -0.04, -0.01),
        Point3::new(0.03, 0.04, 0.06),
    );
    let barred = plan_within(
        &common::scene_from(&eye, &target, vec![object, bar]),
        Some(the_box),
    );
    assert!(
        barred.iter().any(on_object),
        "the bar leaves no grasp of the box"
    );
    for g in barred.iter().filter(|g| on_object(g)) {
        assert!(
            !meets_bar(g, Hand::Swept),
            "a grasp comes in through the bar: {g:?}"
        );
    }
}
