//! One PlanGrasps call in domain terms: decode the frame, perceive the scene, plan grasps on it,
//! and (when a robot is named) keep the reachable ones with joint paths pre-grasp → grasp →
//! lift. Knows nothing of gRPC; the rpc layer builds a [`PlanRequest`] and converts the answer.

use std::sync::Arc;
use std::time::{Duration, Instant};

use graspd_grasp::{GraspScene, Gripper, PlanParams, PlannedGrasp, Ranking, Scorer};
use graspd_kinematics::{Chain, IkMode, IkRequest, JointVector, SolutionSet, Tolerance};
use graspd_perception::{Aabb, CameraCloud, PerceptionParams, Target};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::inspect::Inspector;
use crate::robots::Robot;

/// The reachability part of a request.
#[derive(Debug, Clone)]
pub struct Reach {
    /// The robot.
    pub robot: Arc<Robot>,
    /// Its base in the world.
    pub world_from_base: Isometry3<f64>,
    /// Stand-off of the pre-grasp along −approach, metres.
    pub pregrasp_distance: f64,
    /// Lift along world +z, metres.
    pub lift_distance: f64,
    /// Waypoints per straight segment.
    pub waypoints_per_segment: usize,
}

/// A decoded planning request.
pub struct PlanRequest<'a> {
    /// The points, camera frame.
    pub cloud: CameraCloud,
    /// The camera in the world.
    pub world_from_camera: Isometry3<f64>,
    /// Workspace box, world frame.
    pub workspace: Option<Aabb>,
    /// What to grasp; `None`: the best in the scene.
    pub target: Option<Target<'a>>,
    /// The gripper.
    pub gripper: Gripper,
    /// Perception tuning.
    pub perception: PerceptionParams,
    /// Sampling, constraints, NMS, ranking, count.
    pub plan: PlanParams,
    /// Reachability, when a robot is named.
    pub reach: Option<Reach>,
}

/// A planned grasp with everything a cell needs.
#[derive(Debug, Clone)]
pub struct GraspOut {
    /// The planner's grasp.
    pub grasp: PlannedGrasp,
    /// The grasp frame in the world.
    pub world_from_grasp: Isometry3<f64>,
    /// TCP (tool convention: z approach, y closing) and flange in the world.
    pub world_from_tcp: Isometry3<f64>,
    /// The flange.
    pub world_from_flange: Isometry3<f64>,
    /// With reachability: the TCP in the base, the grasp configuration, and the path.
    pub reach: Option<ReachOut>,
}

/// The reachability answer for one grasp.
#[derive(Debug, Clone)]
pub struct ReachOut {
    /// The TCP target in the base frame.
    pub base_from_tcp: Isometry3<f64>,
    /// Pre-grasp … grasp … lift configurations.
    pub path: Vec<JointVector>,
    /// Index of the grasp configuration in `path`.
    pub grasp_index: usize,
}

