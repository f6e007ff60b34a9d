//! Numerical inverse kinematics for any chain: damped least squares (Levenberg–Marquardt) with
//! adaptive damping on an SVD of the weighted Jacobian, a null-space posture term for
//! redundant arms, joint limits by clamping, and seeded random restarts inside a time budget.

use std::time::Instant;

use nalgebra::{DVector, Isometry3, Matrix6, Matrix6xX, SymmetricEigen, U6, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::chain::Chain;
use crate::chain::JointVector;
use crate::ik::{
    IkError, IkOutcome, IkRequest, IkSolution, InverseKinematicsSolver, SolverKind, Unreachable,
    UnreachableReason,
};

/// The 6-vector from `current` to `target`: position difference (m) then rotation vector (rad),
/// both in the base frame.
pub fn pose_error_vector(current: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dq = target.rotation * current.rotation.inverse();
    let (mut v, mut w) = (dq.imag(), dq.w);
    if w < 0.0 {
        v = -v;
        w = -w;
    }
    let s = v.norm();
    let rot = if s > 1e-300 {
        v * (2.0 * s.atan2(w) / s)
    } else {
        v * 2.0
    };
    Vector6::new(dp.x, dp.y, dp.z, rot.x, rot.y, rot.z)
}

/// Damped least-squares IK with restarts. Tuning values are public; [`Default`] suits arms of
/// about a metre's reach.
///
/// ```
/// use graspd_kinematics::{Chain, DhTable, IkRequest, InverseKinematicsSolver, NumericalSolver};
/// let chain = Chain::from_dh(&DhTable::ur5e())?;
/// let goal = chain.fk(&chain.joint_vector(vec![0.4, -1.2, 1.1, -1.4, -1.5, 0.2])?);
/// let outcome = NumericalSolver::default().solve(&chain, &goal, &IkRequest::default())?;
/// let best = &outcome.solutions[0];
/// assert!(best.position_error_m < 1e-6 && best.orientation_error_rad < 1e-6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct NumericalSolver {
    /// Iterations per attempt before restarting from a random configuration.
    pub max_iterations: usize,
    /// Most attempts (first seed plus restarts); the time budget usually ends them first.
    pub max_attempts: usize,
    /// Initial damping λ (added to the squared singular values).
    pub initial_damping: f64,
    /// Smallest damping.
    pub min_damping: f64,
    /// Largest damping; reaching it means the attempt is stuck.
    pub max_damping: f64,
    /// Factor applied to λ after an accepted step.
    pub damping_decrease: f64,
    /// Factor applied to λ after a rejected step.
    pub damping_increase: f64,
    /// Weight of the position error (per metre).
    pub position_weight: f64,
    /// Weight of the orientation error (per radian).
    pub orientation_weight: f64,
    /// Gain of the null-space pull toward mid-limits (redundant chains only; 0 disables).
    pub null_space_gain: f64,
    /// Largest change of any joint in one step (rad or m).
    pub max_step: f64,
    /// How the damped pseudo-inverse is computed.
    pub pseudo_inverse: PseudoInverse,
    /// Iteration at which an attempt is abandoned if its weighted squared error still exceeds
    /// [`NumericalSolver::stall_cost`].
    pub stall_iterations: usize,
    /// See [`NumericalSolver::stall_iterations`].
    pub stall_cost: f64,
}

impl Default for NumericalSolver {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            max_attempts: 10_000,
            initial_damping: 0.3,
            min_damping: 1e-12,
            max_damping: 1e3,
            damping_decrease: 0.3,
            damping_increase: 5.0,
            position_weight: 1.0,
            orientation_weight: 0.3,
            null_space_gain: 0.0,
            max_step: 2.0,
            pseudo_inverse: PseudoInverse::default(),
            stall_iterations: 15,
            stall_cost: 1e-5,
        }
    }
}

/// How the damped pseudo-inverse `Jᵀ (J Jᵀ + λ I)⁻¹` is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum PseudoInverse {
    /// From the SVD `J = U Σ Vᵀ` (U and Σ² from the eigen-decomposition of `J Jᵀ`):
    /// `Σ σᵢ / (σᵢ² + λ) vᵢ uᵢᵀ`. One decomposition serves every damping tried on a Jacobian,
    /// and the null-space projector drops exactly the zero singular values.
    Svd,
    /// The same damped pseudo-inverse by a Cholesky solve of `J Jᵀ + λ I` (about ten times
    /// cheaper per iteration on a 6×7 Jacobian).
    #[default]
    Cholesky,
}

enum Decomposed {
    Svd(SymmetricEigen<f64, U6>),
    Normal(Matrix6<f64>),
}

