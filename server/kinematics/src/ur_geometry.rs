//! The UR-family geometry (three parallel middle axes, intersecting wrist axes): recognising it
//! from a chain's joint axes at zero and its forward kinematics, its equivalent standard DH
//! parameters, and its closed-form forward kinematics.
//!
//! This module sits below [`crate::chain`] (which caches the geometry of each chain it builds)
//! and [`crate::ik::analytic`] (which solves with it); it depends on neither.

use nalgebra::{Isometry3, Matrix3, Rotation3, Vector3};

/// A rigid transform as a rotation matrix and a translation: cheaper to compose than
/// quaternions in the closed-form solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Frame {
    pub(crate) r: Matrix3<f64>,
    pub(crate) p: Vector3<f64>,
}

impl Frame {
    /// The same transform as an isometry.
    #[inline]
    pub(crate) fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            r: *iso.rotation.to_rotation_matrix().matrix(),
            p: iso.translation.vector,
        }
    }

    /// The frame with x axis `x`, z axis `z` (y = z × x) and origin `o`.
    fn from_axes(x: Vector3<f64>, z: Vector3<f64>, o: Vector3<f64>) -> Self {
        Self {
            r: Matrix3::from_columns(&[x, z.cross(&x), z]),
            p: o,
        }
    }

    /// `self · other`.
    #[inline(always)]
    pub(crate) fn mul(&self, other: &Frame) -> Frame {
        Frame {
            r: self.r * other.r,
            p: self.r * other.p + self.p,
        }
    }

    /// The inverse transform.
    #[inline]
    pub(crate) fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame {
            r: rt,
            p: -(rt * self.p),
        }
    }

    /// Standard DH transform `Rz(θ)·Tz(d)·Tx(a)·Rx(α)` from cos/sin of θ and α.
    #[inline]
    pub(crate) fn dh(ct: f64, st: f64, d: f64, a: f64, ca: f64, sa: f64) -> Frame {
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
    pub(crate) dh0_from_base: Frame,
    pub(crate) dh6_from_tcp: Frame,
    pub(crate) tcp_from_dh6: Frame,
    /// Largest FK disagreement (m or rad) between this DH model and the chain at test poses.
    pub model_error: f64,
}

/// Geometric tolerance used to recognise parallel/perpendicular/intersecting axes.
const GEOMETRY_TOL: f64 = 1e-7;

/// Largest FK disagreement between the DH model and the chain for the chain to count as UR-like.
const MODEL_TOL: f64 = 1e-6;

/// Joint values at which the DH model is checked against the chain's FK.
const PROBES: [[f64; 6]; 4] = [
    [0.0; 6],
    [0.3, -1.1, 0.9, -0.7, 1.3, 2.1],
    [-2.0, 0.4, -2.3, 1.9, -0.6, -1.4],
    [1.0, 2.0, 3.0, -1.0, -2.0, -3.0],
];

/// The closest points of two lines (point, unit direction), `None` when they are parallel.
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

/// Where two lines (point, unit direction) meet, `None` unless they intersect (within
/// [`GEOMETRY_TOL`]).
fn intersection(
    pa: &Vector3<f64>,
    ua: &Vector3<f64>,
    pb: &Vector3<f64>,
    ub: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let (a, b) = closest_points(pa, ua, pb, ub)?;
    ((a - b).norm() < GEOMETRY_TOL).then_some(0.5 * (a + b))
}

/// The foot of `point` on the line through `p` along the unit direction `u`.
fn project_onto_line(point: &Vector3<f64>, p: &Vector3<f64>, u: &Vector3<f64>) -> Vector3<f64> {
    p + u * (point - p).dot(u)
}

/// The signed angle from `from` to `to` about `axis`.
fn angle_about(from: &Vector3<f64>, to: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    from.cross(to).dot(axis).atan2(from.dot(to))
}

/// Whether six joint directions have the UR pattern: joints 2–4 parallel, joint 1 perpendicular
/// to them, and each wrist axis perpendicular to the one before.
fn has_ur_axis_pattern(u: &[Vector3<f64>; 6]) -> bool {
    let [u0, u1, u2, u3, u4, u5] = u;
    let parallel = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm() < GEOMETRY_TOL;
    let perpendicular = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).abs() < GEOMETRY_TOL;
    parallel(u1, u2)
        && parallel(u1, u3)
        && perpendicular(u0, u1)
        && perpendicular(u3, u4)
        && perpendicular(u4, u5)
}

/// Per joint, the sign of the DH z axis against the joint axis: joints 3 and 4 follow joint 2's
/// direction, the others keep their own.
fn joint_signs(u1: &Vector3<f64>, u2: &Vector3<f64>, u3: &Vector3<f64>) -> [f64; 6] {
    let sign = |u: &Vector3<f64>| if u.dot(u1) >= 0.0 { 1.0 } else { -1.0 };
    [1.0, 1.0, sign(u2), sign(u3), 1.0, 1.0]
}

/// The DH frames 0–6 the UR pattern places on a chain: z axes (one per joint), origins and x axes
/// (frames 0 to 6), and the two link lengths.
struct DhFrames {
    z: [Vector3<f64>; 6],
    origins: [Vector3<f64>; 7],
    x_axes: [Vector3<f64>; 7],
    a2: f64,
    a3: f64,
}

