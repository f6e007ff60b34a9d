//! What every solver takes and gives: the request (mode, solution set, tolerance, time budget,
//! seeds), one solution, the outcome, why a target was not reached, and the solver trait.

use std::time::Duration;

use nalgebra::Isometry3;

use crate::chain::{Chain, JointVector};
use crate::error::JointError;

/// Which solver [`solve`](super::solve) uses.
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
    pub(crate) fn checked_seed(&self, chain: &Chain) -> Result<Option<&JointVector>, IkError> {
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
    /// Which way the search ended without a solution.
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
