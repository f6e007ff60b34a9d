//! Closed-form inverse kinematics of the UR family (three parallel middle axes, intersecting
//! wrist axes): [`AnalyticSolver`], which solves a [`UrGeometry`] (recognised on the chain, see
//! [`crate::ur_geometry`]) in closed form and returns all (up to 8) verified solutions, wrapped
//! into the joint limits and polished by Newton steps where they miss the tolerance.

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::time::Instant;

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Vector3, Vector6};
use smallvec::SmallVec;

use crate::chain::{Chain, JointVector};
use crate::ik::request::{
    IkError, IkOutcome, IkRequest, IkSolution, InverseKinematicsSolver, SolutionSet, SolverKind,
    Tolerance, Unreachable, UnreachableReason,
};
use crate::ur_geometry::Frame;
pub use crate::ur_geometry::UrGeometry;

/// The closed-form UR-family solver (see the [module](self)).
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
        let reference = reference_configuration(chain, seed);
        let mut thetas: SmallVec<[Candidate; 8]> = SmallVec::new();
        geometry.solve_theta(
            base_from_target,
            geometry.q6_to_theta6(reference[5]),
            &mut thetas,
        );
        let residuals = Residuals::new(chain, geometry, base_from_target, &request.tolerance);
        let mut verified = Verified::default();
        self.verify(
            &residuals,
            &thetas,
            &reference,
            &request.tolerance,
            &mut verified,
        );
        if verified.solutions.is_empty() {
            return Err(verified.unreachable(thetas.is_empty(), start));
        }
        Ok(verified.outcome(&reference, request.solutions, start))
    }
}

impl AnalyticSolver {
    /// Turns each closed-form candidate into joint values within limits (nearest `reference`),
    /// polishes those that miss the tolerance, and keeps the distinct ones that meet it, in
    /// `verified`.
    fn verify(
        &self,
        residuals: &Residuals<'_>,
        thetas: &[Candidate],
        reference: &[f64; 6],
        tol: &Tolerance,
        verified: &mut Verified,
    ) {
        let mut jacobian: Option<Matrix6xX<f64>> = None;
        for candidate in thetas {
            let mut q = residuals.geometry.theta_to_q(&candidate.theta);
            if !wrap_into_limits(residuals.chain, &mut q, reference) {
                continue;
            }
            verified.any_in_limits = true;
            let (dp, dr) = residuals.of_candidate(candidate, &q);
            let (dp, dr, polish) = self.polish(residuals, &mut q, (dp, dr), tol, &mut jacobian);
            verified.iterations += polish;
            verified.record(
                residuals.chain,
                q,
                (dp, dr),
                polish > 0,
                tol,
                self.duplicate_tol,
            );
        }
    }

    /// Newton steps on `q` while its residual `(dp, dr)` misses the tolerance, at most
    /// [`AnalyticSolver::polish_iterations`]; returns the final residual and the steps taken.
    /// `jacobian` is allocated on first use and kept for the next candidate.
    fn polish(
        &self,
        residuals: &Residuals<'_>,
        q: &mut [f64; 6],
        (mut dp, mut dr): (f64, f64),
        tol: &Tolerance,
        jacobian: &mut Option<Matrix6xX<f64>>,
    ) -> (f64, f64, usize) {
        let mut polish = 0;
        while (dp > tol.position_m || dr > tol.orientation_rad) && polish < self.polish_iterations {
            let jac = jacobian.get_or_insert_with(|| Matrix6xX::zeros(6));
            if !newton_step(residuals.chain, q, residuals.target, jac) {
                break;
            }
            polish += 1;
            (dp, dr) = residuals.of(q);
        }
        (dp, dr, polish)
    }
}

/// The configuration solutions are wrapped toward and sorted by: the seed, else mid-limits.
fn reference_configuration(chain: &Chain, seed: Option<&JointVector>) -> [f64; 6] {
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
    reference
}

/// Moves each value of `q` by 2π into its joint's limits, to the variant nearest `reference`;
/// false (and `q` partly moved) when some joint has no variant within its limits.
fn wrap_into_limits(chain: &Chain, q: &mut [f64; 6], reference: &[f64; 6]) -> bool {
    for ((v, joint), r) in q.iter_mut().zip(chain.joints()).zip(reference) {
        let Some(wrapped) = nearest_variant(*v, *r, joint.limits.lower, joint.limits.upper) else {
            return false;
        };
        *v = wrapped;
    }
    true
}

