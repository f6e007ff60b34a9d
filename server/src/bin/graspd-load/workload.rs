//! The requests a run sends, made once before it starts: SolveIK targets that have solutions
//! (the server's forward kinematics of random joint vectors within the robot's limits), random
//! observations of the policy's size for StepPolicy, and full 640×480 D435-like depth frames of
//! random boxes on a table for PlanGrasps. Each call takes the next prepared request in turn.
//! The faults of a soak are prepared too: malformed requests of every RPC (`invalid`), requests
//! past the server's default limits (`oversized`), and full frames whose connection the client
//! closes after a few milliseconds (`disconnect`).

use std::time::Duration;

use anyhow::{Context as _, bail};
use bytes::Bytes;
use graspd::rpc::convert::{camera_intrinsics, pose};
use graspd::rpc::pb;
use graspd::rpc::pb::grasp_planner_client::GraspPlannerClient;
use graspd_perception::synthetic::{Primitive, SyntheticScene};
use nalgebra::{Isometry3, Point3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use tonic::transport::Channel;

use crate::mix::{Mix, Rpc};

/// What to prepare.
#[derive(Debug, Clone)]
pub struct WorkloadSpec {
    /// The robot of SolveIK calls.
    pub robot: String,
    /// How many distinct SolveIK targets.
    pub ik_targets: usize,
    /// The policy of StepPolicy calls.
    pub policy: String,
    /// How many distinct observations.
    pub observations: usize,
    /// How many distinct depth frames.
    pub frames: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

/// One prepared request.
#[derive(Debug, Clone)]
pub enum Call {
    /// A SolveIK request.
    SolveIk(pb::SolveIkRequest),
    /// A PlanGrasps request (its frame's bytes are shared, not copied).
    PlanGrasps(Box<pb::PlanGraspsRequest>),
    /// A StepPolicy request.
    StepPolicy(pb::StepPolicyRequest),
    /// A PlanGrasps request sent on a connection of its own, which the client closes after the
    /// given time unless the answer came first.
    Disconnect(Box<pb::PlanGraspsRequest>, Duration),
}

/// Pixels of the oversized depth image: past the default `max_image_pixels` (1 400 000).
const OVERSIZED_PIXELS: (u32, u32) = (1600, 1000);
/// IK targets of the oversized SolveIK: past the default `max_ik_targets` (4096).
const OVERSIZED_TARGETS: usize = 5000;
/// Bytes of the oversized cloud: past the default `max_message_bytes` (64 MiB).
const OVERSIZED_MESSAGE_BYTES: usize = 66 << 20;

/// The prepared requests of every RPC the mix sends.
#[derive(Debug, Default)]
pub struct Workload {
    robot: String,
    targets: Vec<pb::Pose>,
    policy: String,
    observations: Vec<Vec<f32>>,
    frames: Vec<pb::PlanGraspsRequest>,
    invalid: Vec<Call>,
    oversized: Vec<Call>,
}

impl Workload {
    /// Asks the server what it needs (robots, FK, models) and renders the frames.
    pub async fn prepare(
        client: &mut GraspPlannerClient<Channel>,
        mix: &Mix,
        spec: &WorkloadSpec,
    ) -> anyhow::Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let mut workload = Self {
            robot: spec.robot.clone(),
            policy: spec.policy.clone(),
            ..Self::default()
        };
        if mix.sends(Rpc::SolveIk) {
            workload.targets = ik_targets(client, spec, &mut rng).await?;
        }
        if mix.sends(Rpc::StepPolicy) {
            workload.observations = observations(client, spec, &mut rng).await?;
        }
        if mix.sends(Rpc::PlanGrasps) || mix.sends(Rpc::Disconnect) {
            workload.frames = (0..spec.frames.max(1))
                .map(|i| plan_request(&mut rng, spec.seed.wrapping_add(i as u64)))
                .collect();
        }
        if mix.sends(Rpc::Invalid) {
            workload.invalid = invalid_requests(&spec.robot, &spec.policy);
        }
        if mix.sends(Rpc::Oversized) {
            workload.oversized = oversized_requests(&spec.robot);
        }
        Ok(workload)
    }

    /// The `i`-th request of `rpc` (requests taken in turn), or `None` when none was prepared.
    pub fn call(&self, rpc: Rpc, i: u64) -> Option<Call> {
        fn nth<T>(items: &[T], i: u64) -> Option<&T> {
            let n = u64::try_from(items.len()).ok().filter(|&n| n > 0)?;
            items.get(usize::try_from(i % n).ok()?)
        }
        match rpc {
            Rpc::SolveIk => nth(&self.targets, i).map(|target| {
                Call::SolveIk(pb::SolveIkRequest {
                    robot: self.robot.clone(),
                    targets_in_base: vec![*target],
                    ..Default::default()
                })
            }),
            Rpc::PlanGrasps => {
                nth(&self.frames, i).map(|request| Call::PlanGrasps(Box::new(request.clone())))
            }
            Rpc::StepPolicy => nth(&self.observations, i).map(|obs| {
                Call::StepPolicy(pb::StepPolicyRequest {
                    model: self.policy.clone(),
                    observations: obs.clone(),
                    batch_size: 1,
                })
            }),
            Rpc::Invalid => nth(&self.invalid, i).cloned(),
            Rpc::Oversized => nth(&self.oversized, i).cloned(),
            Rpc::Disconnect => nth(&self.frames, i).map(|request| {
                // 1-40 ms: before a full frame is planned, at every stage of it.
                let cut = Duration::from_millis(1 + (i.wrapping_mul(7919) % 40));
                Call::Disconnect(Box::new(request.clone()), cut)
            }),
        }
    }

    /// The depth frames' points (valid or not), for the log.
    pub fn frame_pixels(&self) -> Option<u64> {
        self.frames
            .first()
            .and_then(|request| match &request.input {
                Some(pb::plan_grasps_request::Input::DepthImage(image)) => image
                    .intrinsics
                    .map(|k| u64::from(k.width) * u64::from(k.height)),
                _ => None,
            })
    }
}

/// FK of random joint vectors within the robot's limits: targets the solver can reach.
async fn ik_targets(
    client: &mut GraspPlannerClient<Channel>,
    spec: &WorkloadSpec,
    rng: &mut ChaCha8Rng,
) -> anyhow::Result<Vec<pb::Pose>> {
    let robots = client
        .list_robots(pb::ListRobotsRequest {})
        .await
        .context("ListRobots")?
        .into_inner()
        .robots;
    let Some(robot) = robots.iter().find(|r| r.name == spec.robot) else {
        let names: Vec<&str> = robots.iter().map(|r| r.name.as_str()).collect();
        bail!(
            "--robot: the server has no robot `{}` (it has: {})",
            spec.robot,
            names.join(", ")
        );
    };
    let configurations = (0..spec.ik_targets.max(1))
        .map(|_| pb::JointPositions {
            positions: robot
                .joints
                .iter()
                .map(|joint| {
                    let (low, high) = limits(joint);
                    rng.random_range(low..high)
                })
                .collect(),
        })
        .collect();
    let results = client
        .forward_kinematics(pb::ForwardKinematicsRequest {
            robot: spec.robot.clone(),
            configurations,
            all_links: false,
            tip_from_tcp: None,
        })
        .await
        .context("ForwardKinematics of the SolveIK targets")?
        .into_inner()
        .results;
    let targets: Vec<pb::Pose> = results.into_iter().filter_map(|r| r.tcp_in_base).collect();
    if targets.is_empty() {
        bail!(
            "ForwardKinematics returned no TCP pose for `{}`",
            spec.robot
        );
    }
    Ok(targets)
}

/// A joint's range to draw from: its limits, or one turn each way when they are not finite.
fn limits(joint: &pb::Joint) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    if joint.lower.is_finite() && joint.upper.is_finite() && joint.upper > joint.lower {
        (joint.lower, joint.upper)
    } else {
        (-pi, pi)
    }
}

