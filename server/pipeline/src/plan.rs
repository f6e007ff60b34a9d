//! The pipeline of one PlanGrasps call: settings resolved, frame decoded, scene perceived,
//! grasps planned, placed as the hand a cell commands, and (with a robot) kept only where the
//! arm reaches them. [`Pipeline`] holds what every call shares: the robots, the learned
//! scorers and the observer.

use std::sync::Arc;
use std::time::{Duration, Instant};

use graspd_grasp::{GraspCounts, GraspScene, Gripper, PlanParams, PlannedGrasp, Planning, Ranking};
use graspd_perception::{
    Aabb, Cancel, DepthScale, PerceptionCounts, PerceptionParams, Plane, Scene,
};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};

use crate::error::PlanningError;
use crate::frame::{Frame, TargetSpec};
use crate::motion::{GraspMotion, MotionPoses};
use crate::observer::{Observer, PlanRecord};
use crate::reach::{Reach, ReachOut};
use crate::robots::RobotRegistry;
use crate::scorers::{NamedScorer, Scorers};
use crate::settings::{
    GraspSettings, GripperChoice, MotionSettings, PerceptionSettings, ReachSettings,
};

/// A PlanGrasps request in domain terms, as parsed from the wire: settings not yet checked.
#[derive(Debug, Clone)]
pub struct PlanRequest {
    /// The sensor data.
    pub frame: Frame,
    /// The camera in the world (`None`: unknown, so "up" is too and the table may be tilted).
    pub world_from_camera: Option<Isometry3<f64>>,
    /// Grasp centres and points inside this box only, world frame.
    pub workspace: Option<Aabb>,
    /// The surface the objects stand on, world frame, its normal pointing up (towards the
    /// camera), when the cell knows it: the frame's depth-scale bias is measured against it
    /// and divided out before anything else.
    pub support_plane: Option<Plane>,
    /// What to grasp (`None`: the best in the scene).
    pub target: Option<TargetSpec>,
    /// The gripper.
    pub gripper: GripperChoice,
    /// Perception tuning.
    pub perception: PerceptionSettings,
    /// Sampling, constraints, suppression, count and order.
    pub grasp: GraspSettings,
    /// The motion around each grasp.
    pub motion: MotionSettings,
    /// Reachability, when a robot is named.
    pub reach: Option<ReachSettings>,
    /// Seed of every random choice (RANSAC, sampling, random ranking).
    pub seed: u64,
    /// The grasp-quality model of learned ranking (`None`: the default).
    pub grasp_model: Option<String>,
    /// Stops the call's work between stages once cancelled.
    pub cancel: Cancel,
}

/// A planned grasp with everything a cell needs.
#[derive(Debug, Clone)]
pub struct GraspOut {
    /// The planner's grasp.
    pub grasp: PlannedGrasp,
    /// The grasp frame in the world.
    pub world_from_grasp: Isometry3<f64>,
    /// The TCP in the world (tool convention: z approach, y closing): the hand pose that was
    /// checked.
    pub world_from_tcp: Isometry3<f64>,
    /// The flange in the world.
    pub world_from_flange: Isometry3<f64>,
    /// The TCP's motion: pre-grasp, grasp, lift.
    pub motion: MotionPoses,
    /// The opening to command before closing, metres: the one the hand was checked at.
    pub opening: f32,
    /// With reachability: the TCP in the base, the grasp configuration, and the path.
    pub reach: Option<ReachOut>,
}

