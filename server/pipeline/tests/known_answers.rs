//! Known answers: a rendered D435 frame of one solid on the table, through the whole
//! pipeline, gives grasps whose geometry the solid dictates.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod common;

use graspd_grasp::Gripper;
use graspd_perception::synthetic::Primitive;
use graspd_pipeline::{GraspOut, PlanOut};
use nalgebra::{Point3, Vector3};

/// Grasps for a frame of `primitive` seen from 0.6 m above the table, tilted 55°, from the
/// side `azimuth` (radians about world z).
fn plan_one(primitive: Primitive, azimuth: f64) -> (PlanOut, Gripper) {
    let out = common::pipeline()
        .plan(common::request(common::frame_of(vec![primitive], azimuth)))
        .unwrap();
    assert!(
        !out.grasps.is_empty(),
        "no grasp for {primitive:?}: {:?}",
        out.counts
    );
    (out, Gripper::franka_hand())
}

/// The closing axis (grasp y) of a returned grasp, in the world.
fn closing(g: &GraspOut) -> Vector3<f64> {
    g.world_from_grasp.rotation * Vector3::y()
}

/// The lowest point of the open hand (fingers and palm at full opening) in the world.
fn lowest_point_of_hand(g: &GraspOut, gripper: &Gripper) -> f64 {
    let boxes = gripper.boxes(g.grasp.candidate.depth, gripper.max_width, 0.0);
    [boxes.fingers[0], boxes.fingers[1], boxes.palm]
        .iter()
        .flat_map(|(centre, half)| {
            (0..8).map(move |corner| {
                let sign = |bit: i32| if corner & bit == 0 { -1.0 } else { 1.0 };
                Vector3::new(
                    centre.x + sign(1) * half.x,
                    centre.y + sign(2) * half.y,
                    centre.z + sign(4) * half.z,
                )
            })
        })
        .map(|local| (g.world_from_grasp * Point3::from(local.cast::<f64>())).z)
        .fold(f64::INFINITY, f64::min)
}

/// What every answer must satisfy: the hand keeps clear of the table (it keeps 2 mm from the
/// fitted plane, which lies within a millimetre of z = 0) and the opening fits the gripper.
fn check_common(out: &PlanOut, gripper: &Gripper) {
    for g in &out.grasps {
        let lowest = lowest_point_of_hand(g, gripper);
        assert!(
            lowest > 0.001,
            "hand reaches {lowest} m, too close to the table"
        );
        assert!(g.grasp.candidate.width <= gripper.max_width);
    }
}

/// Angle between a closing axis and a direction, either sense, degrees.
fn angle_deg(axis: &Vector3<f64>, direction: &Vector3<f64>) -> f64 {
    axis.normalize()
        .dot(&direction.normalize())
        .abs()
        .min(1.0)
        .acos()
        .to_degrees()
}

/// An axis-aligned box of half extents `half` resting on the table at the origin.
fn resting_box(half: &Vector3<f64>) -> Primitive {
    let centre = Point3::new(0.0, 0.0, half.z);
    Primitive::Box {
        min: centre - half,
        max: centre + half,
    }
}

/// A box's extent along a unit direction (its support width).
fn box_extent(half: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    2.0 * (0..3).map(|a| half[a] * axis[a].abs()).sum::<f64>()
}

/// No opening exceeds the box's extent along its closing axis.
fn check_within_box(out: &PlanOut, half: &Vector3<f64>) {
    for g in &out.grasps {
        let axis = closing(g).normalize();
        let width = f64::from(g.grasp.candidate.width);
        let extent = box_extent(half, &axis);
        assert!(
            width < extent + OVER,
            "width {width} past the extent {extent} along {axis:?}"
        );
    }
}

/// The grasps closing within 12° of `direction`.
fn closing_along<'a>(out: &'a PlanOut, direction: &Vector3<f64>) -> Vec<&'a GraspOut> {
    out.grasps
        .iter()
        .filter(|g| angle_deg(&closing(g), direction) < 12.0)
        .collect()
}

/// Voxel centroids sit up to about a voxel inside a surface, so a measured opening can fall
/// short of the true one by this much (and never exceed it by more than noise).
const SHORT: f64 = 0.008;
const OVER: f64 = 0.003;

#[test]
fn box_grasps_fit_its_extent_and_include_one_normal_to_two_faces_at_its_width() {
    let half = Vector3::new(0.015, 0.03, 0.025);
    for azimuth in [0.0, 0.7] {
        let (out, gripper) = plan_one(resting_box(&half), azimuth);
        check_common(&out, &gripper);
        check_within_box(&out, &half);
        // Among them, a grasp normal to the two faces 3 cm apart, at that width.
        assert!(
            closing_along(&out, &Vector3::x()).iter().any(|g| {
                let width = f64::from(g.grasp.candidate.width);
                width > 0.03 - SHORT && width < 0.03 + OVER
            }),
            "no grasp across the x faces"
        );
    }
}

#[test]
fn sphere_grasps_touch_its_surface_and_the_widest_span_nearly_a_diameter() {
    let (centre, radius) = (Point3::new(0.0, 0.0, 0.03), 0.03);
    let (out, gripper) = plan_one(Primitive::Sphere { centre, radius }, 0.3);
    check_common(&out, &gripper);
    for g in &out.grasps {
        for contact in &g.grasp.candidate.contacts {
            let r = (contact.cast::<f64>() - centre).norm();
            assert!((r - radius).abs() < 0.005, "contact {r} m from the centre");
        }
        let width = f64::from(g.grasp.candidate.width);
        assert!(width < 2.0 * radius + OVER, "width {width}");
    }
    // One view sees the near half: the widest chord it measures is short of the diameter
    // by the unseen far side, no more.
    let widest = out
        .grasps
        .iter()
        .map(|g| f64::from(g.grasp.candidate.width))
        .fold(0.0, f64::max);
    assert!(widest > 2.0 * radius - 0.012, "widest {widest}");
}

