//! The `rpc_requests` target: bytes decoded as one RPC's protobuf request and sent to the
//! service's handler in process, on a current-thread runtime. Every answer must be OK or one
//! of the documented refusals (INVALID_ARGUMENT, NOT_FOUND, RESOURCE_EXHAUSTED,
//! FAILED_PRECONDITION, ALREADY_EXISTS, CANCELLED) with a message, never INTERNAL, UNKNOWN or a
//! panic, and an answer has one result per target or configuration asked for.
//!
//! Input: a selector byte (its value modulo 8 picks the RPC, [`Rpc`]), then the request's
//! protobuf bytes; bytes that do not decode are not a request and are skipped. StreamPolicy
//! reads a sequence of messages instead, each a length byte then the protobuf bytes, sent as one
//! client stream. RegisterRobot with the selector's top bit set ([`SESSION`]) reads a
//! little-endian `u16` length, that many bytes of RegisterRobotRequest, then a SolveIkRequest
//! sent for the registered robot.
//!
//! The planner serves the shipped robots and models under tighter [`limits`] than a server's
//! defaults, so that one execution stays within milliseconds and the refusals past a limit are
//! reached by small inputs. RegisterRobot changes the registry, so each one goes to a planner of
//! its own over a fresh registry (the DH built-ins only, cheap to load), which, when the robot
//! was registered, then answers ForwardKinematics, SolveIK (the session's request, or IK of the
//! pose at mid-limits) and ListRobots for it.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use bytes::Bytes;
use graspd::config::HeavyPriority;
use graspd::learned::{ModelRegistry, ServedModels};
use graspd::limits::Limits;
use graspd::rpc::call::code_name;
use graspd::rpc::heavy::HeavyPool;
use graspd::rpc::pb::grasp_planner_server::GraspPlanner;
use graspd::rpc::{Planner, pb};
use graspd_pipeline::{Pipeline, RobotRegistry, Scorers, Unobserved};
use prost::Message;
use tokio_stream::StreamExt;
use tonic::{Code, Request, Response, Status};

use crate::Reached;

/// Longest request read, bytes.
pub const MAX_REQUEST: usize = 256 * 1024;
/// Most messages of one StreamPolicy call.
pub const MAX_STREAM_MESSAGES: usize = 16;

/// The RPC a selector picks (its value modulo 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Rpc {
    /// SolveIK.
    SolveIk = 0,
    /// ForwardKinematics.
    ForwardKinematics = 1,
    /// RegisterRobot.
    RegisterRobot = 2,
    /// ListRobots.
    ListRobots = 3,
    /// PlanGrasps.
    PlanGrasps = 4,
    /// StepPolicy.
    StepPolicy = 5,
    /// StreamPolicy.
    StreamPolicy = 6,
    /// ListModels.
    ListModels = 7,
}

/// The selector bit that makes a RegisterRobot input a session: registration, then SolveIK.
pub const SESSION: u8 = 0x80;

/// The limits the fuzzed planner enforces: small enough that every call is cheap.
#[must_use]
pub fn limits() -> Limits {
    Limits {
        max_cloud_points: 20_000,
        max_image_pixels: 20_000,
        max_ik_targets: 16,
        max_ik_timeout_us: 5_000,
        max_urdf_bytes: 256 * 1024,
        max_urdf_joints: 128,
    }
}

struct Service {
    planner: Planner,
    models: Arc<ServedModels>,
    /// The plan threads every planner of the harness shares.
    heavy: Arc<HeavyPool>,
    runtime: tokio::runtime::Runtime,
    /// A robots folder with the DH built-ins only, for RegisterRobot's fresh registries.
    scratch_robots: PathBuf,
}

