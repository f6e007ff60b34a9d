//! Handlers of the kinematics RPCs: SolveIK, ForwardKinematics, RegisterRobot, ListRobots.
//! Each parses its request into domain types (`convert`), calls `graspd-kinematics` or the
//! robot registry, and converts the answer.

use std::sync::Arc;
use std::time::Duration;

use graspd_kinematics::{
    Chain, IkError, IkMode, IkOutcome, IkRequest, SolutionSet, Tolerance, UnreachableReason,
};
use graspd_perception::Cancel;
use graspd_pipeline::{Robot, RobotRegistry, RobotSource};
use nalgebra::Isometry3;
use tonic::Status;

use super::call::{CallPermit, run_blocking};
use super::convert::{
    count, isometry, joints_within_limits, micros, optional_isometry, pose, robot_info, tolerance,
};
use super::pb;
use super::status::{ApiError, invalid};
use crate::limits::Limits;

/// Batches up to this size of closed-form solves run on the async worker (microseconds each);
/// anything bigger or numerical goes to the blocking pool.
const INLINE_ANALYTIC_TARGETS: usize = 16;

/// The request's chain: the robot's, or with the request's TCP override.
fn chain_for(robot: &Robot, tip_from_tcp: Option<&pb::Pose>) -> Result<Chain, Status> {
    match optional_isometry("tip_from_tcp", tip_from_tcp)? {
        None => Ok(robot.chain.clone()),
        Some(tcp) => robot
            .chain
            .clone()
            .with_tip_from_tcp(tcp)
            .map_err(|err| invalid("tip_from_tcp", err)),
    }
}

/// A parsed SolveIK call: the chain, the targets in its base frame, and the request.
struct IkCall {
    chain: Chain,
    targets: Vec<Isometry3<f64>>,
    ik: IkRequest,
}

impl IkCall {
    /// Parses the request against the registry; unset tolerances and budget take
    /// [`IkRequest::default`]'s.
    fn parse(
        registry: &RobotRegistry,
        limits: &Limits,
        request: &pb::SolveIkRequest,
    ) -> Result<Self, ApiError> {
        limits
            .ik_targets()
            .check("targets_in_base", request.targets_in_base.len(), "targets")?;
        limits.ik_timeout_us().check(
            "timeout_us",
            request.timeout_us as usize,
            "microseconds a target",
        )?;
        let robot = registry.lookup(&request.robot)?;
        let chain = chain_for(&robot, request.tip_from_tcp.as_ref())?;
        if request.targets_in_base.is_empty() {
            return Err(invalid("targets_in_base", "empty: give at least one target pose").into());
        }
        let targets = request
            .targets_in_base
            .iter()
            .enumerate()
            .map(|(i, target)| isometry(&format!("targets_in_base[{i}]"), Some(target)))
            .collect::<Result<Vec<_>, _>>()?;
        let seed = request
            .seed
            .as_ref()
            .map(|seed| joints_within_limits("seed.positions", &chain, &seed.positions))
            .transpose()?;
        let mode = match pb::IkMode::try_from(request.mode) {
            Ok(pb::IkMode::Auto) => IkMode::Auto,
            Ok(pb::IkMode::Analytic) => IkMode::Analytic,
            Ok(pb::IkMode::Numerical) => IkMode::Numerical,
            Err(_) => {
                return Err(invalid("mode", format!("{} is not an IkMode", request.mode)).into());
            }
        };
        if mode == IkMode::Analytic && !chain.is_ur_like() {
            return Err(Status::failed_precondition(format!(
                "mode: ANALYTIC needs a UR-family chain (6 revolute joints, three parallel middle axes, a spherical-offset wrist); robot `{}` is not one — use AUTO or NUMERICAL",
                robot.name
            ))
            .into());
        }
        let defaults = IkRequest::default();
        let ik = IkRequest {
            mode,
            solutions: if request.all_solutions {
                SolutionSet::All
            } else {
                SolutionSet::Best
            },
            tolerance: Tolerance {
                position_m: tolerance(
                    "position_tolerance",
                    request.position_tolerance,
                    defaults.tolerance.position_m,
                )?,
                orientation_rad: tolerance(
                    "orientation_tolerance",
                    request.orientation_tolerance,
                    defaults.tolerance.orientation_rad,
                )?,
            },
            time_budget: match request.timeout_us {
                0 => defaults.time_budget,
                us => Duration::from_micros(u64::from(us)),
            },
            seed,
            rng_seed: request.random_seed,
        };
        Ok(Self { chain, targets, ik })
    }