/// The answer of one call.
#[derive(Debug, Clone)]
pub struct PlanOut {
    /// Best first.
    pub grasps: Vec<GraspOut>,
    /// Every candidate's grasp frame and analytic pre-score (only while recording).
    pub scored: Vec<(nalgebra::Isometry3<f32>, f32)>,
    /// Refused hand frames with their reasons (only while recording).
    pub rejected: Vec<graspd_grasp::RejectedFrame>,
    /// Stage durations in pipeline order.
    pub timings: Vec<(&'static str, Duration)>,
    /// Perception counts.
    pub perception: graspd_perception::PerceptionCounts,
    /// Candidate counts.
    pub counts: graspd_grasp::GraspCounts,
    /// Grasps dropped as unreachable.
    pub unreachable: u32,
    /// The table plane, world frame.
    pub table: Option<graspd_perception::Plane>,
    /// Ranking used.
    pub ranking: Ranking,
}

/// Planning failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanningError {
    /// The frame or a parameter is unusable (the message names the field).
    #[error(transparent)]
    Perception(#[from] graspd_perception::PerceptionError),
    /// The planner refused.
    #[error(transparent)]
    Plan(#[from] graspd_grasp::PlanError),
    /// The perceived scene did not make a grasp scene (a broken invariant, not bad input).
    #[error(transparent)]
    Scene(#[from] graspd_grasp::scene::SceneError),
}

/// The TCP relative to the grasp frame for a gripper at fingertip depth `depth`.
pub fn grasp_from_tcp(gripper: &Gripper, depth: f32) -> Isometry3<f64> {
    // Tool axes in the grasp frame: x_tool = −z, y_tool = y, z_tool = x.
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        0.0, 1.0, 0.0, //
        -1.0, 0.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(f64::from(depth - gripper.tcp_to_fingertip), 0.0, 0.0),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Runs the pipeline.
pub fn plan(
    request: PlanRequest<'_>,
    scorer: Option<&dyn Scorer>,
    inspector: &Inspector,
) -> Result<PlanOut, PlanningError> {
    let PlanRequest {
        cloud,
        world_from_camera,
        workspace,
        target,
        gripper,
        perception,
        mut plan,
        reach,
    } = request;
    gripper.validate().map_err(graspd_grasp::PlanError::from)?;
    let mut timings = vec![("decode", cloud.decode_time)];
    let input_in_world: Vec<nalgebra::Point3<f32>> = if inspector.is_on() {
        let pose: Isometry3<f32> = world_from_camera.cast();
        cloud.points_in_camera.iter().map(|p| pose * p).collect()
    } else {
        Vec::new()
    };
    let scene =
        graspd_perception::perceive(cloud, &world_from_camera, workspace.as_ref(), &perception)?;
    timings.extend_from_slice(scene.timings());
    // Candidates come from the target's points, or from every point of a clustered object.
    let sample_from = match &target {
        Some(target) => scene.select_target(target)?.indices,
        None => (0..scene.points().len() as u32)
            .filter(|&i| scene.labels().get(i as usize).is_some_and(Option::is_some))
            .collect(),
    };

    let start = Instant::now();
    let labels = scene
        .labels()
        .iter()
        .map(|l| l.unwrap_or(u32::MAX))
        .collect();
    let normals = scene.normals().iter().map(|n| n.into_inner()).collect();
    let table = scene.table().map(|p| graspd_grasp::Plane {
        normal: p.normal.into_inner(),
        d: p.d,
    });
    let mut grasp_scene = GraspScene::new(scene.points().to_vec(), normals, labels, table)?;
    grasp_scene.sample_from = Some(sample_from);
    timings.push(("index", start.elapsed()));

    let wanted = plan.max_grasps;
    // Recording draws every candidate and every refused frame; nothing else changes.
    plan.sampler.keep_rejected = inspector.is_on();
    if reach.is_some() {
        // Ask for more: some will be out of the arm's reach.
        plan.max_grasps = wanted.saturating_mul(3);
    }
    let mut planning = graspd_grasp::plan(
        &grasp_scene,
        &gripper,
        &plan,
        &scene.camera_in_world(),
        scorer,
    )?;
    timings.extend(planning.stages.iter().copied());

    let start = Instant::now();
    // The robot's chain with this gripper's TCP, once per call.
    let reach_chain = reach.as_ref().map(|reach| tcp_chain(reach, &gripper));
    let mut grasps = Vec::new();
    let mut unreachable = 0_u32;
    for grasp in planning.grasps {
        if grasps.len() >= wanted {
            break;
        }
        let world_from_grasp: Isometry3<f64> = grasp.candidate.world_from_grasp.cast();
        let world_from_tcp = world_from_grasp * grasp_from_tcp(&gripper, grasp.candidate.depth);
        let world_from_flange =
            world_from_tcp * Translation3::new(0.0, 0.0, -f64::from(gripper.flange_to_tcp));
        let reach_out = match (&reach, &reach_chain) {
            (Some(reach), Some(chain)) => match chain
                .as_ref()
                .and_then(|chain| reach_path(reach, chain, &world_from_tcp))
            {
                Some(out) => Some(out),
                None => {
                    unreachable += 1;
                    continue;
                }
            },
            _ => None,
        };
        grasps.push(GraspOut {
            grasp,
            world_from_grasp,
            world_from_tcp,
            world_from_flange,
            reach: reach_out,
        });
    }
    if reach.is_some() {
        timings.push(("reachability", start.elapsed()));
    }
    let out = PlanOut {
        grasps,
        scored: std::mem::take(&mut planning.scored),
        rejected: std::mem::take(&mut planning.rejected),
        timings,
        perception: *scene.counts(),
        counts: planning.counts,
        unreachable,
        table: scene.table().copied(),
        ranking: plan.ranking,
    };
    inspector.record_plan(&input_in_world, &scene, &out, &gripper);
    Ok(out)
}

/// Largest joint step allowed between consecutive waypoints (no branch flips), radians.
const MAX_JOINT_STEP: f64 = 0.35;

/// The robot's chain with the gripper's TCP on its flange (`None`: the offset is unusable).
fn tcp_chain(reach: &Reach, gripper: &Gripper) -> Option<Chain> {
    reach
        .robot
        .chain
        .clone()
        .with_tip_from_tcp(Isometry3::translation(
            0.0,
            0.0,
            f64::from(gripper.flange_to_tcp),
        ))
        .ok()
}

/// IK along pre-grasp → grasp → lift with continuity; `None` when any waypoint fails.
fn reach_path(reach: &Reach, chain: &Chain, world_from_tcp: &Isometry3<f64>) -> Option<ReachOut> {
    let base_from_world = reach.world_from_base.inverse();
    let base_from_tcp = base_from_world * world_from_tcp;
    let approach_in_base = base_from_tcp.rotation * Vector3::z();
    let up_in_base = base_from_world.rotation * Vector3::z();
    let pre = translated(
        &base_from_tcp,
        &(-approach_in_base * reach.pregrasp_distance),
    );
    let lift = translated(&base_from_tcp, &(up_in_base * reach.lift_distance));
    let n = reach.waypoints_per_segment.max(1);
    let mut targets = Vec::with_capacity(2 * n + 1);
    targets.push(pre);
    for i in 1..=n {
        targets.push(interpolate(&pre, &base_from_tcp, i as f64 / n as f64));
    }
    let grasp_index = targets.len() - 1;
    for i in 1..=n {
        targets.push(interpolate(&base_from_tcp, &lift, i as f64 / n as f64));
    }
    let mut path: Vec<JointVector> = Vec::with_capacity(targets.len());
    for target in &targets {
        let request = IkRequest {
            mode: IkMode::Auto,
            solutions: SolutionSet::Best,
            tolerance: Tolerance {
                position_m: 1e-4,
                orientation_rad: 1e-3,
            },
            time_budget: Duration::from_millis(if path.is_empty() { 5 } else { 2 }),
            seed: path.last().cloned(),
            rng_seed: 0,
        };
        let solution = graspd_kinematics::solve(chain, target, &request)
            .ok()?
            .solutions
            .into_iter()
            .next()?;
        if let Some(previous) = path.last() {
            let step = previous
                .as_slice()
                .iter()
                .zip(solution.joints.as_slice())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if step > MAX_JOINT_STEP {
                return None;
            }
        }
        path.push(solution.joints);
    }
    Some(ReachOut {
        base_from_tcp,
        path,
        grasp_index,
    })
}

fn translated(pose: &Isometry3<f64>, by: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + by),
        pose.rotation,
    )
}

fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    a.lerp_slerp(b, t)
}

#[cfg(test)]
mod tests {
    //! Known answers: a rendered D435 frame of one solid on the table, through the whole
    //! pipeline, gives grasps whose geometry the solid dictates.
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

