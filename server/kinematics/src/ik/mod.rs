//! Inverse kinematics: [`solve`], the front that picks a solver (AUTO / ANALYTIC / NUMERICAL).
//! What the solvers share — the request and outcome types and the solver trait — is in
//! [`request`]; the solvers are [`analytic`] (closed form, UR family) and [`numeric`] (damped
//! least squares, any chain). Imports run one way: the solvers use `request`, this module uses
//! the solvers.

pub mod analytic;
pub mod numeric;
pub mod request;

use nalgebra::Isometry3;

use crate::chain::Chain;

pub use analytic::AnalyticSolver;
pub use numeric::{NumericalSolver, PseudoInverse};
pub use request::{
    IkError, IkMode, IkOutcome, IkRequest, IkSolution, InverseKinematicsSolver, SolutionSet,
    SolverKind, Tolerance, Unreachable, UnreachableReason,
};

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
