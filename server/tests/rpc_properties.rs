//! Property tests at the RPC boundary: random requests of every kind, valid and not, sent to the
//! service's handlers in process; every answer is OK or one of the documented refusals
//! (INVALID_ARGUMENT, NOT_FOUND, RESOURCE_EXHAUSTED, FAILED_PRECONDITION, ALREADY_EXISTS), never
//! INTERNAL, UNKNOWN or a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use graspd::config::HeavyPriority;
use graspd::learned::{ModelRegistry, ServedModels};
use graspd::limits::Limits;
use graspd::rpc::heavy::HeavyPool;
use graspd::rpc::pb::grasp_planner_server::GraspPlanner;
use graspd::rpc::{Planner, pb};
use graspd_pipeline::{Pipeline, RobotRegistry, Scorers, Unobserved};
use proptest::prelude::*;
use tonic::{Code, Request, Status};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One planner with the shipped robots and models, and a runtime to call it on.
fn service() -> &'static (Planner, tokio::runtime::Runtime) {
    static SERVICE: OnceLock<(Planner, tokio::runtime::Runtime)> = OnceLock::new();
    SERVICE.get_or_init(|| {
        let robots = RobotRegistry::with_builtins(&repo().join("robots")).unwrap();
        let models_dir = repo().join("models");
        let registry = ModelRegistry::load_dir(&models_dir, tch::Device::Cpu);
        let pipeline = Pipeline::new(Arc::new(robots), Scorers::none(), Arc::new(Unobserved));
        let served = ServedModels::new(registry, models_dir, tch::Device::Cpu, None);
        let heavy = Arc::new(HeavyPool::new(2, HeavyPriority::Normal).unwrap());
        let planner = Planner::new(Arc::new(served), pipeline, heavy, Limits::default());
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        (planner, runtime)
    })
}

/// The codes a request may be answered with.
fn documented(result: Result<(), Status>) -> Result<(), TestCaseError> {
    match result {
        Ok(()) => Ok(()),
        Err(status) => {
            let allowed = matches!(
                status.code(),
                Code::InvalidArgument
                    | Code::NotFound
                    | Code::ResourceExhausted
                    | Code::FailedPrecondition
                    | Code::AlreadyExists
            );
            prop_assert!(allowed, "{:?}: {}", status.code(), status.message());
            prop_assert!(!status.message().is_empty(), "a refusal says why");
            Ok(())
        }
    }
}

/// A number that is often ordinary and sometimes not.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -2.0..2.0_f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
        1 => prop::num::f64::ANY,
    ]
}

fn pose() -> impl Strategy<Value = Option<pb::Pose>> {
    prop::option::weighted(
        0.9,
        (
            prop::collection::vec(number(), 3),
            prop::collection::vec(number(), 4),
            any::<bool>(),
        )
            .prop_map(|(t, q, translation)| pb::Pose {
                translation: translation.then_some(pb::Vector3 {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                }),
                rotation: Some(pb::Quaternion {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                }),
            }),
    )
}

fn robot() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("ur5e".to_owned()),
        Just("panda".to_owned()),
        Just("ur5".to_owned()),
        Just(String::new()),
        "[a-z]{1,8}",
    ]
}