/// The answer of one call.
#[derive(Debug, Clone)]
pub struct PlanOut {
    /// Best first.
    pub grasps: Vec<GraspOut>,
    /// Stage durations in pipeline order.
    pub timings: Vec<(&'static str, Duration)>,
    /// Perception counts.
    pub perception: PerceptionCounts,
    /// Candidate counts, unreachable ones included.
    pub counts: GraspCounts,
    /// The table plane, world frame.
    pub table: Option<Plane>,
    /// The depth-scale factor measured against the request's support plane and divided out
    /// (`None`: no plane given, or too little of it seen).
    pub depth_scale: Option<DepthScale>,
    /// The ranking used.
    pub ranking: Ranking,
    /// The motion around every grasp.
    pub motion: GraspMotion,
    /// The gripper the grasps were checked for.
    pub gripper: Gripper,
    /// The camera in the world the call planned with (identity when the request gave none).
    pub world_from_camera: Isometry3<f64>,
    /// The grasp-quality model that ranked the grasps (learned ranking).
    pub grasp_model: Option<String>,
    /// The layout of the grasps' features, when they were asked for.
    pub feature_spec: Option<&'static str>,
}

/// The TCP relative to the grasp frame for a gripper at fingertip depth `depth`.
#[must_use]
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

impl GraspOut {
    /// The grasp placed as `gripper`'s hand moving by `motion`, not yet checked for reach.
    fn place(grasp: PlannedGrasp, gripper: &Gripper, motion: &GraspMotion) -> Self {
        let world_from_grasp: Isometry3<f64> = grasp.candidate.world_from_grasp.cast();
        let world_from_tcp = world_from_grasp * grasp_from_tcp(gripper, grasp.candidate.depth);
        let world_from_flange =
            world_from_tcp * Translation3::new(0.0, 0.0, -f64::from(gripper.flange_to_tcp));
        Self {
            grasp,
            world_from_grasp,
            world_from_tcp,
            world_from_flange,
            motion: motion.poses(&world_from_tcp),
            // The placement check opens the hand fully (graspd_grasp::candidate::place).
            opening: gripper.max_width,
            reach: None,
        }
    }
}

/// A request with its settings resolved.
struct Call {
    frame: Frame,
    world_from_camera: Isometry3<f64>,
    workspace: Option<Aabb>,
    /// The support plane in the camera frame, its normal towards the camera.
    support_in_camera: Option<Plane>,
    target: Option<TargetSpec>,
    gripper: Gripper,
    perception: PerceptionParams,
    params: PlanParams,
    motion: GraspMotion,
    reach: Option<Reach>,
    /// The learned scorer and its name, when the ranking is learned.
    scorer: Option<NamedScorer>,
    cancel: Cancel,
}

/// What every PlanGrasps call shares.
#[derive(Clone)]
pub struct Pipeline {
    robots: Arc<RobotRegistry>,
    /// Replaced whole when the models are reloaded; a call keeps the ones it started with.
    scorers: Arc<std::sync::RwLock<Arc<Scorers>>>,
    observer: Arc<dyn Observer>,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline")
            .field("robots", &self.robots)
            .field("scorers", &self.scorers())
            .field("observed", &self.observer.is_on())
            .finish()
    }
}

impl Pipeline {
    /// A pipeline planning for these robots, ranking with one of `scorers` when learned
    /// ranking is asked for, shown to `observer`.
    pub fn new(robots: Arc<RobotRegistry>, scorers: Scorers, observer: Arc<dyn Observer>) -> Self {
        Self {
            robots,
            scorers: Arc::new(std::sync::RwLock::new(Arc::new(scorers))),
            observer,
        }
    }

    /// The learned scorers it ranks with now.
    #[must_use]
    pub fn scorers(&self) -> Arc<Scorers> {
        Arc::clone(
            &self
                .scorers
                .read()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
        )
    }

    /// Ranks with `scorers` from the next call on (every clone of this pipeline too).
    pub fn set_scorers(&self, scorers: Scorers) {
        *self
            .scorers
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Arc::new(scorers);
    }

    /// The robots it plans for.
    #[must_use]
    pub fn robots(&self) -> &Arc<RobotRegistry> {
        &self.robots
    }

    /// Runs one call (blocking: tens of milliseconds on a full frame).
    ///
    /// # Errors
    /// [`PlanningError`]: a setting out of bounds or an unusable frame (the field named), an
    /// unknown robot, learned ranking without a model, or a broken invariant.
    pub fn plan(&self, request: PlanRequest) -> Result<PlanOut, PlanningError> {
        let call = self.resolve(request)?;
        self.run(call)
    }