    /// Whether every target is a closed-form solve.
    fn analytic(&self) -> bool {
        self.ik.mode != IkMode::Numerical && self.chain.is_ur_like()
    }

    /// Solves every target in order, stopping once `cancel` is cancelled.
    fn solve(&self, cancel: &Cancel) -> Result<pb::SolveIkResponse, ApiError> {
        let mut results = Vec::with_capacity(self.targets.len());
        for target in &self.targets {
            if cancel.is_cancelled() {
                return Err(Status::cancelled("SolveIK: the call was cancelled").into());
            }
            results.push(ik_result(graspd_kinematics::solve(
                &self.chain,
                target,
                &self.ik,
            ))?);
        }
        Ok(pb::SolveIkResponse { results })
    }
}

/// SolveIK: small closed-form batches answer on the async worker, the rest on the blocking
/// pool, where a call whose client has gone stops between targets.
pub async fn solve_ik(
    registry: &RobotRegistry,
    limits: &Limits,
    request: pb::SolveIkRequest,
    permit: Option<CallPermit>,
) -> Result<pb::SolveIkResponse, ApiError> {
    let call = IkCall::parse(registry, limits, &request)?;
    if call.analytic() && call.targets.len() <= INLINE_ANALYTIC_TARGETS {
        return call.solve(&Cancel::default());
    }
    run_blocking(permit, move |cancel| call.solve(&cancel)).await?
}

/// One target's answer: solved, unreachable or out of time are results; the rest are errors.
fn ik_result(outcome: Result<IkOutcome, IkError>) -> Result<pb::IkResult, ApiError> {
    match outcome {
        Ok(outcome) => {
            let best = outcome.solutions.first();
            Ok(pb::IkResult {
                status: pb::IkStatus::Solved.into(),
                best_position_error: best.map_or(f64::NAN, |s| s.position_error_m),
                best_orientation_error: best.map_or(f64::NAN, |s| s.orientation_error_rad),
                solutions: outcome
                    .solutions
                    .into_iter()
                    .map(|s| pb::IkSolution {
                        joints: Some(pb::JointPositions {
                            positions: s.joints.into_vec(),
                        }),
                        position_error: s.position_error_m,
                        orientation_error: s.orientation_error_rad,
                    })
                    .collect(),
                solver: outcome.solver.as_str().to_owned(),
                iterations: count(outcome.iterations),
                message: String::new(),
                elapsed_us: micros(outcome.elapsed),
            })
        }
        Err(IkError::Unreachable(unreachable)) => {
            let status = if unreachable.reason == UnreachableReason::BudgetExhausted {
                pb::IkStatus::Timeout
            } else {
                pb::IkStatus::Unreachable
            };
            Ok(pb::IkResult {
                status: status.into(),
                solutions: Vec::new(),
                solver: unreachable.solver.as_str().to_owned(),
                iterations: count(unreachable.iterations),
                best_position_error: unreachable.best_position_error_m,
                best_orientation_error: unreachable.best_orientation_error_rad,
                message: IkError::Unreachable(unreachable.clone()).to_string(),
                elapsed_us: micros(unreachable.elapsed),
            })
        }
        Err(err) => Err(err.into()),
    }
}