/// Uniform observations in [-1, 1] of the policy's size.
async fn observations(
    client: &mut GraspPlannerClient<Channel>,
    spec: &WorkloadSpec,
    rng: &mut ChaCha8Rng,
) -> anyhow::Result<Vec<Vec<f32>>> {
    let models = client
        .list_models(pb::ListModelsRequest {})
        .await
        .context("ListModels")?
        .into_inner()
        .models;
    let policy = i32::from(pb::ModelKind::Policy);
    let Some(model) = models
        .iter()
        .find(|m| m.name == spec.policy && m.kind == policy)
    else {
        let names: Vec<&str> = models
            .iter()
            .filter(|m| m.kind == policy)
            .map(|m| m.name.as_str())
            .collect();
        bail!(
            "--policy: the server has no policy `{}` (it has: {})",
            spec.policy,
            names.join(", ")
        );
    };
    let dim = usize::try_from(model.input_dim).context("policy input size")?;
    Ok((0..spec.observations.max(1))
        .map(|_| (0..dim).map(|_| rng.random_range(-1.0_f32..=1.0)).collect())
        .collect())
}

/// Malformed requests of every RPC, each one the client's fault (INVALID_ARGUMENT or NOT_FOUND
/// is the right answer; OK or INTERNAL is a server bug).
fn invalid_requests(robot: &str, policy: &str) -> Vec<Call> {
    let solve = |robot: &str, targets: Vec<pb::Pose>| {
        Call::SolveIk(pb::SolveIkRequest {
            robot: robot.to_owned(),
            targets_in_base: targets,
            ..Default::default()
        })
    };
    let step = |model: &str, observations: Vec<f32>, batch_size: u32| {
        Call::StepPolicy(pb::StepPolicyRequest {
            model: model.to_owned(),
            observations,
            batch_size,
        })
    };
    // A 64 × 48 uint16 image, its `bytes` not necessarily the size its intrinsics say.
    let small = |fx: f64, bytes: usize, depth_scale: f64| {
        depth_image(square_pixels(64, 48, fx), vec![0; bytes], depth_scale)
    };
    let valid = 64 * 48 * 2;
    let with = |change: fn(&mut pb::PlanGraspsRequest)| {
        let mut request = pb::PlanGraspsRequest {
            input: Some(pb::plan_grasps_request::Input::DepthImage(small(
                60.0, valid, 0.001,
            ))),
            ..Default::default()
        };
        change(&mut request);
        Call::PlanGrasps(Box::new(request))
    };
    vec![
        solve("no-such-robot", vec![target(0.4, 0.0, 0.3)]),
        solve(robot, vec![target(f64::NAN, 0.0, f64::INFINITY)]),
        solve(robot, Vec::new()),
        step("no-such-policy", vec![0.0; 8], 1),
        step(policy, vec![0.0; 7], 2),
        step(policy, Vec::new(), 0),
        Call::PlanGrasps(Box::default()),
        plan_depth(small(60.0, valid - 1, 0.001)),
        plan_depth(small(-60.0, valid, 0.001)),
        plan_depth(small(60.0, valid, f64::NAN)),
        plan_depth(depth_image(square_pixels(0, 48, 60.0), Vec::new(), 0.001)),
        plan_cloud(vec![0; 12 * 100 + 5]),
        with(|r| {
            r.grasp = Some(pb::GraspParams {
                friction: f64::NAN,
                ..Default::default()
            });
        }),
        with(|r| {
            r.workspace_in_world = Some(pb::Box3 {
                min: Some(pb::Vector3 {
                    x: 1.0,
                    y: 1.0,
                    z: 1.0,
                }),
                max: Some(pb::Vector3::default()),
            });
        }),
    ]
}