    /// Checks the settings and gives them their defaults.
    fn resolve(&self, request: PlanRequest) -> Result<Call, PlanningError> {
        let gripper = request.gripper.resolve()?;
        let mut perception = request.perception.resolve(request.seed)?;
        perception.cancel = request.cancel.clone();
        if request.world_from_camera.is_none() {
            // Without the camera pose "up" is unknown: take the dominant plane at any tilt.
            perception.plane_max_tilt = std::f32::consts::FRAC_PI_2;
        }
        let scorer = self.scorers().pick(request.grasp_model.as_deref())?;
        let params = request
            .grasp
            .resolve(request.workspace, request.seed, scorer.is_some())?;
        let scorer = scorer.filter(|_| params.ranking == Ranking::Learned);
        let mut params = params;
        params.sampler.cancel = request.cancel.clone();
        let motion = request.motion.resolve()?;
        let reach = request
            .reach
            .as_ref()
            .map(|reach| reach.resolve(&self.robots))
            .transpose()?;
        let world_from_camera = request
            .world_from_camera
            .unwrap_or_else(Isometry3::identity);
        let support_in_camera = request
            .support_plane
            .map(|plane| support_in_camera(&plane, &world_from_camera))
            .transpose()?;
        Ok(Call {
            frame: request.frame,
            world_from_camera,
            workspace: request.workspace,
            support_in_camera,
            target: request.target,
            gripper,
            perception,
            params,
            motion,
            reach,
            scorer,
            cancel: request.cancel,
        })
    }

    /// Decode → perceive → plan → place → reach, then shows the call to the observer.
    fn run(&self, call: Call) -> Result<PlanOut, PlanningError> {
        let Call {
            frame,
            world_from_camera,
            workspace,
            support_in_camera,
            target,
            gripper,
            perception,
            mut params,
            motion,
            reach,
            scorer,
            cancel,
        } = call;
        let stop = || {
            if cancel.is_cancelled() {
                Err(PlanningError::Cancelled)
            } else {
                Ok(())
            }
        };
        let mut cloud = frame.decode()?;
        stop()?;
        let start = Instant::now();
        let depth_scale = support_in_camera
            .and_then(|plane| graspd_perception::depth_scale(&cloud.points_in_camera, &plane));
        if let Some(scale) = depth_scale {
            graspd_perception::undo_depth_scale(&mut cloud.points_in_camera, scale.factor);
        }
        let depth_scale_time = support_in_camera.map(|_| start.elapsed());
        // What the camera saw free, from the depth image (or the cloud's virtual image).
        let start = Instant::now();
        let intrinsics = match &frame {
            Frame::Depth { intrinsics, .. } => Some(*intrinsics),
            Frame::Cloud { .. } => None,
        };
        let view = graspd_perception::depth_view(&cloud, intrinsics.as_ref(), &world_from_camera);
        let view_time = start.elapsed();
        stop()?;
        let observed = self.observer.is_on();
        let input_in_world = if observed {
            let pose: Isometry3<f32> = world_from_camera.cast();
            cloud.points_in_camera.iter().map(|p| pose * p).collect()
        } else {
            Vec::new()
        };
        let scene = graspd_perception::perceive(
            cloud,
            &world_from_camera,
            workspace.as_ref(),
            &perception,
        )?;
        // Perception's stages, "decode" first (and the depth scale after it), then the view
        // built beside them.
        let mut timings = scene.timings().to_vec();
        if let Some(elapsed) = depth_scale_time {
            timings.insert(timings.len().min(1), ("depth_scale", elapsed));
        }
        timings.push(("view", view_time));

        let start = Instant::now();
        let mut grasp_scene = grasp_scene(&scene, target.as_ref())?;
        grasp_scene.view = view;
        timings.push(("index", start.elapsed()));

        let wanted = params.max_grasps;
        // Recording draws every candidate and every refused frame; nothing else changes.
        params.sampler.keep_rejected = observed;
        // The hand is checked along the approach it will move along.
        params.sampler.pregrasp_distance = motion.pregrasp_distance as f32;
        if reach.is_some() {
            // Ask for more: some will be out of the arm's reach.
            params.max_grasps = wanted.saturating_mul(3);
        }
        let planning = graspd_grasp::plan(
            &grasp_scene,
            &gripper,
            &params,
            &scene.camera_in_world(),
            scorer.as_ref().map(|(_, scorer)| scorer.as_ref()),
        );
        // The token first: a planner stopped by it answers as every other stage does.
        stop()?;
        let planning = planning?;
        timings.extend(planning.stages.iter().copied());
        let Planning {
            grasps: planned,
            mut counts,
            scored,
            rejected,
            ..
        } = planning;

        let start = Instant::now();
        let (grasps, unreachable) =
            keep_reachable(planned, &gripper, &motion, reach.as_ref(), wanted, &cancel);
        stop()?;
        if reach.is_some() {
            timings.push(("reachability", start.elapsed()));
        }
        counts.unreachable = unreachable;
        // The planner kept more when the arm must reach them; what is kept is what returns.
        counts.kept = u32::try_from(grasps.len()).unwrap_or(u32::MAX);
        let out = PlanOut {
            grasps,
            timings,
            perception: *scene.counts(),
            counts,
            table: scene.table().copied(),
            depth_scale,
            ranking: params.ranking,
            motion,
            gripper,
            world_from_camera,
            grasp_model: scorer.map(|(name, _)| name),
            feature_spec: params.features.then_some(graspd_grasp::FEATURE_SPEC),
        };
        if observed {
            self.observer.observe(&PlanRecord {
                input_in_world: &input_in_world,
                scene: &scene,
                scored: &scored,
                rejected: &rejected,
                out: &out,
            });
        }
        Ok(out)
    }
}