fn service() -> &'static Service {
    static SERVICE: OnceLock<Service> = OnceLock::new();
    SERVICE.get_or_init(|| {
        let root = crate::repo_dir();
        graspd::learned::set_cpu_threads(1);
        let robots = RobotRegistry::with_builtins(&crate::robots_dir())
            .unwrap_or_else(|err| unusable("the shipped robots", &err));
        let models_dir = root.join("models");
        let registry = ModelRegistry::load_dir(&models_dir, tch::Device::Cpu);
        let models = Arc::new(ServedModels::new(
            registry,
            models_dir,
            tch::Device::Cpu,
            None,
        ));
        let pipeline = Pipeline::new(Arc::new(robots), Scorers::none(), Arc::new(Unobserved));
        let heavy = Arc::new(
            HeavyPool::new(1, HeavyPriority::Normal)
                .unwrap_or_else(|err| unusable("the planner's threads", &err)),
        );
        let planner = Planner::new(Arc::clone(&models), pipeline, Arc::clone(&heavy), limits());
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap_or_else(|err| unusable("a runtime", &err));
        let scratch_robots =
            scratch_robots().unwrap_or_else(|err| unusable("a robots folder", &err));
        Service {
            planner,
            models,
            heavy,
            runtime,
            scratch_robots,
        }
    })
}

/// The harness cannot start: a broken checkout, not a finding.
#[allow(clippy::panic)] // A harness that cannot set up must stop.
fn unusable(what: &str, err: &dyn std::fmt::Display) -> ! {
    panic!("fuzzing needs {what}: {err}")
}

/// A folder with a manifest of the shipped DH robots (absolute paths to their tables).
fn scratch_robots() -> std::io::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("graspd-fuzzing-robots-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let shipped = crate::robots_dir();
    let manifest: String = [("ur5e-dh", "ur5e.dh.toml"), ("ur5", "ur5.dh.toml")]
        .iter()
        .map(|(name, file)| {
            format!(
                "[[robot]]\nname = \"{name}\"\ndh = {:?}\nbase_link = \"base\"\ntip_link = \"link6\"\nsource = \"shipped\"\nlicense = \"shipped\"\n\n",
                shipped.join(file).display().to_string()
            )
        })
        .collect();
    std::fs::write(dir.join(graspd_kinematics::builtin::MANIFEST), manifest)?;
    Ok(dir)
}

/// Whether a refusal is one the service documents.
#[must_use]
pub fn documented(code: Code) -> bool {
    matches!(
        code,
        Code::Ok
            | Code::InvalidArgument
            | Code::NotFound
            | Code::ResourceExhausted
            | Code::FailedPrecondition
            | Code::AlreadyExists
            | Code::Cancelled
    )
}

/// The answer, after checking a refusal is documented and says why; a refusal as its code's
/// name.
fn answered<T>(rpc: Rpc, result: Result<Response<T>, Status>) -> Result<T, &'static str> {
    match result {
        Ok(response) => Ok(response.into_inner()),
        Err(status) => {
            assert!(
                documented(status.code()),
                "{rpc:?} answered {:?}: {}",
                status.code(),
                status.message()
            );
            assert!(
                !status.message().is_empty(),
                "{rpc:?}: a refusal ({:?}) says why",
                status.code()
            );
            Err(code_name(status.code()))
        }
    }
}

/// How far a call got: `OK` with a count of what it answered, or the refusal's code.
fn reached<T>(answer: Result<T, &'static str>, count: impl FnOnce(&T) -> usize) -> Reached {
    match answer {
        Ok(answer) => Reached::at("OK", count(&answer)),
        Err(code) => Reached::at(code, 0),
    }
}

/// Not a request of the RPC picked.
const UNDECODED: Reached = Reached::at("refused: undecoded", 0);

