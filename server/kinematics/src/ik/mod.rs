//! Inverse kinematics: the request/outcome types, the solver trait, the closed-form UR solver,
//! the numerical solver, and [`solve`], the front that picks one (AUTO / ANALYTIC / NUMERICAL).

pub mod analytic;
pub mod numeric;

use std::f64::consts::TAU;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix6xX};
use smallvec::SmallVec;

use crate::chain::{Chain, JointVector};
use crate::error::JointError;

pub use numeric::{NumericalSolver, PseudoInverse};

/// Which solver [`solve`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum IkMode {
    /// The analytic solver when the chain is UR-like, else the numerical one.
    #[default]
    Auto,
    /// The analytic solver; an error if the chain is not UR-like.
    Analytic,
    /// The numerical solver.
    Numerical,
}

/// How many solutions to return.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum SolutionSet {
    /// Every distinct solution found (analytic: up to 8; numerical: the one it converged to).
    #[default]
    All,
    /// Only the solution nearest the seed.
    Best,
}

/// When a pose counts as reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Largest position error, metres.
    pub position_m: f64,
    /// Largest orientation error, radians.
    pub orientation_rad: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            position_m: 1e-6,
            orientation_rad: 1e-6,
        }
    }
}

/// One IK request. [`Default`]: AUTO, all solutions, 1e-6 m / 1e-6 rad, 5 ms, mid-limits seed,
/// RNG seed 0.
#[derive(Debug, Clone, PartialEq)]
pub struct IkRequest {
    /// Solver choice.
    pub mode: IkMode,
    /// All solutions or the best one.
    pub solutions: SolutionSet,
    /// Success tolerance.
    pub tolerance: Tolerance,
    /// Wall-clock budget for one solve (the numerical solver stops restarting when spent).
    pub time_budget: Duration,
    /// Start configuration (numerical) and reference for sorting solutions; mid-limits if none.
    pub seed: Option<JointVector>,
    /// Seed of the random restarts: the same request gives the same answer, unless the time
    /// budget cuts the search short at a different restart.
    pub rng_seed: u64,
}

impl Default for IkRequest {
    fn default() -> Self {
        Self {
            mode: IkMode::Auto,
            solutions: SolutionSet::All,
            tolerance: Tolerance::default(),
            time_budget: Duration::from_millis(5),
            seed: None,
            rng_seed: 0,
        }
    }
}

impl IkRequest {
    /// The seed if any, checked against the chain's DoF.
    fn checked_seed(&self, chain: &Chain) -> Result<Option<&JointVector>, IkError> {
        match &self.seed {
            Some(seed) if seed.len() != chain.dof() => {
                Err(IkError::InvalidSeed(JointError::WrongLength {
                    expected: chain.dof(),
                    got: seed.len(),
                }))
            }
            other => Ok(other.as_ref()),
        }
    }
}

/// One joint solution with its FK residual against the target.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values, within limits.
    pub joints: JointVector,
    /// Distance between the TCP and the target, metres.
    pub position_error_m: f64,
    /// Rotation angle between the TCP and the target, radians.
    pub orientation_error_rad: f64,
}

/// Which solver produced a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolverKind {
    /// The closed-form UR solver.
    Analytic,
    /// Damped least squares.
    Numerical,
}

impl SolverKind {
    /// A stable name (`analytic` / `numerical`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Analytic => "analytic",
            Self::Numerical => "numerical",
        }
    }
}

/// A successful solve.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOutcome {
    /// Solutions, nearest the seed first (never empty).
    pub solutions: Vec<IkSolution>,
    /// Which solver answered.
    pub solver: SolverKind,
    /// Iterations spent (numerical steps, or analytic polishing steps).
    pub iterations: usize,
    /// Random restarts used (numerical).
    pub restarts: usize,
    /// Wall time of the solve.
    pub elapsed: Duration,
}

