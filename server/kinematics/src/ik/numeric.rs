//! Numerical inverse kinematics for any chain: damped least squares (Levenberg–Marquardt) with
//! adaptive damping on an SVD of the weighted Jacobian, a null-space posture term for
//! redundant arms, joint limits by clamping, and seeded random restarts inside a time budget.

use std::time::{Duration, Instant};

use nalgebra::{DVector, Isometry3, Matrix6, Matrix6xX, SymmetricEigen, U6, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::chain::{Chain, JointLimits, JointVector};
use crate::ik::request::{
    IkError, IkOutcome, IkRequest, IkSolution, InverseKinematicsSolver, SolverKind, Tolerance,
    Unreachable, UnreachableReason,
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

/// A decomposition of the weighted `J Jᵀ`, from which damped solves are cheap.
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

/// The Jacobian and its weighted copy (frozen joints' columns zeroed), reused by every step.
struct Workspace {
    jacobian: Matrix6xX<f64>,
    weighted: Matrix6xX<f64>,
}

impl NumericalSolver {
    /// The per-row error weights: position rows, then orientation rows.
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
        let mut search = Search::new(self, chain, base_from_target, request, seed, start);
        let mut rng = ChaCha8Rng::seed_from_u64(request.rng_seed);
        let mut out_of_time = false;
        for attempt in 0..self.max_attempts.max(1) {
            if attempt > 0 {
                search.q = chain.random_values(&mut rng);
                search.restarts = attempt;
            }
            match search.attempt() {
                AttemptEnd::Converged(outcome) => return Ok(outcome),
                AttemptEnd::OutOfTime => {
                    out_of_time = true;
                    break;
                }
                AttemptEnd::GaveUp => {}
            }
        }
        Err(search.unreachable(out_of_time))
    }
}

/// How one attempt ended.
enum AttemptEnd {
    /// The pose was reached.
    Converged(IkOutcome),
    /// The time budget ran out: no more attempts.
    OutOfTime,
    /// The attempt stalled, got stuck or used its iterations: restart.
    GaveUp,
}

/// The lowest-cost configuration seen over all attempts.
struct Best {
    /// Weighted squared error (infinite until a configuration was evaluated).
    cost: f64,
    /// Its position error, metres.
    position: f64,
    /// Its orientation error, radians.
    orientation: f64,
    /// Its joint values.
    q: Vec<f64>,
}

/// The state of one attempt, from one start configuration.
struct Attempt {
    /// Pose error of the current configuration (see [`pose_error_vector`]).
    error: Vector6<f64>,
    /// Weighted squared norm of `error`.
    cost: f64,
    /// Damping λ.
    lambda: f64,
    /// Whether the weighted Jacobian changed since `decomposed` was computed.
    need_decomposition: bool,
    /// Whether the next step includes the null-space posture term.
    use_null_space: bool,
    /// The decomposition of the current weighted Jacobian.
    decomposed: Option<Decomposed>,
}

/// One numerical solve: its fixed inputs, and the state carried across attempts.
struct Search<'a> {
    solver: &'a NumericalSolver,
    chain: &'a Chain,
    target: &'a Isometry3<f64>,
    tol: Tolerance,
    budget: Duration,
    start: Instant,
    limits: Vec<JointLimits>,
    /// Mid-limits configuration, the null-space term's goal.
    mid: Vec<f64>,
    /// Each joint's sampling range (at least 1e-6), scaling the null-space term.
    spans: Vec<f64>,
    weights: Vector6<f64>,
    ws: Workspace,
    /// The current configuration.
    q: Vec<f64>,
    /// The configuration a step would lead to.
    trial: Vec<f64>,
    /// The current step.
    step: DVector<f64>,
    /// Per joint: false while frozen at a limit for the current step.
    free: Vec<bool>,
    total_iterations: usize,
    restarts: usize,
    best: Best,
}

impl<'a> Search<'a> {
    /// A search starting from `seed`, else mid-limits.
    fn new(
        solver: &'a NumericalSolver,
        chain: &'a Chain,
        target: &'a Isometry3<f64>,
        request: &IkRequest,
        seed: Option<&JointVector>,
        start: Instant,
    ) -> Self {
        let n = chain.dof();
        let limits = chain.limits();
        let mid: Vec<f64> = limits.iter().map(|l| l.mid()).collect();
        let spans: Vec<f64> = limits
            .iter()
            .map(|l| {
                let (lo, hi) = l.sampling_range();
                (hi - lo).max(1e-6)
            })
            .collect();
        let q: Vec<f64> = seed.map_or_else(|| mid.clone(), |s| s.as_slice().to_vec());
        Self {
            solver,
            chain,
            target,
            tol: request.tolerance,
            budget: request.time_budget,
            start,
            limits,
            mid,
            spans,
            weights: solver.weights(),
            ws: Workspace {
                jacobian: Matrix6xX::zeros(n),
                weighted: Matrix6xX::zeros(n),
            },
            best: Best {
                cost: f64::INFINITY,
                position: f64::INFINITY,
                orientation: f64::INFINITY,
                q: q.clone(),
            },
            q,
            trial: vec![0.0; n],
            step: DVector::<f64>::zeros(n),
            free: vec![true; n],
            total_iterations: 0,
            restarts: 0,
        }
    }