/// How one solve measures the residual (m, rad) of a configuration against the target.
struct Residuals<'a> {
    chain: &'a Chain,
    geometry: &'a UrGeometry,
    target: &'a Isometry3<f64>,
    /// Whether the closed-form FK stands in for the chain's: when its disagreement is negligible
    /// against the tolerance. The reported residuals then include that disagreement.
    fast: bool,
    /// The disagreement added to fast residuals (0 when not fast).
    model_error: f64,
}

impl<'a> Residuals<'a> {
    /// Chooses the closed-form or the chain's FK for a solve with tolerance `tol`.
    fn new(
        chain: &'a Chain,
        geometry: &'a UrGeometry,
        target: &'a Isometry3<f64>,
        tol: &Tolerance,
    ) -> Self {
        let fast = geometry.model_error < 1e-3 * tol.position_m.min(tol.orientation_rad);
        let model_error = if fast { geometry.model_error } else { 0.0 };
        Self {
            chain,
            geometry,
            target,
            fast,
            model_error,
        }
    }

    /// The residual of joint values `q`.
    fn of(&self, q: &[f64; 6]) -> (f64, f64) {
        if self.fast {
            let (dp, dr) = self.geometry.residual(q, self.target);
            (dp + self.model_error, dr + self.model_error)
        } else {
            crate::chain::pose_error(&self.chain.fk_values(q), self.target)
        }
    }

    /// The residual of a fresh candidate whose joint values (2π variants of its θ, which leave
    /// the pose unchanged) are `q`: from the solver's own sines and cosines when fast.
    fn of_candidate(&self, candidate: &Candidate, q: &[f64; 6]) -> (f64, f64) {
        if self.fast {
            let (dp, dr) = self.geometry.candidate_residual(candidate);
            (dp + self.model_error, dr + self.model_error)
        } else {
            self.of(q)
        }
    }
}

/// What the analytic solver gathers over the closed-form candidates of one target. Filled in
/// place by [`AnalyticSolver::verify`] and read by reference: at ~600 bytes, moving it by value
/// costs a measurable share of a sub-microsecond solve.
struct Verified {
    /// Distinct solutions within tolerance and limits: joint values, position and orientation
    /// residual, in candidate order.
    solutions: SmallVec<[([f64; 6], f64, f64); 8]>,
    /// Whether any candidate could be wrapped into the joint limits.
    any_in_limits: bool,
    /// The smallest residual seen (position, orientation) and its configuration.
    best: (f64, f64, Option<[f64; 6]>),
    /// Polishing steps taken over all candidates.
    iterations: usize,
}

impl Default for Verified {
    /// Nothing gathered yet.
    fn default() -> Self {
        Self {
            solutions: SmallVec::new(),
            any_in_limits: false,
            best: (f64::INFINITY, f64::INFINITY, None),
            iterations: 0,
        }
    }
}

impl Verified {
    /// Takes in a verified candidate `q` with residual `(dp, dr)`: tracks the best residual, and
    /// keeps `q` if it meets the tolerance, is (after polishing) within limits, and is not a
    /// duplicate (within `duplicate_tol`) of one kept before.
    fn record(
        &mut self,
        chain: &Chain,
        q: [f64; 6],
        (dp, dr): (f64, f64),
        polished: bool,
        tol: &Tolerance,
        duplicate_tol: f64,
    ) {
        if dp.max(dr) < self.best.0.max(self.best.1) {
            self.best = (dp, dr, Some(q));
        }
        if dp > tol.position_m
            || dr > tol.orientation_rad
            || (polished && !chain.within_limits(&q, 0.0))
        {
            return;
        }
        let duplicate = self.solutions.iter().any(|(other, _, _)| {
            other
                .iter()
                .zip(&q)
                .all(|(a, b)| (a - b).abs() < duplicate_tol)
        });
        if !duplicate {
            self.solutions.push((q, dp, dr));
        }
    }

    /// The error for a target without solutions; `no_candidates` when the closed form had none.
    fn unreachable(&self, no_candidates: bool, start: Instant) -> IkError {
        let reason = if no_candidates {
            UnreachableReason::OutOfReach
        } else if !self.any_in_limits {
            UnreachableReason::OutsideJointLimits
        } else {
            UnreachableReason::ToleranceNotMet
        };
        IkError::Unreachable(Box::new(Unreachable {
            reason,
            solver: SolverKind::Analytic,
            best_position_error_m: self.best.0,
            best_orientation_error_rad: self.best.1,
            best_joints: self.best.2.map(|q| JointVector::from_trusted_slice(&q)),
            iterations: self.iterations,
            restarts: 0,
            elapsed: start.elapsed(),
        }))
    }