/// Why a target was not reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum UnreachableReason {
    /// The target is outside the arm's workspace (analytic: no real solution).
    OutOfReach,
    /// Solutions exist, but none within joint limits.
    OutsideJointLimits,
    /// Solutions were found but none met the tolerance after polishing.
    ToleranceNotMet,
    /// The time budget ran out.
    BudgetExhausted,
    /// Every allowed attempt ended without converging.
    AttemptsExhausted,
}

/// Diagnostics of an unreachable target.
#[derive(Debug, Clone, PartialEq)]
pub struct Unreachable {
    /// Why.
    pub reason: UnreachableReason,
    /// The solver that tried.
    pub solver: SolverKind,
    /// Best position error seen, metres (infinite if no candidate was formed).
    pub best_position_error_m: f64,
    /// Best orientation error seen, radians.
    pub best_orientation_error_rad: f64,
    /// The configuration with the best residual, if any.
    pub best_joints: Option<JointVector>,
    /// Iterations spent.
    pub iterations: usize,
    /// Restarts used.
    pub restarts: usize,
    /// Wall time.
    pub elapsed: Duration,
}

/// IK failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    /// The seed does not fit the chain.
    #[error("seed: {0}")]
    InvalidSeed(JointError),
    /// The target pose has NaN or infinite values.
    #[error("target: pose is not finite")]
    InvalidTarget,
    /// ANALYTIC was asked for a chain without UR-family geometry.
    #[error(
        "analytic IK needs UR-family geometry (6 revolute joints, three parallel middle axes, intersecting wrist axes); this chain has {dof} joints and does not match"
    )]
    NotAnalytic {
        /// The chain's DoF.
        dof: usize,
    },
    /// No solution within tolerance and limits.
    #[error("unreachable ({:?}, {} solver): best residual {:.3e} m / {:.3e} rad after {} iterations, {} restarts", .0.reason, .0.solver.as_str(), .0.best_position_error_m, .0.best_orientation_error_rad, .0.iterations, .0.restarts)]
    Unreachable(Box<Unreachable>),
}

/// A solver: given a chain and `base_from_target` (the TCP's goal in the base frame), find joint
/// solutions.
pub trait InverseKinematicsSolver {
    /// Solves one target.
    fn solve(
        &self,
        chain: &Chain,
        base_from_target: &Isometry3<f64>,
        request: &IkRequest,
    ) -> Result<IkOutcome, IkError>;
}

/// The closed-form UR-family solver (see [`analytic`]).
///
/// ```
/// use graspd_kinematics::{AnalyticSolver, Chain, DhTable, IkRequest, InverseKinematicsSolver};
/// let chain = Chain::from_dh(&DhTable::ur5e())?;
/// let q = chain.joint_vector(vec![0.4, -1.2, 2.1, -1.4, -1.5, 0.2])?;
/// let outcome = AnalyticSolver::default().solve(&chain, &chain.fk(&q), &IkRequest::default())?;
/// // Shoulder left/right × elbow up/down × wrist flip.
/// assert_eq!(outcome.solutions.len(), 8);
/// // Nearest the seed (mid-limits, here all zeros) first; every one reaches the pose.
/// assert!(outcome.solutions.iter().all(|s| s.position_error_m < 1e-9));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyticSolver {
    /// Newton steps allowed to polish a solution that misses the tolerance (near singularities).
    pub polish_iterations: usize,
    /// Two solutions closer than this (max joint difference, rad) count as one.
    pub duplicate_tol: f64,
}

impl Default for AnalyticSolver {
    fn default() -> Self {
        Self {
            polish_iterations: 4,
            duplicate_tol: 1e-9,
        }
    }
}

