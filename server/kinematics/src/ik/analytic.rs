//! Closed-form inverse kinematics of the UR family (three parallel middle axes, intersecting
//! wrist axes): detection of that geometry on any [`Chain`] and extraction of its equivalent
//! standard DH parameters, and the solver returning all (up to 8) verified solutions.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Rotation3, Vector3, Vector6};

use crate::chain::Chain;

/// A rigid transform as a rotation matrix and a translation: cheaper to compose than
/// quaternions in the closed-form solver.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Frame {
    fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            r: *iso.rotation.to_rotation_matrix().matrix(),
            p: iso.translation.vector,
        }
    }
    #[inline(always)]
    fn mul(&self, other: &Frame) -> Frame {
        Frame {
            r: self.r * other.r,
            p: self.r * other.p + self.p,
        }
    }
    #[inline]
    fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame {
            r: rt,
            p: -(rt * self.p),
        }
    }
    /// Standard DH transform `Rz(θ)·Tz(d)·Tx(a)·Rx(α)` from cos/sin of θ and α.
    #[inline]
    fn dh(ct: f64, st: f64, d: f64, a: f64, ca: f64, sa: f64) -> Frame {
        Frame {
            r: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            p: Vector3::new(a * ct, a * st, d),
        }
    }
}

/// The UR-family geometry of a chain, as standard DH parameters with
/// `α = (π/2, 0, 0, π/2, −π/2, 0)` and `a1 = a4 = a5 = a6 = d2 = d3 = 0`, plus the fixed
/// frames and joint sign/offset mapping `θ_i = sign_i · q_i + offset_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct UrGeometry {
    /// Shoulder height d1.
    pub d1: f64,
    /// Upper-arm length a2.
    pub a2: f64,
    /// Forearm length a3.
    pub a3: f64,
    /// Wrist-1 offset d4.
    pub d4: f64,
    /// Wrist-2 offset d5.
    pub d5: f64,
    /// Wrist-3 offset d6.
    pub d6: f64,
    /// Per joint: +1 or −1, the direction of the DH z axis relative to the joint axis.
    pub signs: [f64; 6],
    /// Per joint: the DH θ at q = 0.
    pub offsets: [f64; 6],
    dh0_from_base: Frame,
    dh6_from_tcp: Frame,
    tcp_from_dh6: Frame,
    /// Largest FK disagreement (m or rad) between this DH model and the chain at test poses.
    pub model_error: f64,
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

/// Geometric tolerance used to recognise parallel/perpendicular/intersecting axes.
const GEOMETRY_TOL: f64 = 1e-7;

fn closest_points(
    pa: &Vector3<f64>,
    ua: &Vector3<f64>,
    pb: &Vector3<f64>,
    ub: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let w = pa - pb;
    let b = ua.dot(ub);
    let denom = 1.0 - b * b;
    if denom < 1e-12 {
        return None;
    }
    let d = ua.dot(&w);
    let e = ub.dot(&w);
    let s = (b * e - d) / denom;
    let t = (e - b * d) / denom;
    Some((pa + ua * s, pb + ub * t))
}

fn angle_about(from: &Vector3<f64>, to: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    from.cross(to).dot(axis).atan2(from.dot(to))
}