/// The world-frame support plane in the camera frame (normal towards the camera), refused
/// unless the camera is above it.
fn support_in_camera(
    plane: &Plane,
    world_from_camera: &Isometry3<f64>,
) -> Result<Plane, PlanningError> {
    let camera_from_world: Isometry3<f32> = world_from_camera.inverse().cast();
    let normal = camera_from_world.rotation * plane.normal;
    // The camera origin's height above the plane is the camera-frame offset.
    let height = plane.signed_distance(&Point3::from(
        world_from_camera.translation.vector.cast::<f32>(),
    ));
    if height.is_nan() || height <= 0.0 {
        return Err(PlanningError::setting(
            "support_plane_in_world",
            format!(
                "the camera must be above the plane (its normal pointing up, towards the camera); it is {height:.3} m along the normal"
            ),
        ));
    }
    Ok(Plane { normal, d: height })
}

/// The grasp scene of a perceived scene: candidates come from the target's points, or from
/// every point of a clustered object.
fn grasp_scene(scene: &Scene, target: Option<&TargetSpec>) -> Result<GraspScene, PlanningError> {
    let sample_from = match target {
        Some(target) => scene.select_target(&target.target())?.indices,
        None => (0..scene.points().len() as u32)
            .filter(|&i| scene.labels().get(i as usize).is_some_and(Option::is_some))
            .collect(),
    };
    let normals = scene.normals().iter().map(|n| n.into_inner()).collect();
    let mut grasp_scene = GraspScene::new(
        scene.points().to_vec(),
        normals,
        scene.labels().to_vec(),
        scene.table().copied(),
    )?;
    grasp_scene.sample_from = Some(sample_from);
    Ok(grasp_scene)
}

/// The first `wanted` grasps placed as the hand, and with `reach`, only those the arm reaches;
/// also how many were dropped as unreachable.
fn keep_reachable(
    planned: Vec<PlannedGrasp>,
    gripper: &Gripper,
    motion: &GraspMotion,
    reach: Option<&Reach>,
    wanted: usize,
    cancel: &Cancel,
) -> (Vec<GraspOut>, u32) {
    // The robot's chain with this gripper's TCP, once per call.
    let chain = reach.map(|reach| (reach, reach.tcp_chain(gripper)));
    let mut grasps = Vec::new();
    let mut unreachable = 0_u32;
    for grasp in planned {
        if grasps.len() >= wanted || cancel.is_cancelled() {
            break;
        }
        let mut out = GraspOut::place(grasp, gripper, motion);
        if let Some((reach, chain)) = &chain {
            match chain
                .as_ref()
                .and_then(|chain| reach.path(chain, &out.motion))
            {
                Some(path) => out.reach = Some(path),
                None => {
                    unreachable += 1;
                    continue;
                }
            }
        }
        grasps.push(out);
    }
    (grasps, unreachable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tcp_sits_behind_the_fingertips_with_tool_axes() {
        let gripper = Gripper::franka_hand();
        let grasp_from_tcp = grasp_from_tcp(&gripper, 0.03);
        // Tool z is the approach (grasp x), tool y the closing axis (grasp y).
        let z = grasp_from_tcp.rotation * nalgebra::Vector3::z();
        let y = grasp_from_tcp.rotation * nalgebra::Vector3::y();
        assert!((z - nalgebra::Vector3::x()).norm() < 1e-12);
        assert!((y - nalgebra::Vector3::y()).norm() < 1e-12);
        let origin = grasp_from_tcp * nalgebra::Point3::origin();
        assert!((origin.x - f64::from(0.03 - gripper.tcp_to_fingertip)).abs() < 1e-9);
    }
}