/// Requests past the server's default limits: RESOURCE_EXHAUSTED (or, for a message past the
/// transport's size limit, the transport's refusal) is the right answer.
fn oversized_requests(robot: &str) -> Vec<Call> {
    let (width, height) = OVERSIZED_PIXELS;
    let pixels = (width * height * 2) as usize;
    vec![
        Call::SolveIk(pb::SolveIkRequest {
            robot: robot.to_owned(),
            targets_in_base: vec![target(0.4, 0.1, 0.3); OVERSIZED_TARGETS],
            ..Default::default()
        }),
        plan_depth(depth_image(
            square_pixels(width, height, 900.0),
            vec![0x20_u8; pixels],
            0.001,
        )),
        plan_cloud(vec![0_u8; OVERSIZED_MESSAGE_BYTES]),
    ]
}

/// A target pose at (x, y, z) with the identity orientation.
fn target(x: f64, y: f64, z: f64) -> pb::Pose {
    pose(&Isometry3::translation(x, y, z))
}

/// Pinhole intrinsics of `width × height` with square pixels `fx` and a centred principal point.
fn square_pixels(width: u32, height: u32, fx: f64) -> pb::CameraIntrinsics {
    pb::CameraIntrinsics {
        width,
        height,
        fx,
        fy: fx,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
    }
}

/// A uint16 depth image, `depth_scale` metres a unit.
fn depth_image(
    intrinsics: pb::CameraIntrinsics,
    data: Vec<u8>,
    depth_scale: f64,
) -> pb::DepthImage {
    pb::DepthImage {
        intrinsics: Some(intrinsics),
        encoding: i32::from(pb::DepthEncoding::Uint16),
        data: Bytes::from(data),
        depth_scale,
        rgb: Bytes::new(),
    }
}

/// A PlanGrasps call on `image`, every other field left to the server.
fn plan_depth(image: pb::DepthImage) -> Call {
    Call::PlanGrasps(Box::new(pb::PlanGraspsRequest {
        input: Some(pb::plan_grasps_request::Input::DepthImage(image)),
        ..Default::default()
    }))
}

/// A PlanGrasps call on the packed cloud `xyz`, every other field left to the server.
fn plan_cloud(xyz: Vec<u8>) -> Call {
    Call::PlanGrasps(Box::new(pb::PlanGraspsRequest {
        input: Some(pb::plan_grasps_request::Input::PointCloud(pb::PointCloud {
            xyz: Bytes::from(xyz),
            rgb: Bytes::new(),
        })),
        ..Default::default()
    }))
}