impl DhFrames {
    /// Places the frames from the joint axes' points `p` and DH z axes `z` (at q = 0) and the
    /// TCP's position at q = 0; `None` when the axes do not meet where the pattern needs them to
    /// or a link length is zero.
    fn locate(p: &[Vector3<f64>; 6], z: &[Vector3<f64>; 6], tcp0: &Vector3<f64>) -> Option<Self> {
        let [p0, p1, p2, p3, p4, p5] = p;
        let [z0, z1, z2, z3, z4, z5] = z;
        // Frame 1: at the intersection of the first two axes.
        let o1 = intersection(p0, z0, p1, z1)?;
        let x1 = z0.cross(z1).normalize();
        // Frames 2, 3: common normals of the parallel axes through the previous origin.
        let o2 = project_onto_line(&o1, p2, z2);
        let a2 = (o2 - o1).norm();
        let o3 = project_onto_line(&o2, p3, z3);
        let a3 = (o3 - o2).norm();
        if a2 < GEOMETRY_TOL || a3 < GEOMETRY_TOL {
            return None;
        }
        let x2 = (o2 - o1) / a2;
        let x3 = (o3 - o2) / a3;
        // Frames 4, 5: at the wrist intersections.
        let o4 = intersection(p3, z3, p4, z4)?;
        let x4 = z3.cross(z4).normalize();
        let o5 = intersection(p4, z4, p5, z5)?;
        let x5 = z5.cross(z4).normalize();
        // Frame 6: on the last axis, level with the TCP.
        let o6 = project_onto_line(tcp0, &o5, z5);
        let x6 = x5;
        // Frame 0: on the first axis, nearest the base origin, x along x1.
        let o0 = project_onto_line(&Vector3::zeros(), p0, z0);
        let x0 = x1;
        Some(Self {
            z: *z,
            origins: [o0, o1, o2, o3, o4, o5, o6],
            x_axes: [x0, x1, x2, x3, x4, x5, x6],
            a2,
            a3,
        })
    }

    /// The geometry these frames describe (its model error not yet measured), with the TCP at
    /// `base_from_tcp0` at q = 0.
    fn into_geometry(self, signs: [f64; 6], base_from_tcp0: &Isometry3<f64>) -> UrGeometry {
        let [z0, z1, z2, z3, z4, z5] = self.z;
        let [o0, o1, _, o3, o4, o5, o6] = self.origins;
        let [x0, x1, x2, x3, x4, x5, x6] = self.x_axes;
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
        let base_from_dh0 = Frame::from_axes(x0, z0, o0);
        let base_from_dh6 = Frame::from_axes(x6, z5, o6);
        let dh6_from_tcp = base_from_dh6
            .inverse()
            .mul(&Frame::from_isometry(base_from_tcp0));
        // Re-orthonormalise (numerical noise from the constructed axes).
        let dh6_from_tcp = Frame {
            r: *Rotation3::from_matrix(&dh6_from_tcp.r).matrix(),
            p: dh6_from_tcp.p,
        };
        UrGeometry {
            d1,
            a2: self.a2,
            a3: self.a3,
            d4,
            d5,
            d6,
            signs,
            offsets,
            dh0_from_base: base_from_dh0.inverse(),
            dh6_from_tcp,
            tcp_from_dh6: dh6_from_tcp.inverse(),
            model_error: 0.0,
        }
    }
}

impl UrGeometry {
    /// Recognises the UR pattern from the six joints' `(axis, point on the axis)` at q = 0 (base
    /// frame, revolute joints) and the chain's forward kinematics `fk` (`base_from_tcp`), and
    /// extracts its DH parameters; `None` when the chain is not UR-like.
    pub(crate) fn from_axes(
        axes: &[(Vector3<f64>, Vector3<f64>); 6],
        fk: impl Fn(&[f64; 6]) -> Isometry3<f64>,
    ) -> Option<Self> {
        let u = axes.map(|(u, _)| u);
        let p = axes.map(|(_, p)| p);
        if !has_ur_axis_pattern(&u) {
            return None;
        }
        let [u0, u1, u2, u3, u4, u5] = u;
        let signs = joint_signs(&u1, &u2, &u3);
        let z = [u0, u1, u2 * signs[2], u3 * signs[3], u4, u5];
        let base_from_tcp0 = fk(&[0.0; 6]);
        let frames = DhFrames::locate(&p, &z, &base_from_tcp0.translation.vector)?;
        let mut geometry = frames.into_geometry(signs, &base_from_tcp0);
        let worst = geometry.disagreement_with(fk);
        if worst > MODEL_TOL {
            return None;
        }
        geometry.model_error = worst;
        Some(geometry)
    }

    /// The largest FK disagreement (m or rad) between this DH model and `fk` at [`PROBES`].
    fn disagreement_with(&self, fk: impl Fn(&[f64; 6]) -> Isometry3<f64>) -> f64 {
        let mut worst: f64 = 0.0;
        for q in &PROBES {
            let chain_pose = fk(q);
            let ours = self.fk(q);
            let (dp, dr) = frame_error(&Frame::from_isometry(&chain_pose), &ours);
            worst = worst.max(dp).max(dr);
        }
        worst
    }

    /// `base_from_tcp` by the DH model (the chain's FK, computed in closed form).
    pub(crate) fn fk(&self, q: &[f64; 6]) -> Frame {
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
}

/// Position (m) and rotation (rad) difference of two frames.
#[inline]
pub(crate) fn frame_error(a: &Frame, b: &Frame) -> (f64, f64) {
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