    /// The outcome: solutions nearest `reference` first (only the nearest for
    /// [`SolutionSet::Best`]).
    fn outcome(&self, reference: &[f64; 6], set: SolutionSet, start: Instant) -> IkOutcome {
        let distance = |q: &[f64; 6]| {
            q.iter()
                .zip(reference)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        };
        let mut keyed: SmallVec<[(f64, usize); 8]> = self
            .solutions
            .iter()
            .enumerate()
            .map(|(i, s)| (distance(&s.0), i))
            .collect();
        keyed.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        if set == SolutionSet::Best {
            keyed.truncate(1);
        }
        IkOutcome {
            solutions: keyed
                .iter()
                .filter_map(|(_, i)| self.solutions.get(*i).copied())
                .map(|(q, dp, dr)| IkSolution {
                    joints: JointVector::from_trusted_slice(&q),
                    position_error_m: dp,
                    orientation_error_rad: dr,
                })
                .collect(),
            solver: SolverKind::Analytic,
            iterations: self.iterations,
            restarts: 0,
            elapsed: start.elapsed(),
        }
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
    let mut v = value + TAU * round_fast((reference - value) * (1.0 / TAU));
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

/// One closed-form solution: DH θ values plus the (sin, cos) pairs already known for θ1, θ5, θ6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Candidate {
    pub(crate) theta: [f64; 6],
    sc1: (f64, f64),
    sc2: (f64, f64),
    sc3: (f64, f64),
    sc234: (f64, f64),
    sc5: (f64, f64),
    sc6: (f64, f64),
    /// Frame 4 in frame 1 as the target requires it, given θ1, θ5, θ6.
    t14: Frame,
    /// The TCP's position in frame 4 (fixed by θ5, θ6).
    tcp_in_4: Vector3<f64>,
    /// The target TCP position in frame 1.
    tcp_target_in_1: Vector3<f64>,
}

/// An angle with its sine and cosine: `(θ, sin θ, cos θ)`.
type Angle = (f64, f64, f64);

/// One wrist branch's θ6 and the arm pose it leaves for joints 2–4.
#[derive(Debug, Clone, Copy)]
struct Wrist {
    /// θ6 with its sine and cosine.
    theta6: Angle,
    /// Frame 6 in frame 4: `Rz(θ5)·Tz(d5)·Rx(−π/2)·Rz(θ6)·Tz(d6)`.
    t46: Frame,
    /// Frame 4 in frame 1, as the target requires it.
    t14: Frame,
    /// cos θ3 the planar arm needs for `t14` (not yet clamped to [−1, 1]).
    c3: f64,
}

/// Past-the-limit slack for clamped cosines; verification then decides (and polishing fixes).
const COS_SLACK: f64 = 1e-6;

/// θ6 offsets tried at the wrist singularity: the hint first, then ±π/8 steps away from it.
const SINGULAR_THETA6_STEPS: [f64; 16] = {
    let e = std::f64::consts::PI / 8.0;
    [
        0.0,
        e,
        -e,
        2.0 * e,
        -2.0 * e,
        3.0 * e,
        -3.0 * e,
        4.0 * e,
        -4.0 * e,
        5.0 * e,
        -5.0 * e,
        6.0 * e,
        -6.0 * e,
        7.0 * e,
        -7.0 * e,
        8.0 * e,
    ]
};

impl UrGeometry {
    /// Recognises the UR pattern on `chain` and extracts its DH parameters; `None` when the chain
    /// is not UR-like. The chain finds this when it is built: this is [`Chain::ur_geometry`].
    pub fn detect(chain: &Chain) -> Option<Self> {
        chain.ur_geometry().cloned()
    }