    /// Runs one attempt from `self.q` (clamped into the limits first): damped steps until the
    /// pose is reached, the attempt stalls or gets stuck, its iterations run out, or time does.
    fn attempt(&mut self) -> AttemptEnd {
        for (v, l) in self.q.iter_mut().zip(&self.limits) {
            *v = l.clamp(*v);
        }
        let mut state = self.start_attempt();
        for iteration in 0..self.solver.max_iterations {
            let pos_err = state.error.fixed_rows::<3>(0).norm();
            let rot_err = state.error.fixed_rows::<3>(3).norm();
            // An attempt still far off after `stall_iterations` is unlikely to converge in
            // time: restart rather than crawl.
            if iteration == self.solver.stall_iterations && state.cost > self.solver.stall_cost {
                return AttemptEnd::GaveUp;
            }
            self.record_best(state.cost, pos_err, rot_err);
            if pos_err <= self.tol.position_m && rot_err <= self.tol.orientation_rad {
                return AttemptEnd::Converged(self.outcome(pos_err, rot_err));
            }
            if self.start.elapsed() >= self.budget {
                return AttemptEnd::OutOfTime;
            }
            self.total_iterations += 1;
            self.compute_step(&mut state, pos_err, rot_err);
            self.limit_step();
            if !self.take_or_damp(&mut state) {
                return AttemptEnd::GaveUp; // stuck: restart
            }
        }
        AttemptEnd::GaveUp
    }

    /// The attempt's state at `self.q`: its FK, Jacobian and error, the initial damping, every
    /// joint free.
    fn start_attempt(&mut self) -> Attempt {
        let pose = self.chain.fk_jacobian_into(&self.q, &mut self.ws.jacobian);
        let error = pose_error_vector(&pose, self.target);
        let cost = error.component_mul(&self.weights).norm_squared();
        self.free.fill(true);
        Attempt {
            error,
            cost,
            lambda: self.solver.initial_damping,
            need_decomposition: true,
            use_null_space: true,
            decomposed: None,
        }
    }

    /// Remembers `self.q` as the best configuration if its `cost` is the lowest so far.
    fn record_best(&mut self, cost: f64, pos_err: f64, rot_err: f64) {
        if cost < self.best.cost {
            self.best.cost = cost;
            self.best.position = pos_err;
            self.best.orientation = rot_err;
            self.best.q.copy_from_slice(&self.q);
        }
    }

    /// Computes the damped least-squares step into `self.step` (with the null-space posture term
    /// while far from the goal). Joints pinned at a limit with the step pushing outward are
    /// frozen (their Jacobian column dropped) and the step recomputed: an active set on the
    /// limits.
    fn compute_step(&mut self, state: &mut Attempt, pos_err: f64, rot_err: f64) {
        let n = self.chain.dof();
        for _ in 0..=n {
            if state.need_decomposition {
                state.decomposed = Some(self.decompose());
                state.need_decomposition = false;
            }
            let Some(decomposition) = state.decomposed.as_ref() else {
                break;
            };
            let y =
                decomposition.damped_solve(&state.error.component_mul(&self.weights), state.lambda);
            self.step.gemv_tr(1.0, &self.ws.weighted, &y, 0.0);
            // Null-space posture term toward mid-limits, while far from the goal.
            if state.use_null_space
                && n > 6
                && self.solver.null_space_gain > 0.0
                && (pos_err > 1e-4 || rot_err > 1e-4)
            {
                self.add_null_space_term(decomposition);
            }
            if !self.freeze_pinned_joints() {
                break;
            }
            state.need_decomposition = true;
        }
    }

    /// Weights the free joints' Jacobian columns (zeroing the frozen ones) into
    /// `self.ws.weighted` and decomposes `J Jᵀ` the way [`NumericalSolver::pseudo_inverse`] says.
    fn decompose(&mut self) -> Decomposed {
        for ((mut col, jcol), free) in self
            .ws
            .weighted
            .column_iter_mut()
            .zip(self.ws.jacobian.column_iter())
            .zip(&self.free)
        {
            if *free {
                col.copy_from(&jcol.component_mul(&self.weights));
            } else {
                col.fill(0.0);
            }
        }
        let jjt: Matrix6<f64> = &self.ws.weighted * self.ws.weighted.transpose();
        match self.solver.pseudo_inverse {
            PseudoInverse::Svd => Decomposed::Svd(SymmetricEigen::new(jjt)),
            PseudoInverse::Cholesky => Decomposed::Normal(jjt),
        }
    }