impl UrGeometry {
    /// Recognises the UR pattern on `chain` and extracts its DH parameters; `None` when the chain
    /// is not UR-like.
    pub fn detect(chain: &Chain) -> Option<Self> {
        if chain.dof() != 6 || !chain.joints().iter().all(|j| j.kind.is_rotational()) {
            return None;
        }
        let axes = chain.axes_at_zero();
        let [(u0, p0), (u1, p1), (u2, p2), (u3, p3), (u4, p4), (u5, p5)] =
            <[_; 6]>::try_from(axes).ok()?;
        let parallel = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm() < GEOMETRY_TOL;
        let perpendicular = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).abs() < GEOMETRY_TOL;
        if !(parallel(&u1, &u2)
            && parallel(&u1, &u3)
            && perpendicular(&u0, &u1)
            && perpendicular(&u3, &u4)
            && perpendicular(&u4, &u5))
        {
            return None;
        }
        let sign = |u: &Vector3<f64>, reference: &Vector3<f64>| {
            if u.dot(reference) >= 0.0 { 1.0 } else { -1.0 }
        };
        let signs = [1.0, 1.0, sign(&u2, &u1), sign(&u3, &u1), 1.0, 1.0];
        let z0 = u0;
        let z1 = u1;
        let z2 = u2 * signs[2];
        let z3 = u3 * signs[3];
        let z4 = u4;
        let z5 = u5;
        let intersect =
            |pa: &Vector3<f64>, ua: &Vector3<f64>, pb: &Vector3<f64>, ub: &Vector3<f64>| {
                let (a, b) = closest_points(pa, ua, pb, ub)?;
                ((a - b).norm() < GEOMETRY_TOL).then_some(0.5 * (a + b))
            };
        let project =
            |point: &Vector3<f64>, p: &Vector3<f64>, u: &Vector3<f64>| p + u * (point - p).dot(u);
        // Frame 1: at the intersection of the first two axes.
        let o1 = intersect(&p0, &z0, &p1, &z1)?;
        let x1 = z0.cross(&z1).normalize();
        // Frames 2, 3: common normals of the parallel axes through the previous origin.
        let o2 = project(&o1, &p2, &z2);
        let a2 = (o2 - o1).norm();
        let o3 = project(&o2, &p3, &z3);
        let a3 = (o3 - o2).norm();
        if a2 < GEOMETRY_TOL || a3 < GEOMETRY_TOL {
            return None;
        }
        let x2 = (o2 - o1) / a2;
        let x3 = (o3 - o2) / a3;
        // Frames 4, 5: at the wrist intersections.
        let o4 = intersect(&p3, &z3, &p4, &z4)?;
        let x4 = z3.cross(&z4).normalize();
        let o5 = intersect(&p4, &z4, &p5, &z5)?;
        let x5 = z5.cross(&z4).normalize();
        // Frame 6: on the last axis, level with the TCP.
        let base_from_tcp0 = chain.fk_values(&[0.0; 6]);
        let tcp0 = base_from_tcp0.translation.vector;
        let o6 = project(&tcp0, &o5, &z5);
        let x6 = x5;
        // Frame 0: on the first axis, nearest the base origin, x along x1.
        let o0 = project(&Vector3::zeros(), &p0, &z0);
        let x0 = x1;
        let d1 = (o1 - o0).dot(&z0);
        let d4 = (o4 - o3).dot(&z3);
        let d5 = (o5 - o4).dot(&z4);
        let d6 = (o6 - o5).dot(&z5);
        let offsets = [
            angle_about(&x0, &x1, &z0),
            angle_about(&x1, &x2, &z1),
            angle_about(&x2, &x3, &z2),
            angle_about(&x3, &x4, &z3),
            angle_about(&x4, &x5, &z4),
            angle_about(&x5, &x6, &z5),
        ];
        let frame = |x: Vector3<f64>, z: Vector3<f64>, o: Vector3<f64>| Frame {
            r: Matrix3::from_columns(&[x, z.cross(&x), z]),
            p: o,
        };
        let base_from_dh0 = frame(x0, z0, o0);
        let base_from_dh6 = frame(x6, z5, o6);
        let dh6_from_tcp = base_from_dh6
            .inverse()
            .mul(&Frame::from_isometry(&base_from_tcp0));
        // Re-orthonormalise (numerical noise from the constructed axes).
        let dh6_from_tcp = Frame {
            r: *Rotation3::from_matrix(&dh6_from_tcp.r).matrix(),
            p: dh6_from_tcp.p,
        };
        let mut geometry = Self {
            d1,
            a2,
            a3,
            d4,
            d5,
            d6,
            signs,
            offsets,
            dh0_from_base: base_from_dh0.inverse(),
            dh6_from_tcp,
            tcp_from_dh6: dh6_from_tcp.inverse(),
            model_error: 0.0,
        };
        // Check the model against the chain at a few poses.
        let probes: [[f64; 6]; 4] = [
            [0.0; 6],
            [0.3, -1.1, 0.9, -0.7, 1.3, 2.1],
            [-2.0, 0.4, -2.3, 1.9, -0.6, -1.4],
            [1.0, 2.0, 3.0, -1.0, -2.0, -3.0],
        ];
        let mut worst: f64 = 0.0;
        for q in &probes {
            let chain_pose = chain.fk_values(q);
            let ours = geometry.fk(q);
            let (dp, dr) = frame_error(&Frame::from_isometry(&chain_pose), &ours);
            worst = worst.max(dp).max(dr);
        }
        if worst > 1e-6 {
            return None;
        }
        geometry.model_error = worst;
        Some(geometry)
    }

    /// `base_from_tcp` by the DH model (the chain's FK, computed in closed form).
    fn fk(&self, q: &[f64; 6]) -> Frame {
        let mut theta = [0.0; 6];
        for ((t, (s, o)), v) in theta
            .iter_mut()
            .zip(self.signs.iter().zip(&self.offsets))
            .zip(q)
        {
            *t = s * v + o;
        }
        let cs = theta.map(f64::sin_cos);
        self.fk_cs(&cs)
    }

    /// DH0-from-DH6 from (sin, cos) of each θ, then to base/TCP.
    #[inline]
    fn fk_cs(&self, cs: &[(f64, f64); 6]) -> Frame {
        let [(s1, c1), (s2, c2), (s3, c3), (s4, c4), (s5, c5), (s6, c6)] = *cs;
        let t = Frame::dh(c1, s1, self.d1, 0.0, 0.0, 1.0)
            .mul(&Frame::dh(c2, s2, 0.0, self.a2, 1.0, 0.0))
            .mul(&Frame::dh(c3, s3, 0.0, self.a3, 1.0, 0.0))
            .mul(&Frame::dh(c4, s4, self.d4, 0.0, 0.0, 1.0))
            .mul(&Frame::dh(c5, s5, self.d5, 0.0, 0.0, -1.0))
            .mul(&Frame::dh(c6, s6, self.d6, 0.0, 1.0, 0.0));
        self.dh0_from_base.inverse().mul(&t).mul(&self.dh6_from_tcp)
    }

    /// All closed-form solutions for `base_from_tcp`, as DH θ values, before wrapping into joint
    /// values. `theta6_hint` is used at the wrist singularity (sin θ5 = 0). Sines and cosines
    /// come from the geometry (angle sums, square roots) rather than from the angles, so each
    /// solution costs a few `atan2` and no `sin_cos`.
    pub(crate) fn solve_theta(
        &self,
        base_from_tcp: &Isometry3<f64>,
        theta6_hint: f64,
        out: &mut smallvec::SmallVec<[Candidate; 8]>,
    ) {
        out.clear();
        let target = Frame::from_isometry(base_from_tcp);
        let t06 = self.dh0_from_base.mul(&target).mul(&self.tcp_from_dh6);
        let (d1, a2, a3, d4, d5, d6) = (self.d1, self.a2, self.a3, self.d4, self.d5, self.d6);
        let n = t06.r.column(0).into_owned();
        let o = t06.r.column(1).into_owned();
        let p = t06.p;
        let a = t06.r.column(2).into_owned();
        let p5 = p - a * d6;
        let r = (p5.x * p5.x + p5.y * p5.y).sqrt();
        // Past-the-limit slack for clamped cosines; verification then decides (and polishing fixes).
        const SLACK: f64 = 1e-6;
        if r < 1e-12 || d4.abs() > r * (1.0 + SLACK) {
            return;
        }
        // θ1 = φ + ψ or φ + π − ψ, with sin(θ1 − φ) = d4 / r.
        let phi = atan2(p5.y, p5.x);
        let (c_phi, s_phi) = (p5.x / r, p5.y / r);
        let s_psi = (d4 / r).clamp(-1.0, 1.0);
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
        for &(theta1, s1, c1) in shoulders.iter().take(shoulder_count) {
            let t16 = Frame::dh(c1, s1, d1, 0.0, 0.0, 1.0).inverse().mul(&t06);
            let c5 = (p.x * s1 - p.y * c1 - d4) / d6;
            if c5.abs() > 1.0 + SLACK {
                continue;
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
                // At the wrist singularity (sin θ5 = 0) the last axis is parallel to joints 2–4
                // and θ6 is free: try the hint, then values stepping away from it, until the
                // planar arm can reach.
                let singular = s5.abs() < 1e-7;
                let tries = if singular {
                    SINGULAR_THETA6_STEPS.len()
                } else {
                    1
                };
                let mut reachable = None;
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
                    // T46 = Rz(θ5)·Tz(d5)·Rx(−π/2)·Rz(θ6)·Tz(d6), in closed form.
                    let t46 = Frame {
                        r: Matrix3::new(
                            c5 * c6,
                            -c5 * s6,
                            -s5,
                            s5 * c6,
                            -s5 * s6,
                            c5,
                            -s6,
                            -c6,
                            0.0,
                        ),
                        p: Vector3::new(-s5 * d6, c5 * d6, d5),
                    };
                    let t14 = t16.mul(&t46.inverse());
                    let (x, y) = (t14.p.x, t14.p.y);
                    let c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                    if c3.abs() <= 1.0 + SLACK && x * x + y * y >= 1e-24 {
                        reachable = Some((theta6, s6, c6, t46, t14, c3));
                        break;
                    }
                }
                let Some((theta6, s6, c6, t46, t14, c3)) = reachable else {
                    continue;
                };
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
        frame_error(&Frame::from_isometry(base_from_tcp), &self.fk(q))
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

/// Position (m) and rotation (rad) difference of two frames.
#[inline]
fn frame_error(a: &Frame, b: &Frame) -> (f64, f64) {
    let dp = (a.p - b.p).norm();
    let m = a.r.transpose() * b.r;
    let sin_vec = Vector3::new(m.m32 - m.m23, m.m13 - m.m31, m.m21 - m.m12) * 0.5;
    let cos = 0.5 * (m.m11 + m.m22 + m.m33 - 1.0);
    let sin = sin_vec.norm();
    // Small angles (the usual case when verifying): asin(s) ≈ s + s³/6, exact to 1e-13 here.
    let angle = if cos > 0.0 && sin < 1e-3 {
        sin + sin * sin * sin / 6.0
    } else {
        sin.atan2(cos)
    };
    (dp, angle)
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