    /// All closed-form solutions for `base_from_tcp`, as DH θ values, before wrapping into joint
    /// values. `theta6_hint` is used at the wrist singularity (sin θ5 = 0). Sines and cosines
    /// come from the geometry (angle sums, square roots) rather than from the angles, so each
    /// solution costs a few `atan2` and no `sin_cos`.
    pub(crate) fn solve_theta(
        &self,
        base_from_tcp: &Isometry3<f64>,
        theta6_hint: f64,
        out: &mut SmallVec<[Candidate; 8]>,
    ) {
        out.clear();
        let target = Frame::from_isometry(base_from_tcp);
        let t06 = self.dh0_from_base.mul(&target).mul(&self.tcp_from_dh6);
        let Some((shoulders, shoulder_count)) = self.shoulders(&t06) else {
            return;
        };
        for shoulder in shoulders.iter().take(shoulder_count) {
            self.solve_wrists(&t06, shoulder, theta6_hint, out);
        }
    }

    /// The θ1 branches for the target `t06` (frame 6 in frame 0) and how many are distinct;
    /// `None` when the wrist centre is on the first axis or within `d4` of it.
    #[inline]
    fn shoulders(&self, t06: &Frame) -> Option<([Angle; 2], usize)> {
        let p = t06.p;
        let a = t06.r.column(2).into_owned();
        let p5 = p - a * self.d6;
        let r = (p5.x * p5.x + p5.y * p5.y).sqrt();
        if r < 1e-12 || self.d4.abs() > r * (1.0 + COS_SLACK) {
            return None;
        }
        // θ1 = φ + ψ or φ + π − ψ, with sin(θ1 − φ) = d4 / r.
        let phi = atan2(p5.y, p5.x);
        let (c_phi, s_phi) = (p5.x / r, p5.y / r);
        let s_psi = (self.d4 / r).clamp(-1.0, 1.0);
        let c_psi = (1.0 - s_psi * s_psi).max(0.0).sqrt();
        let psi = atan2(s_psi, c_psi);
        let shoulders = [
            (
                phi + psi,
                s_phi * c_psi + c_phi * s_psi,
                c_phi * c_psi - s_phi * s_psi,
            ),
            (
                phi + PI - psi,
                -(s_phi * c_psi - c_phi * s_psi),
                -(c_phi * c_psi + s_phi * s_psi),
            ),
        ];
        let shoulder_count = if c_psi < 1e-15 { 1 } else { 2 };
        Some((shoulders, shoulder_count))
    }

    /// Appends the candidates of one shoulder branch: each wrist flip (θ5 = ±acos c5) whose arm
    /// can reach, with its elbow branches.
    #[inline]
    fn solve_wrists(
        &self,
        t06: &Frame,
        &(theta1, s1, c1): &Angle,
        theta6_hint: f64,
        out: &mut SmallVec<[Candidate; 8]>,
    ) {
        let n = t06.r.column(0).into_owned();
        let o = t06.r.column(1).into_owned();
        let p = t06.p;
        let t16 = Frame::dh(c1, s1, self.d1, 0.0, 0.0, 1.0).inverse().mul(t06);
        let c5 = (p.x * s1 - p.y * c1 - self.d4) / self.d6;
        if c5.abs() > 1.0 + COS_SLACK {
            return;
        }
        let c5 = c5.clamp(-1.0, 1.0);
        let s5_abs = (1.0 - c5 * c5).max(0.0).sqrt();
        let acos5 = atan2(s5_abs, c5);
        let wrist_count = if s5_abs < 1e-15 { 1 } else { 2 };
        let n_z1 = n.x * s1 - n.y * c1;
        let o_z1 = o.x * s1 - o.y * c1;
        for &(theta5, s5) in [(acos5, s5_abs), (-acos5, -s5_abs)]
            .iter()
            .take(wrist_count)
        {
            let Some(wrist) = self.wrist(&t16, (s5, c5), (n_z1, o_z1), theta6_hint) else {
                continue;
            };
            self.push_elbows((theta1, s1, c1), (theta5, s5, c5), &wrist, out);
        }
    }