impl Decomposed {
    /// `(J Jᵀ + λ I)⁻¹ v`.
    fn damped_solve(&self, v: &Vector6<f64>, lambda: f64) -> Vector6<f64> {
        match self {
            Self::Svd(eig) => {
                let mut projected = eig.eigenvectors.transpose() * v;
                for (p, s2) in projected.iter_mut().zip(eig.eigenvalues.iter()) {
                    *p /= s2.max(0.0) + lambda;
                }
                eig.eigenvectors * projected
            }
            Self::Normal(jjt) => (jjt + Matrix6::identity() * lambda)
                .cholesky()
                .map_or_else(Vector6::zeros, |c| c.solve(v)),
        }
    }

    /// `(J Jᵀ)⁺ v` over the non-zero singular values (regularised for Cholesky).
    fn projector_solve(&self, v: &Vector6<f64>) -> Vector6<f64> {
        match self {
            Self::Svd(eig) => {
                let mut projected = eig.eigenvectors.transpose() * v;
                for (p, s2) in projected.iter_mut().zip(eig.eigenvalues.iter()) {
                    *p = if *s2 > 1e-8 { *p / s2 } else { 0.0 };
                }
                eig.eigenvectors * projected
            }
            Self::Normal(_) => self.damped_solve(v, 1e-8),
        }
    }
}

struct Workspace {
    jacobian: Matrix6xX<f64>,
    weighted: Matrix6xX<f64>,
}

impl NumericalSolver {
    fn weights(&self) -> Vector6<f64> {
        let (p, o) = (self.position_weight, self.orientation_weight);
        Vector6::new(p, p, p, o, o, o)
    }
}