    use graspd_perception::synthetic::{Primitive, SyntheticScene, look_at};
    use graspd_perception::{CameraIntrinsics, DepthEncoding, deproject_depth};
    use nalgebra::{Point3, Vector3};

    use super::*;

    /// Grasps for a frame of `primitive` seen from 0.6 m above the table, tilted 55°, from the
    /// side `azimuth` (radians about world z).
    fn plan_one(primitive: Primitive, azimuth: f64) -> (PlanOut, Gripper) {
        let tilt = 55f64.to_radians();
        let reach = 0.6 / tilt.tan();
        let eye = Point3::new(reach * azimuth.sin(), -reach * azimuth.cos(), 0.6);
        let scene = SyntheticScene {
            intrinsics: CameraIntrinsics {
                width: 640,
                height: 480,
                fx: 385.0,
                fy: 385.0,
                cx: 320.0,
                cy: 240.0,
            },
            world_from_camera: look_at(&eye, &Point3::origin()),
            primitives: vec![primitive],
            max_range: 3.0,
            noise: true,
            seed: 3,
        };
        let depth = scene.render().uint16_millimetres();
        let image = scene.depth_image(&depth, DepthEncoding::Uint16 { depth_scale: 0.001 });
        let gripper = Gripper::franka_hand();
        let out = plan(
            PlanRequest {
                cloud: deproject_depth(&image).unwrap(),
                world_from_camera: scene.world_from_camera,
                workspace: None,
                target: None,
                gripper: gripper.clone(),
                perception: PerceptionParams::default(),
                plan: PlanParams::default(),
                reach: None,
            },
            None,
            &Inspector::off(),
        )
        .unwrap();
        assert!(
            !out.grasps.is_empty(),
            "no grasp for {primitive:?}: {:?}",
            out.counts
        );
        (out, gripper)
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
            // 10 cm tall is past the opening: every grasp closes across the diameter, level.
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
            assert!(
                width > 2.0 * radius - SHORT && width < 2.0 * radius + OVER,
                "width {width}"
            );
        }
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
}