    /// θ6 for the wrist branch with `(sin θ5, cos θ5)`, from the target's `(n, o)` components
    /// along z1, and the arm pose it leaves; `None` when the planar arm cannot reach it. At the
    /// wrist singularity (sin θ5 = 0) the last axis is parallel to joints 2–4 and θ6 is free:
    /// the hint is tried, then values stepping away from it, until the planar arm can reach.
    #[inline]
    fn wrist(
        &self,
        t16: &Frame,
        (s5, c5): (f64, f64),
        (n_z1, o_z1): (f64, f64),
        theta6_hint: f64,
    ) -> Option<Wrist> {
        let (a2, a3) = (self.a2, self.a3);
        let singular = s5.abs() < 1e-7;
        let tries = if singular {
            SINGULAR_THETA6_STEPS.len()
        } else {
            1
        };
        for step in SINGULAR_THETA6_STEPS.iter().take(tries) {
            let (theta6, s6, c6) = if singular {
                let theta6 = theta6_hint + step;
                let (s, c) = theta6.sin_cos();
                (theta6, s, c)
            } else {
                let (y6, x6) = (-o_z1 / s5, n_z1 / s5);
                let h6 = (y6 * y6 + x6 * x6).sqrt();
                (atan2(y6, x6), y6 / h6, x6 / h6)
            };
            let t46 = self.t46((s5, c5), (s6, c6));
            let t14 = t16.mul(&t46.inverse());
            let (x, y) = (t14.p.x, t14.p.y);
            let c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
            if c3.abs() <= 1.0 + COS_SLACK && x * x + y * y >= 1e-24 {
                return Some(Wrist {
                    theta6: (theta6, s6, c6),
                    t46,
                    t14,
                    c3,
                });
            }
        }
        None
    }

    /// `T46 = Rz(θ5)·Tz(d5)·Rx(−π/2)·Rz(θ6)·Tz(d6)`, in closed form from sines and cosines.
    #[inline]
    fn t46(&self, (s5, c5): (f64, f64), (s6, c6): (f64, f64)) -> Frame {
        Frame {
            r: Matrix3::new(c5 * c6, -c5 * s6, -s5, s5 * c6, -s5 * s6, c5, -s6, -c6, 0.0),
            p: Vector3::new(-s5 * self.d6, c5 * self.d6, self.d5),
        }
    }

    /// Appends the elbow branches (θ3 = ±acos c3, then θ2 and θ4) of one shoulder (θ1) and
    /// wrist (θ5, `wrist`) branch.
    #[inline]
    fn push_elbows(
        &self,
        (theta1, s1, c1): Angle,
        (theta5, s5, c5): Angle,
        wrist: &Wrist,
        out: &mut SmallVec<[Candidate; 8]>,
    ) {
        let (a2, a3) = (self.a2, self.a3);
        let Wrist {
            theta6: (theta6, s6, c6),
            t46,
            t14,
            c3,
        } = *wrist;
        let tcp_in_4 = t46.r * self.dh6_from_tcp.p + t46.p;
        let tcp_target_in_1 = t14.r * tcp_in_4 + t14.p;
        let (x, y) = (t14.p.x, t14.p.y);
        let rho = (x * x + y * y).sqrt();
        let c3 = c3.clamp(-1.0, 1.0);
        let s3_abs = (1.0 - c3 * c3).max(0.0).sqrt();
        let acos3 = atan2(s3_abs, c3);
        let elbow_count = if s3_abs < 1e-15 { 1 } else { 2 };
        let (cb, sb) = (x / rho, y / rho);
        let h234 = (t14.r.m21 * t14.r.m21 + t14.r.m11 * t14.r.m11).sqrt();
        let theta234 = atan2(t14.r.m21, t14.r.m11);
        let (s234, c234) = if h234 > 0.0 {
            (t14.r.m21 / h234, t14.r.m11 / h234)
        } else {
            (0.0, 1.0)
        };
        for &(theta3, s3) in [(acos3, s3_abs), (-acos3, -s3_abs)]
            .iter()
            .take(elbow_count)
        {
            let (kx, ky) = (a2 + a3 * c3, a3 * s3);
            let hk = (kx * kx + ky * ky).sqrt();
            let (ck, sk) = if hk > 0.0 {
                (kx / hk, ky / hk)
            } else {
                (1.0, 0.0)
            };
            // θ2 = atan2(y, x) − atan2(ky, kx), as one atan2 of the rotated vector.
            let (c2, s2) = (cb * ck + sb * sk, sb * ck - cb * sk);
            let theta2 = atan2(s2, c2);
            let theta4 = theta234 - theta2 - theta3;
            out.push(Candidate {
                theta: [theta1, theta2, theta3, theta4, theta5, theta6],
                sc1: (s1, c1),
                sc2: (s2, c2),
                sc3: (s3, c3),
                sc234: (s234, c234),
                sc5: (s5, c5),
                sc6: (s6, c6),
                t14,
                tcp_in_4,
                tcp_target_in_1,
            });
        }
    }