/// A D435 (640 × 480, fx = fy = 385, noisy) 0.5–0.7 m above the table, 40–70° from it, from a
/// random side, over 3–5 random boxes that fit a parallel gripper.
fn scene(rng: &mut ChaCha8Rng, seed: u64) -> SyntheticScene {
    let boxes = rng.random_range(3..=5);
    let primitives = (0..boxes)
        .map(|_| {
            let centre = (rng.random_range(-0.15..0.15), rng.random_range(-0.15..0.15));
            let half = (rng.random_range(0.015..0.04), rng.random_range(0.015..0.04));
            let height = rng.random_range(0.02..0.10);
            Primitive::Box {
                min: Point3::new(centre.0 - half.0, centre.1 - half.1, 0.0),
                max: Point3::new(centre.0 + half.0, centre.1 + half.1, height),
            }
        })
        .collect();
    let tilt = rng.random_range(40f64..70.0).to_radians();
    let height = rng.random_range(0.5..0.7);
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let reach = height / tilt.tan();
    let eye = Point3::new(reach * azimuth.sin(), -reach * azimuth.cos(), height);
    SyntheticScene::d435_at(&eye, &Point3::origin(), primitives, seed)
}

/// A full-frame PlanGrasps request: the rendered depth image (uint16 millimetres), its
/// intrinsics and the camera pose, every other setting at the server's default.
fn plan_request(rng: &mut ChaCha8Rng, seed: u64) -> pb::PlanGraspsRequest {
    let scene = scene(rng, seed);
    let k = scene.intrinsics;
    let depth = scene.render().uint16_millimetres();
    pb::PlanGraspsRequest {
        input: Some(pb::plan_grasps_request::Input::DepthImage(depth_image(
            camera_intrinsics(&k),
            depth,
            0.001,
        ))),
        world_from_camera: Some(pose(&scene.world_from_camera)),
        seed,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_full_d435_depth_images() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let request = plan_request(&mut rng, 1);
        let Some(pb::plan_grasps_request::Input::DepthImage(image)) = &request.input else {
            panic!("not a depth image");
        };
        assert_eq!(image.data.len(), 640 * 480 * 2);
        let valid = image
            .data
            .chunks_exact(2)
            .filter(|px| u16::from_le_bytes([px[0], px[1]]) > 0)
            .count();
        assert!(valid > 250_000, "{valid} valid pixels");
        assert!(request.world_from_camera.is_some());
    }

    #[test]
    fn calls_take_prepared_requests_in_turn() {
        let workload = Workload {
            robot: "ur5e".into(),
            targets: vec![pb::Pose::default(); 3],
            ..Workload::default()
        };
        assert!(
            matches!(workload.call(Rpc::SolveIk, 7), Some(Call::SolveIk(r)) if r.targets_in_base.len() == 1)
        );
        assert!(workload.call(Rpc::StepPolicy, 0).is_none());
        assert!(workload.call(Rpc::PlanGrasps, 0).is_none());
    }

    #[test]
    fn faults_are_prepared_for_every_rpc() {
        let workload = Workload {
            frames: vec![pb::PlanGraspsRequest::default()],
            invalid: invalid_requests("ur5e", "grasp_lift"),
            oversized: oversized_requests("ur5e"),
            ..Workload::default()
        };
        let kinds = |rpc| {
            let n = if rpc == Rpc::Invalid { 14 } else { 3 };
            (0..n)
                .filter_map(|i| workload.call(rpc, i))
                .map(|call| std::mem::discriminant(&call))
                .collect::<std::collections::HashSet<_>>()
                .len()
        };
        assert_eq!(kinds(Rpc::Invalid), 3, "SolveIK, StepPolicy and PlanGrasps");
        assert_eq!(kinds(Rpc::Oversized), 2, "SolveIK and PlanGrasps");
        let Some(Call::SolveIk(batch)) = workload.call(Rpc::Oversized, 0) else {
            panic!("the first oversized call is a SolveIK batch");
        };
        assert!(batch.targets_in_base.len() > 4096);
        let cuts: Vec<Duration> = (0..100)
            .filter_map(|i| match workload.call(Rpc::Disconnect, i) {
                Some(Call::Disconnect(_, cut)) => Some(cut),
                _ => None,
            })
            .collect();
        assert_eq!(cuts.len(), 100);
        assert!(cuts.iter().all(|c| (1..=40).contains(&c.as_millis())));
        assert!(cuts.iter().collect::<std::collections::HashSet<_>>().len() > 20);
    }
}