/// One `rpc_requests` input.
pub fn run(data: &[u8]) -> Reached {
    let Some((&selector, body)) = data.split_first() else {
        return Reached::at("refused: empty", 0);
    };
    if body.len() > MAX_REQUEST {
        return Reached::at("refused: too long", 0);
    }
    let service = service();
    let planner = &service.planner;
    service.runtime.block_on(async {
        match selector % 8 {
            0 => {
                let Ok(request) = pb::SolveIkRequest::decode(body) else {
                    return UNDECODED;
                };
                let targets = request.targets_in_base.len();
                let answer = answered(Rpc::SolveIk, planner.solve_ik(Request::new(request)).await);
                if let Ok(answer) = &answer {
                    assert_eq!(answer.results.len(), targets, "a result a target");
                }
                reached(answer, |a| {
                    let solved = i32::from(pb::IkStatus::Solved);
                    a.results.iter().filter(|r| r.status == solved).count()
                })
            }
            1 => {
                let Ok(request) = pb::ForwardKinematicsRequest::decode(body) else {
                    return UNDECODED;
                };
                let configurations = request.configurations.len();
                let answer = answered(
                    Rpc::ForwardKinematics,
                    planner.forward_kinematics(Request::new(request)).await,
                );
                if let Ok(answer) = &answer {
                    assert_eq!(
                        answer.results.len(),
                        configurations,
                        "a result a configuration"
                    );
                }
                reached(answer, |a| a.results.len())
            }
            2 => {
                let (register, solve) = if selector & SESSION == 0 {
                    (body, None)
                } else {
                    let (len, rest) = body.split_at(body.len().min(2));
                    let len = len.iter().rev().fold(0, |n, &b| n << 8 | usize::from(b));
                    let (register, solve) = rest.split_at(len.min(rest.len()));
                    (register, Some(solve))
                };
                let Ok(request) = pb::RegisterRobotRequest::decode(register) else {
                    return UNDECODED;
                };
                let solve = match solve.map(pb::SolveIkRequest::decode) {
                    Some(Ok(solve)) => Some(solve),
                    Some(Err(_)) => return UNDECODED,
                    None => None,
                };
                register_robot(service, request, solve).await
            }
            3 => {
                if pb::ListRobotsRequest::decode(body).is_err() {
                    return UNDECODED;
                }
                let request = Request::new(pb::ListRobotsRequest {});
                reached(
                    answered(Rpc::ListRobots, planner.list_robots(request).await),
                    |a| a.robots.len(),
                )
            }
            4 => {
                let Ok(request) = pb::PlanGraspsRequest::decode(body) else {
                    return UNDECODED;
                };
                let most = match request.max_grasps {
                    0 => 10,
                    n => n as usize,
                };
                let answer = answered(
                    Rpc::PlanGrasps,
                    planner.plan_grasps(Request::new(request)).await,
                );
                if let Ok(answer) = &answer {
                    assert!(answer.grasps.len() <= most, "at most max_grasps grasps");
                }
                reached(answer, |a| a.grasps.len())
            }
            5 => {
                let Ok(request) = pb::StepPolicyRequest::decode(body) else {
                    return UNDECODED;
                };
                let answer = answered(
                    Rpc::StepPolicy,
                    planner.step_policy(Request::new(request)).await,
                );
                if let Ok(answer) = &answer {
                    assert_eq!(
                        answer.actions.len(),
                        answer.batch_size as usize * answer.action_dim as usize,
                        "batch_size rows of action_dim"
                    );
                }
                reached(answer, |a| a.batch_size as usize)
            }
            6 => stream_policy(planner, body).await,
            _ => {
                if pb::ListModelsRequest::decode(body).is_err() {
                    return UNDECODED;
                }
                let request = Request::new(pb::ListModelsRequest {});
                reached(
                    answered(Rpc::ListModels, planner.list_models(request).await),
                    |a| a.models.len(),
                )
            }
        }
    })
}