#[test]
fn standing_cylinder_grasps_close_level_across_its_diameter() {
    let (radius, height) = (0.025, 0.10);
    let (out, gripper) = plan_one(
        Primitive::Cylinder {
            base: Point3::origin(),
            radius,
            height,
        },
        0.0,
    );
    check_common(&out, &gripper);
    for g in &out.grasps {
        let axis = closing(g);
        // 10 cm tall is past the opening: every grasp closes level, no wider than the diameter.
        assert!(
            angle_deg(&axis, &Vector3::z()) > 75.0,
            "closing {axis:?} not level"
        );
        for contact in &g.grasp.candidate.contacts {
            let r = contact.x.hypot(contact.y);
            assert!(
                (f64::from(r) - radius).abs() < 0.005,
                "contact {r} m from the axis"
            );
        }
        let width = f64::from(g.grasp.candidate.width);
        assert!(width < 2.0 * radius + OVER, "width {width}");
    }
    // The best closes across the diameter. (A grasp over the far half of the top measures the
    // chord of the top's rim between its contacts: the side below it faces away from the
    // camera, so the fingers, in seen free space either side, close on the wider chord below.)
    let width = f64::from(out.grasps[0].grasp.candidate.width);
    assert!(
        width > 2.0 * radius - SHORT && width < 2.0 * radius + OVER,
        "best width {width}"
    );
}

#[test]
fn lying_cylinder_grasps_touch_its_surface_and_the_best_close_across_its_axis() {
    let (radius, length) = (0.02, 0.14);
    let axis_height = radius;
    let (out, gripper) = plan_one(
        Primitive::LyingCylinder {
            centre: Point3::new(0.0, 0.0, axis_height),
            radius,
            length,
        },
        0.4,
    );
    check_common(&out, &gripper);
    for g in &out.grasps {
        for contact in &g.grasp.candidate.contacts {
            let r = f64::from(contact.y).hypot(f64::from(contact.z) - axis_height);
            assert!((r - radius).abs() < 0.005, "contact {r} m from the axis");
        }
        let width = f64::from(g.grasp.candidate.width);
        assert!(width < gripper_extent_of_lying_cylinder(radius, length, &closing(g)) + OVER);
    }
    // The best closes across the axis, at the chord its contacts' height cuts.
    let best = &out.grasps[0];
    let angle = angle_deg(&closing(best), &Vector3::x());
    assert!(angle > 75.0, "best closes {angle}° from the axis");
    let [a, b] = best.grasp.candidate.contacts;
    let above = (f64::from(a.z + b.z) / 2.0 - axis_height).abs().min(radius);
    let chord = 2.0 * (radius * radius - above * above).sqrt();
    let width = f64::from(best.grasp.candidate.width);
    assert!(
        width > chord - SHORT && width < chord + OVER,
        "best width {width}, chord {chord}"
    );
}

/// A lying cylinder's (axis x) extent along a unit direction.
fn gripper_extent_of_lying_cylinder(radius: f64, length: f64, u: &Vector3<f64>) -> f64 {
    let u = u.normalize();
    2.0 * radius * (1.0 - u.x * u.x).max(0.0).sqrt() + length * u.x.abs()
}

#[test]
fn thin_plate_on_edge_is_grasped_across_its_thickness() {
    // 6 mm thick, 7 cm long, 5 cm tall, standing on its long edge.
    let half = Vector3::new(0.003, 0.035, 0.025);
    let (out, gripper) = plan_one(resting_box(&half), 0.5);
    check_common(&out, &gripper);
    let across = closing_along(&out, &Vector3::x());
    assert!(!across.is_empty(), "no grasp across the thickness");
    for g in across {
        let width = f64::from(g.grasp.candidate.width);
        assert!((width - 0.006).abs() < 0.004, "width {width}");
    }
}

#[test]
fn thin_plate_lying_flat_is_grasped_across_its_width_clear_of_the_table() {
    // 14 mm thick, 4 cm wide (y), 12 cm long (x), lying flat: only the 4 cm fits the hand,
    // from above, with the fingertips beside the plate's edges above the table. (Thinner
    // plates leave the pads no depth to hold above the table's clearance. The camera sees
    // neither long edge face, so force closure is unobservable and the ranking may put a
    // narrower pinch across a corner first: the test asks that the grasp across the width
    // is offered, not that it comes first.)
    let half = Vector3::new(0.06, 0.02, 0.007);
    let (out, gripper) = plan_one(resting_box(&half), 0.3);
    check_common(&out, &gripper);
    check_within_box(&out, &half);
    let across = closing_along(&out, &Vector3::y());
    assert!(!across.is_empty(), "no grasp across the width");
    for g in across {
        let width = f64::from(g.grasp.candidate.width);
        assert!(
            width > 0.04 - SHORT && width < 0.04 + OVER,
            "width {width} across the 4 cm"
        );
        let approach = g.world_from_grasp.rotation * Vector3::x();
        assert!(approach.z < -0.9, "approach {approach:?} is not from above");
    }
}