    /// FK residual (m, rad) of a fresh candidate. The FK is `T01(θ1) · T14(θ2, θ3, θ4) ·
    /// T46(θ5, θ6) · tcp` and the target equals `T01 · t14 · T46 · tcp` exactly for the `t14` the
    /// solver derived, so the TCP error is that of `T14(θ)` against `t14`, carried to the TCP
    /// (rotation angle unchanged, position through the TCP's lever in frame 4). The planar
    /// `T14(θ)` is built from angle sums of sines and cosines the solver already has.
    #[inline]
    pub(crate) fn candidate_residual(&self, c: &Candidate) -> (f64, f64) {
        let ((s2, c2), (s3, c3), (s234, c234)) = (c.sc2, c.sc3, c.sc234);
        let (c23, s23) = (c2 * c3 - s2 * s3, s2 * c3 + c2 * s3);
        // Rz(θ234) · Rx(π/2)
        let r14 = Matrix3::new(c234, 0.0, s234, s234, 0.0, -c234, 0.0, 1.0, 0.0);
        let p14 = Vector3::new(
            self.a2 * c2 + self.a3 * c23,
            self.a2 * s2 + self.a3 * s23,
            self.d4,
        );
        let dp = (r14 * c.tcp_in_4 + p14 - c.tcp_target_in_1).norm();
        // ‖A − B‖_F = 2√2 · sin(θ/2) for rotations A, B at angle θ.
        let frobenius = (r14 - c.t14.r).norm();
        (dp, small_angle_from_chord(frobenius))
    }

    /// DH θ values to joint values (each wrapped into (−π, π]).
    pub(crate) fn theta_to_q(&self, theta: &[f64; 6]) -> [f64; 6] {
        // (θ − offset) · sign, wrapped.
        let mut q = [0.0; 6];
        for (((q, t), s), o) in q.iter_mut().zip(theta).zip(&self.signs).zip(&self.offsets) {
            *q = wrap_pi(s * (t - o));
        }
        q
    }

    /// Joint value of joint 6 to its DH θ.
    pub(crate) fn q6_to_theta6(&self, q6: f64) -> f64 {
        self.signs[5] * q6 + self.offsets[5]
    }

    /// FK residual (m, rad) of joint values `q` against a target.
    pub(crate) fn residual(&self, q: &[f64; 6], base_from_tcp: &Isometry3<f64>) -> (f64, f64) {
        crate::ur_geometry::frame_error(&Frame::from_isometry(base_from_tcp), &self.fk(q))
    }
}

/// The rotation angle θ from `‖A − B‖_F = 2√2 · sin(θ/2)`.
#[inline]
fn small_angle_from_chord(frobenius: f64) -> f64 {
    let x = frobenius * (0.5 * std::f64::consts::FRAC_1_SQRT_2);
    if x < 1e-4 {
        // 2·asin(x) ≈ 2x + x³/3, exact to 1e-17 here.
        2.0 * x + x * x * x / 3.0
    } else {
        2.0 * x.min(1.0).asin()
    }
}

/// atan(s) for s in [0, 1]: a degree-39 odd minimax polynomial (SLEEF's `atan2k` coefficients),
/// within a few ulp of the correctly rounded value (tested against the standard library).
#[inline(always)]
fn atan_unit(s: f64) -> f64 {
    // Coefficients of t⁰ … t¹⁸, t = s²: atan(s) = s + s·t·Σ kᵢ tⁱ.
    #[allow(
        clippy::excessive_precision,
        reason = "the published coefficients, kept verbatim"
    )]
    const K: [f64; 19] = [
        -0.333333333333311110369124,
        0.199999999996591265594148,
        -0.14285714266771329383765,
        0.111111105648261418443745,
        -0.090908995008245008229153,
        0.0769219538311769618355029,
        -0.0666573579361080525984562,
        0.0587666392926673580854313,
        -0.0523674852303482457616113,
        0.0466667150077840625632675,
        -0.0407629191276836500001934,
        0.0337852580001353069993897,
        -0.0254517624932312641616861,
        0.016599329773529201970117,
        -0.00889896195887655491740809,
        0.00370026744188713119232403,
        -0.00110611831486672482563471,
        0.000209850076645816976906797,
        -1.88796008463073496563746e-05,
    ];
    let [
        k0,
        k1,
        k2,
        k3,
        k4,
        k5,
        k6,
        k7,
        k8,
        k9,
        k10,
        k11,
        k12,
        k13,
        k14,
        k15,
        k16,
        k17,
        k18,
    ] = K;
    // Estrin's scheme: the same polynomial as Horner's, with a shorter dependency chain.
    let t = s * s;
    let t2 = t * t;
    let t4 = t2 * t2;
    let t8 = t4 * t4;
    let t16 = t8 * t8;
    let q0 = (k0 + k1 * t) + (k2 + k3 * t) * t2;
    let q1 = (k4 + k5 * t) + (k6 + k7 * t) * t2;
    let q2 = (k8 + k9 * t) + (k10 + k11 * t) * t2;
    let q3 = (k12 + k13 * t) + (k14 + k15 * t) * t2;
    let q4 = (k16 + k17 * t) + k18 * t2;
    let u = (q0 + q1 * t4) + (q2 + q3 * t4) * t8 + q4 * t16;
    u * t * s + s
}