impl InverseKinematicsSolver for AnalyticSolver {
    fn solve(
        &self,
        chain: &Chain,
        base_from_target: &Isometry3<f64>,
        request: &IkRequest,
    ) -> Result<IkOutcome, IkError> {
        let start = Instant::now();
        let Some(geometry) = chain.ur_geometry() else {
            return Err(IkError::NotAnalytic { dof: chain.dof() });
        };
        let seed = request.checked_seed(chain)?;
        let mut reference = [0.0; 6];
        match seed {
            Some(s) => reference
                .iter_mut()
                .zip(s.as_slice())
                .for_each(|(r, v)| *r = *v),
            None => reference
                .iter_mut()
                .zip(chain.joints())
                .for_each(|(r, j)| *r = j.limits.mid()),
        }
        let tol = request.tolerance;
        let mut thetas: SmallVec<[analytic::Candidate; 8]> = SmallVec::new();
        geometry.solve_theta(
            base_from_target,
            geometry.q6_to_theta6(reference[5]),
            &mut thetas,
        );
        // The closed-form FK stands in for the chain's when its disagreement is negligible
        // against the tolerance; the reported residuals then include that disagreement.
        let fast_residual = geometry.model_error < 1e-3 * tol.position_m.min(tol.orientation_rad);
        let model_error = if fast_residual {
            geometry.model_error
        } else {
            0.0
        };
        let mut solutions: SmallVec<[([f64; 6], f64, f64); 8]> = SmallVec::new();
        let mut any_in_limits = false;
        let mut best_residual = (f64::INFINITY, f64::INFINITY, None::<[f64; 6]>);
        let mut iterations = 0usize;
        let mut jacobian: Option<Matrix6xX<f64>> = None;
        'candidates: for candidate in &thetas {
            let mut q = geometry.theta_to_q(&candidate.theta);
            // Into limits, the 2π variant nearest the reference.
            for ((v, joint), r) in q.iter_mut().zip(chain.joints()).zip(&reference) {
                let Some(wrapped) = nearest_variant(*v, *r, joint.limits.lower, joint.limits.upper)
                else {
                    continue 'candidates;
                };
                *v = wrapped;
            }
            any_in_limits = true;
            let residual = |q: &[f64; 6]| {
                if fast_residual {
                    let (dp, dr) = geometry.residual(q, base_from_target);
                    (dp + model_error, dr + model_error)
                } else {
                    crate::chain::pose_error(&chain.fk_values(q), base_from_target)
                }
            };
            // 2π shifts leave the pose unchanged: the fresh candidate's residual is q's.
            let (mut dp, mut dr) = if fast_residual {
                let (dp, dr) = geometry.candidate_residual(candidate);
                (dp + model_error, dr + model_error)
            } else {
                residual(&q)
            };
            let mut polish = 0;
            while (dp > tol.position_m || dr > tol.orientation_rad)
                && polish < self.polish_iterations
            {
                let jac = jacobian.get_or_insert_with(|| Matrix6xX::zeros(6));
                if !analytic::newton_step(chain, &mut q, base_from_target, jac) {
                    break;
                }
                polish += 1;
                iterations += 1;
                (dp, dr) = residual(&q);
            }
            if dp.max(dr) < best_residual.0.max(best_residual.1) {
                best_residual = (dp, dr, Some(q));
            }
            if dp > tol.position_m
                || dr > tol.orientation_rad
                || (polish > 0 && !chain.within_limits(&q, 0.0))
            {
                continue;
            }
            let duplicate = solutions.iter().any(|(other, _, _)| {
                other
                    .iter()
                    .zip(&q)
                    .all(|(a, b)| (a - b).abs() < self.duplicate_tol)
            });
            if !duplicate {
                solutions.push((q, dp, dr));
            }
        }
        if solutions.is_empty() {
            let reason = if thetas.is_empty() {
                UnreachableReason::OutOfReach
            } else if !any_in_limits {
                UnreachableReason::OutsideJointLimits
            } else {
                UnreachableReason::ToleranceNotMet
            };
            return Err(IkError::Unreachable(Box::new(Unreachable {
                reason,
                solver: SolverKind::Analytic,
                best_position_error_m: best_residual.0,
                best_orientation_error_rad: best_residual.1,
                best_joints: best_residual.2.map(|q| JointVector::from_trusted_slice(&q)),
                iterations,
                restarts: 0,
                elapsed: start.elapsed(),
            })));
        }
        let distance = |q: &[f64; 6]| {
            q.iter()
                .zip(&reference)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        };
        let mut keyed: SmallVec<[(f64, usize); 8]> = solutions
            .iter()
            .enumerate()
            .map(|(i, s)| (distance(&s.0), i))
            .collect();
        keyed.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        if request.solutions == SolutionSet::Best {
            keyed.truncate(1);
        }
        Ok(IkOutcome {
            solutions: keyed
                .iter()
                .filter_map(|(_, i)| solutions.get(*i).copied())
                .map(|(q, dp, dr)| IkSolution {
                    joints: JointVector::from_trusted_slice(&q),
                    position_error_m: dp,
                    orientation_error_rad: dr,
                })
                .collect(),
            solver: SolverKind::Analytic,
            iterations,
            restarts: 0,
            elapsed: start.elapsed(),
        })
    }
}