    /// Adds to `self.step` the pull of the free joints toward mid-limits, projected into the
    /// weighted Jacobian's null space: `(I − J⁺J) z`.
    fn add_null_space_term(&mut self, decomposition: &Decomposed) {
        let n = self.chain.dof();
        let mut z = DVector::<f64>::zeros(n);
        for (((zi, (qi, mi)), si), f) in z
            .iter_mut()
            .zip(self.q.iter().zip(&self.mid))
            .zip(&self.spans)
            .zip(&self.free)
        {
            *zi = if *f {
                self.solver.null_space_gain * (mi - qi) / si
            } else {
                0.0
            };
        }
        // (I − J⁺J) z with J⁺J = Jᵀ U_r Σ_r⁻² U_rᵀ J over the non-zero σ.
        let jz = &self.ws.weighted * &z;
        let back = decomposition.projector_solve(&jz);
        let mut projection = DVector::<f64>::zeros(n);
        projection.gemv_tr(1.0, &self.ws.weighted, &back, 0.0);
        self.step += z - projection;
    }

    /// Freezes each free joint at a limit that the step pushes outward; whether any was.
    fn freeze_pinned_joints(&mut self) -> bool {
        let mut newly_frozen = false;
        for (((f, v), d), l) in self
            .free
            .iter_mut()
            .zip(&self.q)
            .zip(self.step.iter())
            .zip(&self.limits)
        {
            if *f && ((*v <= l.lower && *d < 0.0) || (*v >= l.upper && *d > 0.0)) {
                *f = false;
                newly_frozen = true;
            }
        }
        newly_frozen
    }

    /// Zeroes the frozen joints' step and scales the step down to
    /// [`NumericalSolver::max_step`].
    fn limit_step(&mut self) {
        for (d, f) in self.step.iter_mut().zip(&self.free) {
            if !*f {
                *d = 0.0;
            }
        }
        let largest = self.step.amax();
        if largest > self.solver.max_step {
            self.step *= self.solver.max_step / largest;
        }
    }

    /// Tries the step (clamped into the limits): takes it and lowers the damping if it lowers the
    /// cost, else retries without the posture term (redundant chains) or raises the damping.
    /// False when the damping passes [`NumericalSolver::max_damping`] (the attempt is stuck).
    fn take_or_damp(&mut self, state: &mut Attempt) -> bool {
        for (((t, v), d), l) in self
            .trial
            .iter_mut()
            .zip(&self.q)
            .zip(self.step.iter())
            .zip(&self.limits)
        {
            *t = l.clamp(v + d);
        }
        let trial_pose = self.chain.fk_values(&self.trial);
        let trial_error = pose_error_vector(&trial_pose, self.target);
        let trial_cost = trial_error.component_mul(&self.weights).norm_squared();
        if trial_cost < state.cost {
            std::mem::swap(&mut self.q, &mut self.trial);
            let pose = self.chain.fk_jacobian_into(&self.q, &mut self.ws.jacobian);
            state.error = pose_error_vector(&pose, self.target);
            state.cost = trial_cost;
            state.lambda =
                (state.lambda * self.solver.damping_decrease).max(self.solver.min_damping);
            state.need_decomposition = true;
            state.use_null_space = true;
            self.free.fill(true);
        } else if state.use_null_space && self.chain.dof() > 6 {
            // Retry without the posture term before damping harder.
            state.use_null_space = false;
        } else {
            state.lambda *= self.solver.damping_increase;
            if state.lambda > self.solver.max_damping {
                return false;
            }
        }
        true
    }

    /// The outcome for the converged configuration `self.q`.
    fn outcome(&self, pos_err: f64, rot_err: f64) -> IkOutcome {
        let joints = JointVector::from_trusted(self.q.clone());
        IkOutcome {
            solutions: vec![IkSolution {
                joints,
                position_error_m: pos_err,
                orientation_error_rad: rot_err,
            }],
            solver: SolverKind::Numerical,
            iterations: self.total_iterations,
            restarts: self.restarts,
            elapsed: self.start.elapsed(),
        }
    }

    /// The error once the attempts (or, if `out_of_time`, the budget) ran out, with the best
    /// configuration seen.
    fn unreachable(self, out_of_time: bool) -> IkError {
        IkError::Unreachable(Box::new(Unreachable {
            reason: if out_of_time {
                UnreachableReason::BudgetExhausted
            } else {
                UnreachableReason::AttemptsExhausted
            },
            solver: SolverKind::Numerical,
            best_position_error_m: self.best.position,
            best_orientation_error_rad: self.best.orientation,
            best_joints: self
                .best
                .cost
                .is_finite()
                .then(|| JointVector::from_trusted(self.best.q)),
            iterations: self.total_iterations,
            restarts: self.restarts,
            elapsed: self.start.elapsed(),
        }))
    }
}