/// `y.atan2(x)` without libm's slow paths (the closed-form solver calls it ~17 times a solve);
/// non-finite and zero inputs defer to the standard library.
#[inline(always)]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    if !(ax.is_finite() && ay.is_finite()) || (ax == 0.0 && ay == 0.0) {
        return y.atan2(x);
    }
    // Written as selects, not branches: the quadrant of a solver's angles is unpredictable.
    let swap = ay > ax;
    let r = atan_unit(ax.min(ay) / ax.max(ay));
    let r = if swap { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    r.copysign(y)
}

/// Wraps an angle into (−π, π].
pub(crate) fn wrap_pi(angle: f64) -> f64 {
    let mut wrapped = angle;
    if !(-3.0 * PI..=3.0 * PI).contains(&wrapped) {
        wrapped -= TAU * (wrapped / TAU).round();
    }
    // Past about 1e16 the subtraction above leaves a remainder that steps of 2π no longer
    // change: reduce it exactly (a non-finite angle stays NaN and ends the loops at once).
    if !(-3.0 * PI..=3.0 * PI).contains(&wrapped) {
        wrapped = wrapped.rem_euclid(TAU);
    }
    while wrapped > PI {
        wrapped -= TAU;
    }
    while wrapped <= -PI {
        wrapped += TAU;
    }
    wrapped
}

/// Nearest integer of a moderate value without a libm call (baseline x86-64 has no `roundsd`).
#[inline]
pub(crate) fn round_fast(x: f64) -> f64 {
    if x.abs() < 1e15 {
        let t = (x + 0.5) as i64 as f64;
        if t > x + 0.5 { t - 1.0 } else { t }
    } else {
        x.round()
    }
}

/// One Gauss–Newton step (lightly damped, so it stays finite at a singularity) on a 6-DoF chain
/// toward `target`; returns false if no step could be formed.
pub(crate) fn newton_step(
    chain: &Chain,
    q: &mut [f64],
    target: &Isometry3<f64>,
    jacobian: &mut Matrix6xX<f64>,
) -> bool {
    let current = chain.fk_jacobian_into(q, jacobian);
    let error = crate::ik::numeric::pose_error_vector(&current, target);
    let jjt: nalgebra::Matrix6<f64> = &*jacobian * jacobian.transpose();
    let Some(cholesky) = (jjt + nalgebra::Matrix6::identity() * 1e-12).cholesky() else {
        return false;
    };
    let y: Vector6<f64> = cholesky.solve(&error);
    let step = jacobian.transpose() * y;
    for (v, d) in q.iter_mut().zip(step.iter()) {
        *v += d;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn fast_atan2_matches_std() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let scale = [1.0, 1e-3, 1e-9, 1e6][i % 4];
            let (y, x): (f64, f64) = (
                rng.random_range(-1.0..1.0) * scale,
                rng.random_range(-1.0..1.0),
            );
            worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
            worst = worst.max((atan2(x, y) - x.atan2(y)).abs());
        }
        assert!(worst < 1e-15, "worst {worst:e}");
        for (y, x) in [
            (0.0, 0.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (f64::INFINITY, 1.0),
            (f64::NAN, 1.0),
        ] {
            let (a, b) = (atan2(y, x), y.atan2(x));
            assert!(a == b || (a.is_nan() && b.is_nan()), "{y} {x}: {a} vs {b}");
        }
    }
}
