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
    if reach.is_some() {
        // Ask for more: some will be out of the arm's reach.
        plan.max_grasps = wanted.saturating_mul(3);
    }
    let planning = graspd_grasp::plan(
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