fn joints() -> impl Strategy<Value = pb::JointPositions> {
    prop::collection::vec(number(), 0..9).prop_map(|positions| pb::JointPositions { positions })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn solve_ik_answers_only_documented_codes(
        robot in robot(),
        targets in prop::collection::vec(pose(), 0..5),
        seed in prop::option::of(joints()),
        mode in -1..5_i32,
        all_solutions: bool,
        position_tolerance in number(),
        orientation_tolerance in number(),
        timeout_us in prop_oneof![Just(0_u32), 1..200_000_u32],
        tip_from_tcp in prop::option::weighted(0.2, pose()),
    ) {
        let request = pb::SolveIkRequest {
            robot,
            targets_in_base: targets.into_iter().map(|p| p.unwrap_or_default()).collect(),
            seed,
            mode,
            all_solutions,
            position_tolerance,
            orientation_tolerance,
            timeout_us,
            tip_from_tcp: tip_from_tcp.flatten(),
            random_seed: 7,
        };
        let (planner, runtime) = service();
        documented(runtime.block_on(planner.solve_ik(Request::new(request))).map(drop))?;
    }

    #[test]
    fn forward_kinematics_answers_only_documented_codes(
        robot in robot(),
        configurations in prop::collection::vec(joints(), 0..4),
        all_links: bool,
        tip_from_tcp in prop::option::weighted(0.2, pose()),
    ) {
        let request = pb::ForwardKinematicsRequest {
            robot,
            configurations,
            all_links,
            tip_from_tcp: tip_from_tcp.flatten(),
        };
        let (planner, runtime) = service();
        documented(
            runtime.block_on(planner.forward_kinematics(Request::new(request))).map(drop),
        )?;
    }

    #[test]
    fn plan_grasps_answers_only_documented_codes(
        cloud in prop::option::of(prop::collection::vec(any::<u8>(), 0..3000)),
        width in 0..80_u32,
        height in 0..80_u32,
        k in prop::collection::vec(number(), 4),
        encoding in -1..4_i32,
        depth in prop::collection::vec(any::<u8>(), 0..20_000),
        depth_scale in number(),
        ranking in -1..5_i32,
        max_grasps in prop_oneof![Just(0_u32), 1..200_u32],
        num_samples in prop_oneof![Just(0_u32), 1..30_000_u32],
        friction in number(),
        world_from_camera in pose(),
        gripper in prop_oneof![Just(String::new()), Just("robotiq_2f85".to_owned()), "[a-z]{1,6}"],
        grasp_model in prop_oneof![Just(String::new()), "[a-z]{1,6}"],
        return_features: bool,
    ) {
        use pb::plan_grasps_request::{Gripper, Input};
        let input = match cloud {
            Some(xyz) => Input::PointCloud(pb::PointCloud { xyz: xyz.into(), rgb: Vec::new().into() }),
            None => Input::DepthImage(pb::DepthImage {
                intrinsics: Some(pb::CameraIntrinsics {
                    width, height, fx: k[0], fy: k[1], cx: k[2], cy: k[3],
                }),
                encoding,
                data: depth.into(),
                depth_scale,
                rgb: Vec::new().into(),
            }),
        };
        let request = pb::PlanGraspsRequest {
            input: Some(input),
            world_from_camera,
            gripper: (!gripper.is_empty()).then_some(Gripper::GripperName(gripper)),
            grasp: Some(pb::GraspParams { num_samples, friction, ..Default::default() }),
            ranking,
            grasp_model,
            max_grasps,
            seed: 3,
            return_features,
            ..Default::default()
        };
        let (planner, runtime) = service();
        documented(runtime.block_on(planner.plan_grasps(Request::new(request))).map(drop))?;
    }

    #[test]
    fn register_robot_answers_only_documented_codes(
        name in prop_oneof![Just("arm".to_owned()), Just("ur5e".to_owned()), ".{0,12}"],
        cut in 0.0..1.0_f64,
        garbage in ".{0,64}",
        base_link in prop_oneof![Just("base_link".to_owned()), ".{0,8}"],
        tip_link in prop_oneof![Just("tool0".to_owned()), ".{0,8}"],
        tip_from_tcp in prop::option::weighted(0.3, pose()),
        replace: bool,
    ) {
        // A real URDF cut somewhere and followed by noise, or kept whole.
        let urdf = std::fs::read_to_string(repo().join("robots/ur5e.urdf")).unwrap();
        let at = urdf.floor_char_boundary((urdf.len() as f64 * cut) as usize);
        let urdf = if cut > 0.8 { urdf } else { format!("{}{garbage}", &urdf[..at]) };
        let request = pb::RegisterRobotRequest {
            name, urdf, base_link, tip_link, tip_from_tcp: tip_from_tcp.flatten(), replace,
        };
        let (planner, runtime) = service();
        documented(runtime.block_on(planner.register_robot(Request::new(request))).map(drop))?;
    }

    #[test]
    fn step_policy_answers_only_documented_codes(
        model in prop_oneof![Just("grasp_lift".to_owned()), Just(String::new()), "[a-z]{1,8}"],
        observations in prop::collection::vec(prop_oneof![
            8 => -3.0..3.0_f32, 1 => Just(f32::NAN), 1 => Just(f32::INFINITY)], 0..100),
        batch_size in 0..6_u32,
    ) {
        let request = pb::StepPolicyRequest { model, observations, batch_size };
        let (planner, runtime) = service();
        documented(runtime.block_on(planner.step_policy(Request::new(request))).map(drop))?;
    }
}