/// RegisterRobot on a fresh registry; a registered robot is then asked for its forward
/// kinematics at mid-limits, IK (`solve` with its robot set, or of that pose), and the robot
/// list.
async fn register_robot(
    service: &Service,
    request: pb::RegisterRobotRequest,
    solve: Option<pb::SolveIkRequest>,
) -> Reached {
    let Ok(robots) = RobotRegistry::with_builtins(&service.scratch_robots) else {
        unusable("the DH robots", &"they do not load");
    };
    let pipeline = Pipeline::new(Arc::new(robots), Scorers::none(), Arc::new(Unobserved));
    let planner = Planner::new(
        Arc::clone(&service.models),
        pipeline,
        Arc::clone(&service.heavy),
        limits(),
    );
    let name = request.name.clone();
    let answer = answered(
        Rpc::RegisterRobot,
        planner.register_robot(Request::new(request)).await,
    );
    let info = match answer {
        Ok(pb::RegisterRobotResponse { robot: Some(info) }) => info,
        Ok(_) => return Reached::at("OK", 0),
        Err(code) => return Reached::at(code, 0),
    };
    assert_eq!(info.name, name, "the robot registered is the one named");
    let mid: Vec<f64> = info
        .joints
        .iter()
        .map(|j| {
            let lower = if j.lower.is_finite() { j.lower } else { -1.0 };
            let upper = if j.upper.is_finite() { j.upper } else { 1.0 };
            0.5 * lower + 0.5 * upper
        })
        .collect();
    let fk = pb::ForwardKinematicsRequest {
        robot: name.clone(),
        configurations: vec![pb::JointPositions { positions: mid }],
        all_links: true,
        tip_from_tcp: None,
    };
    let answer = planner.forward_kinematics(Request::new(fk)).await;
    let tcp = answered(Rpc::ForwardKinematics, answer)
        .ok()
        .and_then(|answer| answer.results.into_iter().next())
        .and_then(|result| result.tcp_in_base);
    let ik = match (solve, tcp) {
        (Some(solve), _) => Some(pb::SolveIkRequest {
            robot: name,
            ..solve
        }),
        (None, Some(tcp)) => Some(pb::SolveIkRequest {
            robot: name,
            targets_in_base: vec![tcp, pb::Pose::default()],
            timeout_us: 1_000,
            all_solutions: true,
            ..pb::SolveIkRequest::default()
        }),
        (None, None) => None,
    };
    if let Some(ik) = ik {
        let targets = ik.targets_in_base.len();
        let answer = planner.solve_ik(Request::new(ik)).await;
        if let Ok(answer) = answered(Rpc::SolveIk, answer) {
            assert_eq!(answer.results.len(), targets, "a result a target");
        }
    }
    let answer = planner
        .list_robots(Request::new(pb::ListRobotsRequest {}))
        .await;
    let robots = answered(Rpc::ListRobots, answer).map_or(0, |a| a.robots.len());
    Reached::at("OK", robots)
}

/// The messages of a StreamPolicy input: a length byte, then that many bytes, each.
#[must_use]
pub fn stream_messages(body: &[u8]) -> Vec<&[u8]> {
    let mut messages = Vec::new();
    let mut rest = body;
    while let Some((&len, tail)) = rest.split_first() {
        if messages.len() == MAX_STREAM_MESSAGES {
            break;
        }
        let (message, tail) = tail.split_at(usize::from(len).min(tail.len()));
        messages.push(message);
        rest = tail;
    }
    messages
}

/// One StreamPolicy call over the messages of `body`, gRPC-framed as a client sends them.
async fn stream_policy(planner: &Planner, body: &[u8]) -> Reached {
    let mut framed = Vec::with_capacity(body.len() + 5 * MAX_STREAM_MESSAGES);
    for message in stream_messages(body) {
        framed.push(0);
        framed.extend_from_slice(&(message.len() as u32).to_be_bytes());
        framed.extend_from_slice(message);
    }
    let inbound = tonic::Streaming::new_request(
        tonic_prost::ProstDecoder::<pb::PolicyStreamRequest>::default(),
        http_body_util::Full::new(Bytes::from(framed)),
        None,
        Some(4 * 1024 * 1024),
    );
    let answer = planner.stream_policy(Request::new(inbound)).await;
    let mut session = match answered(Rpc::StreamPolicy, answer) {
        Ok(session) => session,
        Err(code) => return Reached::at(code, 0),
    };
    let mut actions = 0;
    while let Some(item) = session.next().await {
        match item {
            Ok(_) => actions += 1,
            Err(status) => {
                let code = answered::<()>(Rpc::StreamPolicy, Err(status)).err();
                return Reached::at(code.unwrap_or("OK"), actions);
            }
        }
    }
    Reached::at("OK", actions)
}