/// ForwardKinematics: the TCP (and with `all_links` every link) per configuration.
pub fn forward_kinematics(
    registry: &RobotRegistry,
    request: &pb::ForwardKinematicsRequest,
) -> Result<pb::ForwardKinematicsResponse, ApiError> {
    let robot = registry.lookup(&request.robot)?;
    let chain = chain_for(&robot, request.tip_from_tcp.as_ref())?;
    if request.configurations.is_empty() {
        return Err(invalid(
            "configurations",
            "empty: give at least one joint configuration",
        )
        .into());
    }
    let link_names = chain.link_names();
    let results = request
        .configurations
        .iter()
        .enumerate()
        .map(|(i, configuration)| {
            let q = joints_within_limits(
                &format!("configurations[{i}].positions"),
                &chain,
                &configuration.positions,
            )?;
            let links = if request.all_links {
                link_names
                    .iter()
                    .zip(chain.link_poses(&q))
                    .map(|(name, base_from_link)| pb::LinkPose {
                        link: (*name).to_owned(),
                        pose_in_base: Some(pose(&base_from_link)),
                    })
                    .collect()
            } else {
                Vec::new()
            };
            Ok(pb::ForwardKinematicsResult {
                tcp_in_base: Some(pose(&chain.fk(&q))),
                links,
            })
        })
        .collect::<Result<Vec<_>, Status>>()?;
    Ok(pb::ForwardKinematicsResponse { results })
}

/// RegisterRobot: the chain from the URDF between the two links, with an optional TCP, added
/// to the registry. The URDF's size and joints are checked against the limits first; the
/// chain is built on the blocking pool, and a call whose client has gone or whose deadline
/// passed registers nothing.
pub async fn register_robot(
    registry: Arc<RobotRegistry>,
    limits: &Limits,
    request: pb::RegisterRobotRequest,
    permit: Option<CallPermit>,
) -> Result<pb::RegisterRobotResponse, ApiError> {
    for (field, value) in [
        ("name", &request.name),
        ("urdf", &request.urdf),
        ("base_link", &request.base_link),
        ("tip_link", &request.tip_link),
    ] {
        if value.trim().is_empty() {
            return Err(invalid(field, "missing").into());
        }
    }
    limits
        .urdf_bytes()
        .check("urdf", request.urdf.len(), "bytes")?;
    limits.urdf_joints().check(
        "urdf",
        request.urdf.matches("<joint").count(),
        "joint elements",
    )?;
    run_blocking(permit, move |cancel| register(&registry, &request, &cancel)).await?
}

fn register(
    registry: &RobotRegistry,
    request: &pb::RegisterRobotRequest,
    cancel: &Cancel,
) -> Result<pb::RegisterRobotResponse, ApiError> {
    let chain = Chain::from_urdf(&request.urdf, &request.base_link, &request.tip_link)?;
    let tcp = optional_isometry("tip_from_tcp", request.tip_from_tcp.as_ref())?;
    let chain = match tcp {
        Some(tcp) => chain
            .with_tip_from_tcp(tcp)
            .map_err(|err| invalid("tip_from_tcp", err))?,
        None => chain,
    };
    let source = RobotSource::new(
        &request.urdf,
        &request.base_link,
        &request.tip_link,
        tcp.as_ref(),
    );
    let robot =
        registry.register_unless(&request.name, chain, &source, request.replace, &|| {
            cancel.is_cancelled()
        })?;
    tracing::info!(robot = %robot.name, dof = robot.chain.dof(), analytic = robot.chain.is_ur_like(), "robot registered");
    Ok(pb::RegisterRobotResponse {
        robot: Some(robot_info(&robot)),
    })
}

/// ListRobots: every robot, by name.
pub fn list_robots(registry: &RobotRegistry) -> pb::ListRobotsResponse {
    pb::ListRobotsResponse {
        robots: registry
            .all()
            .iter()
            .map(|robot| robot_info(robot))
            .collect(),
    }
}