/// `value + 2πk` within `[lower, upper]` nearest `reference`, if any.
fn nearest_variant(value: f64, reference: f64, lower: f64, upper: f64) -> Option<f64> {
    if !(lower.is_finite() && upper.is_finite()) {
        // Continuous joint: the variant nearest the reference.
        let k = ((reference - value) / TAU).round();
        return Some(value + TAU * k);
    }
    const SLACK: f64 = 1e-12;
    if value >= lower && value <= upper && (value - reference).abs() <= std::f64::consts::PI {
        return Some(value);
    }
    // The variant nearest the reference, then stepped by 2π into the limits if it can be.
    let mut v = value + TAU * analytic::round_fast((reference - value) * (1.0 / TAU));
    let mut steps = 0;
    while v > upper + SLACK && steps < 64 {
        v -= TAU;
        steps += 1;
    }
    while v < lower - SLACK && steps < 64 {
        v += TAU;
        steps += 1;
    }
    (v >= lower - SLACK && v <= upper + SLACK).then(|| v.clamp(lower, upper))
}

/// Solves IK for `base_from_target` (the TCP's goal in the base frame) with the solver the
/// request's mode selects.
///
/// ```
/// use graspd_kinematics::{solve, Chain, DhTable, IkError, IkMode, IkRequest, SolutionSet};
/// use nalgebra::Isometry3;
/// let chain = Chain::from_dh(&DhTable::ur5e())?;
/// let q = chain.joint_vector(vec![0.4, -1.2, 1.1, -1.4, -1.5, 0.2])?;
/// let request = IkRequest { solutions: SolutionSet::Best, seed: Some(q.clone()), ..IkRequest::default() };
/// let outcome = solve(&chain, &chain.fk(&q), &request)?;
/// assert!(outcome.solutions[0].joints.as_slice().iter().zip(q.as_slice()).all(|(a, b)| (a - b).abs() < 1e-9));
/// // Far out of reach: an error carrying the best residual, not a panic.
/// let far = Isometry3::translation(5.0, 0.0, 0.0);
/// assert!(matches!(solve(&chain, &far, &IkRequest::default()), Err(IkError::Unreachable(_))));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn solve(
    chain: &Chain,
    base_from_target: &Isometry3<f64>,
    request: &IkRequest,
) -> Result<IkOutcome, IkError> {
    let finite = base_from_target
        .translation
        .vector
        .iter()
        .chain(base_from_target.rotation.coords.iter())
        .all(|v| v.is_finite());
    if !finite {
        return Err(IkError::InvalidTarget);
    }
    match request.mode {
        IkMode::Analytic => AnalyticSolver::default().solve(chain, base_from_target, request),
        IkMode::Numerical => NumericalSolver::default().solve(chain, base_from_target, request),
        IkMode::Auto if chain.is_ur_like() => {
            AnalyticSolver::default().solve(chain, base_from_target, request)
        }
        IkMode::Auto => NumericalSolver::default().solve(chain, base_from_target, request),
    }
}

#[cfg(test)]
mod tests;
