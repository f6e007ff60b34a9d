//! Closed-form inverse kinematics of the UR family (three parallel middle axes, intersecting
//! wrist axes): detection of that geometry on any [`Chain`] and extraction of its equivalent
//! standard DH parameters, and the solver returning all (up to 8) verified solutions.

use std::f64::consts::{PI, TAU};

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
        Self { r: *iso.rotation.to_rotation_matrix().matrix(), p: iso.translation.vector }
    }
    #[inline]
    fn mul(&self, other: &Frame) -> Frame {
        Frame { r: self.r * other.r, p: self.r * other.p + self.p }
    }
    #[inline]
    fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame { r: rt, p: -(rt * self.p) }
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
    sc5: (f64, f64),
    sc6: (f64, f64),
}

/// The target, prepared once per solve for [`UrGeometry::candidate_residual`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PreparedTarget {
    /// DH0-from-TCP of the target.
    dh0_from_tcp: Frame,
}

/// Geometric tolerance used to recognise parallel/perpendicular/intersecting axes.
const GEOMETRY_TOL: f64 = 1e-7;

fn closest_points(pa: &Vector3<f64>, ua: &Vector3<f64>, pb: &Vector3<f64>, ub: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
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
        let [(u0, p0), (u1, p1), (u2, p2), (u3, p3), (u4, p4), (u5, p5)] = <[_; 6]>::try_from(axes).ok()?;
        let parallel = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm() < GEOMETRY_TOL;
        let perpendicular = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).abs() < GEOMETRY_TOL;
        if !(parallel(&u1, &u2) && parallel(&u1, &u3) && perpendicular(&u0, &u1) && perpendicular(&u3, &u4) && perpendicular(&u4, &u5)) {
            return None;
        }
        let sign = |u: &Vector3<f64>, reference: &Vector3<f64>| if u.dot(reference) >= 0.0 { 1.0 } else { -1.0 };
        let signs = [1.0, 1.0, sign(&u2, &u1), sign(&u3, &u1), 1.0, 1.0];
        let z0 = u0;
        let z1 = u1;
        let z2 = u2 * signs[2];
        let z3 = u3 * signs[3];
        let z4 = u4;
        let z5 = u5;
        let intersect = |pa: &Vector3<f64>, ua: &Vector3<f64>, pb: &Vector3<f64>, ub: &Vector3<f64>| {
            let (a, b) = closest_points(pa, ua, pb, ub)?;
            ((a - b).norm() < GEOMETRY_TOL).then_some(0.5 * (a + b))
        };
        let project = |point: &Vector3<f64>, p: &Vector3<f64>, u: &Vector3<f64>| p + u * (point - p).dot(u);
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
        let dh6_from_tcp = base_from_dh6.inverse().mul(&Frame::from_isometry(&base_from_tcp0));
        // Re-orthonormalise (numerical noise from the constructed axes).
        let dh6_from_tcp = Frame { r: *Rotation3::from_matrix(&dh6_from_tcp.r).matrix(), p: dh6_from_tcp.p };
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
        for ((t, (s, o)), v) in theta.iter_mut().zip(self.signs.iter().zip(&self.offsets)).zip(q) {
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
    /// values. `theta6_hint` is used at the wrist singularity (sin θ5 = 0).
    pub(crate) fn solve_theta(&self, base_from_tcp: &Isometry3<f64>, theta6_hint: f64, out: &mut Vec<Candidate>) -> PreparedTarget {
        out.clear();
        let target = Frame::from_isometry(base_from_tcp);
        let dh0_from_tcp = self.dh0_from_base.mul(&target);
        let prepared = PreparedTarget { dh0_from_tcp };
        let t06 = dh0_from_tcp.mul(&self.tcp_from_dh6);
        let (d1, a2, a3, d4, d5, d6) = (self.d1, self.a2, self.a3, self.d4, self.d5, self.d6);
        let n = t06.r.column(0).into_owned();
        let o = t06.r.column(1).into_owned();
        let a = t06.r.column(2).into_owned();
        let p = t06.p;
        let p5 = p - a * d6;
        let r = p5.x.hypot(p5.y);
        const SLACK: f64 = 1e-9;
        if r < 1e-12 || d4.abs() > r * (1.0 + SLACK) {
            return prepared;
        }
        let phi = p5.y.atan2(p5.x);
        let asin_arg = (d4 / r).clamp(-1.0, 1.0);
        let psi = asin_arg.asin();
        let shoulder = if (asin_arg.abs() - 1.0).abs() < 1e-15 { 1 } else { 2 };
        for theta1 in [phi + psi, phi + PI - psi].into_iter().take(shoulder) {
            let (s1, c1) = theta1.sin_cos();
            let t10 = Frame::dh(c1, s1, d1, 0.0, 0.0, 1.0).inverse();
            let c5 = (p.x * s1 - p.y * c1 - d4) / d6;
            if c5.abs() > 1.0 + SLACK {
                continue;
            }
            let acos5 = c5.clamp(-1.0, 1.0).acos();
            let wrist = if acos5 < 1e-15 { 1 } else { 2 };
            for theta5 in [acos5, -acos5].into_iter().take(wrist) {
                let (s5, c5) = theta5.sin_cos();
                let n_z1 = n.x * s1 - n.y * c1;
                let o_z1 = o.x * s1 - o.y * c1;
                let theta6 = if s5.abs() < 1e-7 { theta6_hint } else { (-o_z1 / s5).atan2(n_z1 / s5) };
                let (s6, c6) = theta6.sin_cos();
                let t45 = Frame::dh(c5, s5, d5, 0.0, 0.0, -1.0);
                let t56 = Frame::dh(c6, s6, d6, 0.0, 1.0, 0.0);
                let t14 = t10.mul(&t06).mul(&t45.mul(&t56).inverse());
                let x = t14.p.x;
                let y = t14.p.y;
                let c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + SLACK {
                    continue;
                }
                let acos3 = c3.clamp(-1.0, 1.0).acos();
                let elbow = if acos3 < 1e-15 { 1 } else { 2 };
                let theta234 = t14.r.m21.atan2(t14.r.m11);
                for theta3 in [acos3, -acos3].into_iter().take(elbow) {
                    let s3 = theta3.sin();
                    let theta2 = y.atan2(x) - (a3 * s3).atan2(a2 + a3 * theta3.cos());
                    let theta4 = theta234 - theta2 - theta3;
                    out.push(Candidate {
                        theta: [theta1, theta2, theta3, theta4, theta5, theta6],
                        sc1: (s1, c1),
                        sc5: (s5, c5),
                        sc6: (s6, c6),
                    });
                }
            }
        }
        prepared
    }

    /// FK residual (m, rad) of a fresh candidate against the prepared target: the planar
    /// shoulder–elbow–wrist-1 part collapses to sums of angles, and the sines and cosines the
    /// solver already has are reused.
    #[inline]
    pub(crate) fn candidate_residual(&self, c: &Candidate, target: &PreparedTarget) -> (f64, f64) {
        let [_, t2, t3, t4, _, _] = c.theta;
        let (s2, c2) = t2.sin_cos();
        let (s23, c23) = (t2 + t3).sin_cos();
        let (s234, c234) = (t2 + t3 + t4).sin_cos();
        let ((s1, c1), (s5, c5), (s6, c6)) = (c.sc1, c.sc5, c.sc6);
        let t01 = Frame::dh(c1, s1, self.d1, 0.0, 0.0, 1.0);
        let mut t14 = Frame::dh(c234, s234, self.d4, 0.0, 0.0, 1.0);
        t14.p = Vector3::new(self.a2 * c2 + self.a3 * c23, self.a2 * s2 + self.a3 * s23, self.d4);
        let t46 = Frame::dh(c5, s5, self.d5, 0.0, 0.0, -1.0).mul(&Frame::dh(c6, s6, self.d6, 0.0, 1.0, 0.0));
        let dh0_from_tcp = t01.mul(&t14).mul(&t46).mul(&self.dh6_from_tcp);
        frame_error(&target.dh0_from_tcp, &dh0_from_tcp)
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

/// Position (m) and rotation (rad) difference of two frames.
fn frame_error(a: &Frame, b: &Frame) -> (f64, f64) {
    let dp = (a.p - b.p).norm();
    let m = a.r.transpose() * b.r;
    let sin_vec = Vector3::new(m.m32 - m.m23, m.m13 - m.m31, m.m21 - m.m12) * 0.5;
    let cos = 0.5 * (m.m11 + m.m22 + m.m33 - 1.0);
    (dp, sin_vec.norm().atan2(cos))
}

/// Wraps an angle into (−π, π].
pub(crate) fn wrap_pi(angle: f64) -> f64 {
    let wrapped = angle - TAU * (angle / TAU).round();
    if wrapped <= -PI { wrapped + TAU } else { wrapped }
}

/// One Gauss–Newton step on a 6-DoF chain toward `target`; returns false if the Jacobian is
/// singular.
pub(crate) fn newton_step(chain: &Chain, q: &mut [f64], target: &Isometry3<f64>, jacobian: &mut Matrix6xX<f64>) -> bool {
    let current = chain.fk_jacobian_into(q, jacobian);
    let error = crate::ik::numeric::pose_error_vector(&current, target);
    let square = nalgebra::Matrix6::from_iterator(jacobian.iter().copied());
    let Some(step) = square.lu().solve(&error) else {
        return false;
    };
    let step: Vector6<f64> = step;
    for (v, d) in q.iter_mut().zip(step.iter()) {
        *v += d;
    }
    true
}
