//! The `ik` target: inverse kinematics on arbitrary poses and chains. The chain is a shipped
//! robot (UR5e from URDF and DH, UR5, the 7-DoF Panda) or an arbitrary DH table (1–8 rows,
//! either convention, revolute or prismatic, any limits), with an optional TCP offset; the
//! target is an arbitrary pose or the forward kinematics of an arbitrary configuration; the
//! request picks the mode, the solution set, tolerances, a seed and a budget of at most 2 ms;
//! one input may also run the numerical solver with its own settings. Every solution must be
//! the chain's length, within limits and within the tolerance it was asked for.
//!
//! Input ([`crate::input::Reader`] format): the chain, the target, the request, the solver.

use std::sync::OnceLock;
use std::time::Duration;

use graspd_kinematics::{
    BuiltinRobot, Chain, DhConvention, DhJointKind, DhRow, DhTable, IkMode, IkOutcome, IkRequest,
    InverseKinematicsSolver, NumericalSolver, PseudoInverse, SolutionSet, Tolerance,
};
use nalgebra::Isometry3;

use crate::Reached;
use crate::input::Reader;

/// Longest budget of one solve.
pub const MAX_BUDGET_US: u64 = 2_000;
/// Most rows of an arbitrary DH table.
pub const MAX_DH_ROWS: usize = 8;

/// The shipped robots, loaded once.
pub(crate) fn builtins() -> &'static [BuiltinRobot] {
    static ROBOTS: OnceLock<Vec<BuiltinRobot>> = OnceLock::new();
    ROBOTS.get_or_init(|| {
        graspd_kinematics::load_builtin_robots(crate::robots_dir()).unwrap_or_default()
    })
}

fn dh_table(r: &mut Reader<'_>) -> DhTable {
    let convention = if r.bool() {
        DhConvention::Modified
    } else {
        DhConvention::Standard
    };
    let rows = 1 + r.below(MAX_DH_ROWS);
    let joints = (0..rows)
        .map(|i| {
            let lower = r.number(1e-3);
            let upper = r.number(1e-3);
            DhRow {
                name: if r.bool() {
                    String::new()
                } else {
                    format!("j{i}")
                },
                a: r.number(1e-4),
                alpha: r.number(1e-4),
                d: r.number(1e-4),
                theta_offset: r.number(1e-4),
                kind: if r.u8() % 4 == 3 {
                    DhJointKind::Prismatic
                } else {
                    DhJointKind::Revolute
                },
                lower: lower.min(upper),
                upper: lower.max(upper),
            }
        })
        .collect();
    DhTable { convention, joints }
}

fn chain(r: &mut Reader<'_>) -> Option<Chain> {
    let pick = r.u8();
    let chain = match builtins().get(usize::from(pick % 8)) {
        Some(robot) if pick % 8 < 4 => robot.chain.clone(),
        _ => Chain::from_dh(&dh_table(r)).ok()?,
    };
    if r.bool() {
        chain.with_tip_from_tcp(r.pose()).ok()
    } else {
        Some(chain)
    }
}

fn values(r: &mut Reader<'_>, n: usize) -> Vec<f64> {
    (0..n).map(|_| r.number(1e-3)).collect()
}

/// One `ik` input.
pub fn run(data: &[u8]) -> Reached {
    let mut r = Reader::new(data);
    let Some(chain) = chain(&mut r) else {
        return Reached::at("refused: chain", 0);
    };
    let dof = chain.dof();
    let target = if r.bool() {
        r.pose()
    } else {
        match chain.joint_vector(values(&mut r, dof)) {
            Ok(q) => {
                let _ = chain.jacobian(&q);
                let _ = chain.link_poses(&q);
                chain.fk(&q)
            }
            Err(_) => Isometry3::identity(),
        }
    };
    let seed_len = if r.u8().is_multiple_of(8) {
        r.below(10)
    } else {
        dof
    };
    let seed = r
        .bool()
        .then(|| chain.joint_vector(values(&mut r, seed_len)).ok())
        .flatten();
    let tolerance = Tolerance {
        position_m: if r.bool() { r.number(1e-7) } else { 1e-6 },
        orientation_rad: if r.bool() { r.number(1e-7) } else { 1e-6 },
    };
    let request = IkRequest {
        mode: match r.u8() % 3 {
            0 => IkMode::Auto,
            1 => IkMode::Analytic,
            _ => IkMode::Numerical,
        },
        solutions: if r.bool() {
            SolutionSet::Best
        } else {
            SolutionSet::All
        },
        tolerance,
        time_budget: Duration::from_micros(u64::from(r.u16()) % (MAX_BUDGET_US + 1)),
        seed,
        rng_seed: r.u64(),
    };
    let reached = match graspd_kinematics::solve(&chain, &target, &request) {
        Ok(outcome) => {
            check(&chain, &request, &outcome);
            Reached::at("solved", outcome.solutions.len())
        }
        Err(_) => Reached::at("unsolved", 0),
    };
    let _ = (chain.is_ur_like(), chain.ur_geometry());
    if r.bool() {
        let solver = NumericalSolver {
            max_iterations: 1 + r.below(50),
            max_attempts: 1 + r.below(8),
            null_space_gain: r.below(100) as f64 * 0.01,
            max_step: 0.01 + r.below(300) as f64 * 0.01,
            pseudo_inverse: if r.bool() {
                PseudoInverse::Svd
            } else {
                PseudoInverse::Cholesky
            },
            ..NumericalSolver::default()
        };
        if let Ok(outcome) = solver.solve(&chain, &target, &request) {
            check(&chain, &request, &outcome);
        }
    }
    reached
}

/// What every solution must satisfy.
fn check(chain: &Chain, request: &IkRequest, outcome: &IkOutcome) {
    assert!(!outcome.solutions.is_empty(), "a solve answers a solution");
    if request.solutions == SolutionSet::Best {
        assert_eq!(outcome.solutions.len(), 1, "BEST answers one solution");
    }
    let tol = request.tolerance;
    for s in &outcome.solutions {
        assert_eq!(s.joints.len(), chain.dof(), "a value a joint");
        assert!(
            chain.check_limits(&s.joints).is_ok(),
            "a solution within limits: {:?}",
            s.joints.as_slice()
        );
        // A NaN or infinite tolerance accepts anything (the RPC layer refuses both).
        let within = |error: f64, tol: f64| !tol.is_finite() || error <= tol;
        assert!(
            within(s.position_error_m, tol.position_m)
                && within(s.orientation_error_rad, tol.orientation_rad),
            "a solution within tolerance: {} m / {} rad against {} m / {} rad",
            s.position_error_m,
            s.orientation_error_rad,
            tol.position_m,
            tol.orientation_rad
        );
    }
}