impl InverseKinematicsSolver for NumericalSolver {
    fn solve(
        &self,
        chain: &Chain,
        base_from_target: &Isometry3<f64>,
        request: &IkRequest,
    ) -> Result<IkOutcome, IkError> {
        let start = Instant::now();
        let seed = request.checked_seed(chain)?;
        let n = chain.dof();
        let tol = request.tolerance;
        let limits = chain.limits();
        let mid: Vec<f64> = limits.iter().map(|l| l.mid()).collect();
        let spans: Vec<f64> = limits
            .iter()
            .map(|l| {
                let (lo, hi) = l.sampling_range();
                (hi - lo).max(1e-6)
            })
            .collect();
        let weights = self.weights();
        let mut ws = Workspace {
            jacobian: Matrix6xX::zeros(n),
            weighted: Matrix6xX::zeros(n),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(request.rng_seed);
        let mut q: Vec<f64> = seed.map_or_else(|| mid.clone(), |s| s.as_slice().to_vec());
        let mut trial = vec![0.0; n];
        let mut step = DVector::<f64>::zeros(n);
        let mut free = vec![true; n];
        let mut total_iterations = 0usize;
        let mut best_cost = f64::INFINITY;
        let (mut best_pos, mut best_rot) = (f64::INFINITY, f64::INFINITY);
        let mut best_q = q.clone();
        let mut restarts = 0usize;
        let mut out_of_time = false;
        let attempts = self.max_attempts.max(1);
        for attempt in 0..attempts {
            if attempt > 0 {
                q = chain.random_values(&mut rng);
                restarts = attempt;
            }
            for (v, l) in q.iter_mut().zip(&limits) {
                *v = l.clamp(*v);
            }
            let mut pose = chain.fk_jacobian_into(&q, &mut ws.jacobian);
            let mut error = pose_error_vector(&pose, base_from_target);
            let mut cost = error.component_mul(&weights).norm_squared();
            let mut lambda = self.initial_damping;
            let mut need_decomposition = true;
            let mut use_null_space = true;
            free.fill(true);
            let mut decomposed: Option<Decomposed> = None;
            for iteration in 0..self.max_iterations {
                let pos_err = error.fixed_rows::<3>(0).norm();
                let rot_err = error.fixed_rows::<3>(3).norm();
                // An attempt still far off after `stall_iterations` is unlikely to converge in
                // time: restart rather than crawl.
                if iteration == self.stall_iterations && cost > self.stall_cost {
                    break;
                }
                if cost < best_cost {
                    best_cost = cost;
                    best_pos = pos_err;
                    best_rot = rot_err;
                    best_q.copy_from_slice(&q);
                }
                if pos_err <= tol.position_m && rot_err <= tol.orientation_rad {
                    let joints = JointVector::from_trusted(q.clone());
                    return Ok(IkOutcome {
                        solutions: vec![IkSolution {
                            joints,
                            position_error_m: pos_err,
                            orientation_error_rad: rot_err,
                        }],
                        solver: SolverKind::Numerical,
                        iterations: total_iterations,
                        restarts,
                        elapsed: start.elapsed(),
                    });
                }
                if start.elapsed() >= request.time_budget {
                    out_of_time = true;
                    break;
                }
                total_iterations += 1;
                // Joints pinned at a limit with the step pushing outward are frozen (their
                // Jacobian column dropped) and the step recomputed: an active set on the limits.
                for _ in 0..=n {
                    if need_decomposition {
                        for ((mut col, jcol), free) in ws
                            .weighted
                            .column_iter_mut()
                            .zip(ws.jacobian.column_iter())
                            .zip(&free)
                        {
                            if *free {
                                col.copy_from(&jcol.component_mul(&weights));
                            } else {
                                col.fill(0.0);
                            }
                        }
                        let jjt: Matrix6<f64> = &ws.weighted * ws.weighted.transpose();
                        decomposed = Some(match self.pseudo_inverse {
                            PseudoInverse::Svd => Decomposed::Svd(SymmetricEigen::new(jjt)),
                            PseudoInverse::Cholesky => Decomposed::Normal(jjt),
                        });
                        need_decomposition = false;
                    }
                    let Some(decomposition) = decomposed.as_ref() else {
                        break;
                    };
                    let y = decomposition.damped_solve(&error.component_mul(&weights), lambda);
                    step.gemv_tr(1.0, &ws.weighted, &y, 0.0);
                    // Null-space posture term toward mid-limits, while far from the goal.
                    if use_null_space
                        && n > 6
                        && self.null_space_gain > 0.0
                        && (pos_err > 1e-4 || rot_err > 1e-4)
                    {
                        let mut z = DVector::<f64>::zeros(n);
                        for (((zi, (qi, mi)), si), f) in
                            z.iter_mut().zip(q.iter().zip(&mid)).zip(&spans).zip(&free)
                        {
                            *zi = if *f {
                                self.null_space_gain * (mi - qi) / si
                            } else {
                                0.0
                            };
                        }
                        // (I − J⁺J) z with J⁺J = Jᵀ U_r Σ_r⁻² U_rᵀ J over the non-zero σ.
                        let jz = &ws.weighted * &z;
                        let back = decomposition.projector_solve(&jz);
                        let mut projection = DVector::<f64>::zeros(n);
                        projection.gemv_tr(1.0, &ws.weighted, &back, 0.0);
                        step += z - projection;
                    }
                    let mut newly_frozen = false;
                    for (((f, v), d), l) in free.iter_mut().zip(&q).zip(step.iter()).zip(&limits) {
                        if *f && ((*v <= l.lower && *d < 0.0) || (*v >= l.upper && *d > 0.0)) {
                            *f = false;
                            newly_frozen = true;
                        }
                    }
                    if !newly_frozen {
                        break;
                    }
                    need_decomposition = true;
                }
                for (d, f) in step.iter_mut().zip(&free) {
                    if !*f {
                        *d = 0.0;
                    }
                }
                let largest = step.amax();
                if largest > self.max_step {
                    step *= self.max_step / largest;
                }
                for (((t, v), d), l) in trial.iter_mut().zip(&q).zip(step.iter()).zip(&limits) {
                    *t = l.clamp(v + d);
                }
                let trial_pose = chain.fk_values(&trial);
                let trial_error = pose_error_vector(&trial_pose, base_from_target);
                let trial_cost = trial_error.component_mul(&weights).norm_squared();
                if trial_cost < cost {
                    std::mem::swap(&mut q, &mut trial);
                    pose = chain.fk_jacobian_into(&q, &mut ws.jacobian);
                    error = pose_error_vector(&pose, base_from_target);
                    cost = trial_cost;
                    lambda = (lambda * self.damping_decrease).max(self.min_damping);
                    need_decomposition = true;
                    use_null_space = true;
                    free.fill(true);
                } else if use_null_space && n > 6 {
                    // Retry without the posture term before damping harder.
                    use_null_space = false;
                } else {
                    lambda *= self.damping_increase;
                    if lambda > self.max_damping {
                        break; // stuck: restart
                    }
                }
            }
            if out_of_time {
                break;
            }
        }
        Err(IkError::Unreachable(Box::new(Unreachable {
            reason: if out_of_time {
                UnreachableReason::BudgetExhausted
            } else {
                UnreachableReason::AttemptsExhausted
            },
            solver: SolverKind::Numerical,
            best_position_error_m: best_pos,
            best_orientation_error_rad: best_rot,
            best_joints: best_cost
                .is_finite()
                .then(|| JointVector::from_trusted(best_q)),
            iterations: total_iterations,
            restarts,
            elapsed: start.elapsed(),
        })))
    }
}
