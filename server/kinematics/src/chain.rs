//! The serial-chain model: joints between a base and a tip link, the TCP offset, checked joint
//! vectors, forward kinematics of the TCP and of every link, and the geometric Jacobian.
//!
//! Each chain caches whether it has the UR-family geometry ([`crate::ur_geometry`], a module
//! below this one); the inverse-kinematics modules build on the chain, never the other way.

use nalgebra::{Isometry3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use smallvec::SmallVec;

use crate::error::{JointError, ModelError};
use crate::ur_geometry::UrGeometry;

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis, within limits (radians).
    Revolute,
    /// Rotation about the axis without limits (radians).
    Continuous,
    /// Translation along the axis (metres).
    Prismatic,
}

impl JointKind {
    /// Whether the joint rotates (revolute or continuous).
    pub fn is_rotational(self) -> bool {
        matches!(self, Self::Revolute | Self::Continuous)
    }
}

/// Position limits of one joint (radians or metres). Continuous joints have infinite limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest allowed value.
    pub lower: f64,
    /// Highest allowed value.
    pub upper: f64,
}

impl JointLimits {
    /// No limits (a continuous joint).
    pub const UNBOUNDED: Self = Self {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
    };

    /// Whether `value` lies within the limits (inclusive).
    pub fn contains(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }

    /// The middle of the range, 0 for unbounded sides.
    pub fn mid(&self) -> f64 {
        let (lo, hi) = self.sampling_range();
        0.5 * lo + 0.5 * hi
    }

    /// The finite range random configurations are drawn from: the limits, with an infinite side
    /// replaced by ±π.
    pub fn sampling_range(&self) -> (f64, f64) {
        let lo = if self.lower.is_finite() {
            self.lower
        } else {
            -std::f64::consts::PI
        };
        let hi = if self.upper.is_finite() {
            self.upper
        } else {
            std::f64::consts::PI
        };
        (lo, hi)
    }

    /// A value drawn uniformly from [`Self::sampling_range`]. Limits so far apart that their
    /// difference overflows (finite, but beyond ±9·10³⁰⁷) are drawn about the middle with
    /// half-widths instead of failing.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let (lo, hi) = self.sampling_range();
        if hi <= lo {
            lo
        } else if ((hi - lo) * 2.0).is_finite() {
            rng.random_range(lo..=hi)
        } else {
            let half = 0.5 * hi - 0.5 * lo;
            (self.mid() + half * rng.random_range(-1.0..=1.0)).clamp(lo, hi)
        }
    }

    /// `value` clamped into the limits.
    pub fn clamp(&self, value: f64) -> f64 {
        value.max(self.lower).min(self.upper)
    }
}

/// One movable joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name (from the URDF, or `joint1`.. for DH tables).
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Fixed transform from the previous joint's moving frame (or the base) to this joint's frame
    /// at zero position; fixed joints in between are folded in.
    pub parent_from_joint: Isometry3<f64>,
    /// The motion axis, in the joint's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position limits.
    pub limits: JointLimits,
}

impl Joint {
    /// The joint's motion as a transform for position `q`.
    #[inline]
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
            JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
        }
    }
}

/// A link frame on the chain, for [`Chain::link_poses`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LinkFrame {
    pub(crate) name: String,
    /// Index of the last movable joint before the link; `None` for links rigid with the base.
    pub(crate) after_joint: Option<usize>,
    /// Fixed transform from that joint's moving frame (or the base) to the link.
    pub(crate) joint_from_link: Isometry3<f64>,
}

/// A joint vector checked against a chain: its length is the chain's DoF and every value is
/// finite. Build it with [`Chain::joint_vector`]; whether it is within limits is a separate check
/// ([`Chain::check_limits`]).
#[derive(Debug, Clone, PartialEq)]
pub struct JointVector(SmallVec<[f64; 8]>);

impl JointVector {
    /// The values, one per joint (radians or metres).
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }

    /// The values as a vector.
    pub fn into_vec(self) -> Vec<f64> {
        self.0.into_vec()
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are no values (never for a vector built by a chain).
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Wraps values the crate produced itself (already finite, right length).
    pub(crate) fn from_trusted(values: Vec<f64>) -> Self {
        Self(SmallVec::from_vec(values))
    }

    /// Wraps values the crate produced itself, without a heap allocation for up to 8 joints.
    pub(crate) fn from_trusted_slice(values: &[f64]) -> Self {
        Self(SmallVec::from_slice(values))
    }
}

impl AsRef<[f64]> for JointVector {
    fn as_ref(&self) -> &[f64] {
        &self.0
    }
}

/// A serial kinematic chain from a base link to a tip link, with an optional TCP offset.
///
/// Poses are `base_from_*` isometries in metres. [`Chain::fk`] gives `base_from_tcp`, where the
/// TCP is the tip link moved by [`Chain::tip_from_tcp`] (identity unless set).
///
/// ```
/// use graspd_kinematics::{Chain, DhTable};
/// let chain = Chain::from_dh(&DhTable::ur5e())?;
/// assert_eq!(chain.dof(), 6);
/// let q = chain.joint_vector(vec![0.0; 6])?;
/// let base_from_tcp = chain.fk(&q);
/// // UR5e at zero: the flange is at x = a2 + a3 = -0.8172, y = -(d4 + d6) = -0.2329.
/// assert!((base_from_tcp.translation.x + 0.8172).abs() < 1e-9);
/// assert!((base_from_tcp.translation.y + 0.2329).abs() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Chain {
    base_link: String,
    tip_link: String,
    joints: Vec<Joint>,
    links: Vec<LinkFrame>,
    last_from_tip: Isometry3<f64>,
    tip_from_tcp: Isometry3<f64>,
    ur: Option<UrGeometry>,
}

impl Chain {
    /// A chain from its parts (built by the URDF and DH readers), with every limit and fixed
    /// transform checked and its UR-family geometry, if any, detected.
    pub(crate) fn new(
        base_link: String,
        tip_link: String,
        joints: Vec<Joint>,
        links: Vec<LinkFrame>,
        last_from_tip: Isometry3<f64>,
    ) -> Result<Self, ModelError> {
        if joints.is_empty() {
            return Err(ModelError::NoJoints {
                base: base_link,
                tip: tip_link,
            });
        }
        for joint in &joints {
            let JointLimits { lower, upper } = joint.limits;
            let bad = lower.is_nan()
                || upper.is_nan()
                || lower > upper
                || (joint.kind != JointKind::Continuous
                    && !(lower.is_finite() && upper.is_finite()));
            if bad {
                return Err(ModelError::BadLimits {
                    joint: joint.name.clone(),
                    lower,
                    upper,
                });
            }
            check_isometry(&joint.parent_from_joint, &joint.name)?;
        }
        check_isometry(&last_from_tip, "tip")?;
        let mut chain = Self {
            base_link,
            tip_link,
            joints,
            links,
            last_from_tip,
            tip_from_tcp: Isometry3::identity(),
            ur: None,
        };
        chain.ur = chain.detect_ur_geometry();
        Ok(chain)
    }

    /// The same chain with a TCP offset (`tip_from_tcp`, in the tip link's frame).
    ///
    /// ```
    /// use graspd_kinematics::{Chain, DhTable};
    /// use nalgebra::{Isometry3, Vector3};
    /// let chain = Chain::from_dh(&DhTable::ur5e())?
    ///     .with_tip_from_tcp(Isometry3::translation(0.0, 0.0, 0.1))?;
    /// assert!(chain.is_ur_like()); // the analytic solver still applies
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_tip_from_tcp(mut self, tip_from_tcp: Isometry3<f64>) -> Result<Self, ModelError> {
        check_isometry(&tip_from_tcp, "tip_from_tcp")?;
        self.tip_from_tcp = tip_from_tcp;
        self.ur = self.detect_ur_geometry();
        Ok(self)
    }

    /// Degrees of freedom (number of movable joints).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The base link's name.
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// The tip link's name.
    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// The movable joints, base to tip.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The movable joints' names, base to tip.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The joints' limits, base to tip.
    pub fn limits(&self) -> Vec<JointLimits> {
        self.joints.iter().map(|j| j.limits).collect()
    }

    /// The names of the links on the chain (base first), matching [`Chain::link_poses`].
    pub fn link_names(&self) -> Vec<&str> {
        self.links.iter().map(|l| l.name.as_str()).collect()
    }

    /// The TCP offset in the tip frame.
    pub fn tip_from_tcp(&self) -> &Isometry3<f64> {
        &self.tip_from_tcp
    }

    /// The UR-family geometry of the chain as it is now (joints and TCP offset): six rotational
    /// joints whose axes at q = 0 have the UR pattern and whose DH model matches the FK.
    fn detect_ur_geometry(&self) -> Option<UrGeometry> {
        if self.dof() != 6 || !self.joints.iter().all(|j| j.kind.is_rotational()) {
            return None;
        }
        let axes = <[_; 6]>::try_from(self.axes_at_zero()).ok()?;
        UrGeometry::from_axes(&axes, |q| self.fk_values(q))
    }

    /// Whether the chain has the UR-family geometry the analytic solver needs.
    pub fn is_ur_like(&self) -> bool {
        self.ur.is_some()
    }

    /// The UR-family geometry found on the chain (equivalent DH parameters, joint signs and
    /// offsets), if it has one.
    pub fn ur_geometry(&self) -> Option<&UrGeometry> {
        self.ur.as_ref()
    }

    /// Checks a joint vector once: length is the DoF, every value finite.
    ///
    /// ```
    /// use graspd_kinematics::{Chain, DhTable, JointError};
    /// let chain = Chain::from_dh(&DhTable::ur5())?;
    /// assert!(matches!(chain.joint_vector(vec![0.0; 5]), Err(JointError::WrongLength { .. })));
    /// assert!(matches!(chain.joint_vector(vec![f64::NAN; 6]), Err(JointError::NonFinite { .. })));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn joint_vector(&self, values: impl Into<Vec<f64>>) -> Result<JointVector, JointError> {
        let values = values.into();
        if values.len() != self.dof() {
            return Err(JointError::WrongLength {
                expected: self.dof(),
                got: values.len(),
            });
        }
        for (index, (value, joint)) in values.iter().zip(&self.joints).enumerate() {
            if !value.is_finite() {
                return Err(JointError::NonFinite {
                    index,
                    joint: joint.name.clone(),
                    value: *value,
                });
            }
        }
        Ok(JointVector(SmallVec::from_vec(values)))
    }

    /// Checks that every value of `q` is within its joint's limits.
    pub fn check_limits(&self, q: &JointVector) -> Result<(), JointError> {
        for (index, (value, joint)) in q.0.iter().zip(&self.joints).enumerate() {
            if !joint.limits.contains(*value) {
                return Err(JointError::OutOfLimits {
                    index,
                    joint: joint.name.clone(),
                    value: *value,
                    lower: joint.limits.lower,
                    upper: joint.limits.upper,
                });
            }
        }
        Ok(())
    }

    /// Whether every value of `q` is within limits (up to `slack`).
    pub(crate) fn within_limits(&self, q: &[f64], slack: f64) -> bool {
        q.iter()
            .zip(&self.joints)
            .all(|(v, j)| *v >= j.limits.lower - slack && *v <= j.limits.upper + slack)
    }

    /// The configuration in the middle of every joint's range.
    pub fn mid_configuration(&self) -> JointVector {
        JointVector(self.joints.iter().map(|j| j.limits.mid()).collect())
    }

    /// A configuration drawn uniformly within the limits (±π for continuous joints).
    pub fn random_configuration<R: Rng + ?Sized>(&self, rng: &mut R) -> JointVector {
        JointVector(SmallVec::from_vec(self.random_values(rng)))
    }

    pub(crate) fn random_values<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.joints.iter().map(|j| j.limits.sample(rng)).collect()
    }

    /// Forward kinematics: `base_from_tcp` for joint values `q` (TCP offset applied).
    pub fn fk(&self, q: &JointVector) -> Isometry3<f64> {
        self.fk_values(&q.0)
    }

    /// Forward kinematics from raw values; a missing value reads as 0.
    pub(crate) fn fk_values(&self, q: &[f64]) -> Isometry3<f64> {
        let mut base_from_frame = Isometry3::identity();
        for (i, joint) in self.joints.iter().enumerate() {
            let value = q.get(i).copied().unwrap_or(0.0);
            base_from_frame = base_from_frame * joint.parent_from_joint * joint.motion(value);
        }
        base_from_frame * self.last_from_tip * self.tip_from_tcp
    }

    /// The pose of every link on the chain (`base_from_link`, base first), in the order of
    /// [`Chain::link_names`]. The TCP is not a link; see [`Chain::fk`].
    pub fn link_poses(&self, q: &JointVector) -> Vec<Isometry3<f64>> {
        let frames = self.joint_frames(&q.0);
        self.links
            .iter()
            .map(|link| {
                let base_from_joint = link
                    .after_joint
                    .and_then(|k| frames.get(k).copied())
                    .unwrap_or_else(Isometry3::identity);
                base_from_joint * link.joint_from_link
            })
            .collect()
    }

    /// Each joint's moving frame in the base, for values `q`.
    fn joint_frames(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut frames = Vec::with_capacity(self.joints.len());
        let mut base_from_frame = Isometry3::identity();
        for (i, joint) in self.joints.iter().enumerate() {
            let value = q.get(i).copied().unwrap_or(0.0);
            base_from_frame = base_from_frame * joint.parent_from_joint * joint.motion(value);
            frames.push(base_from_frame);
        }
        frames
    }

    /// The geometric Jacobian at the TCP, in the base frame: rows 0–2 are the TCP's linear
    /// velocity, rows 3–5 the angular velocity, one column per joint.
    ///
    /// ```
    /// use graspd_kinematics::{Chain, DhTable};
    /// let chain = Chain::from_dh(&DhTable::ur5e())?;
    /// let q = chain.joint_vector(vec![0.1, -1.0, 1.2, -0.4, 1.5, 0.3])?;
    /// let jacobian = chain.jacobian(&q);
    /// assert_eq!(jacobian.shape(), (6, 6));
    /// // The first joint's axis is the base z axis.
    /// assert!((jacobian[(5, 0)] - 1.0).abs() < 1e-12);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn jacobian(&self, q: &JointVector) -> Matrix6xX<f64> {
        let mut jacobian = Matrix6xX::zeros(self.dof());
        self.fk_jacobian_into(&q.0, &mut jacobian);
        jacobian
    }

    /// Forward kinematics and the Jacobian in one pass; `jacobian` must have DoF columns.
    pub(crate) fn fk_jacobian_into(
        &self,
        q: &[f64],
        jacobian: &mut Matrix6xX<f64>,
    ) -> Isometry3<f64> {
        let mut base_from_frame = Isometry3::identity();
        // Joint axes and origins in the base frame, at most a handful: a small stack buffer
        // keeps this allocation free for chains up to 16 joints.
        let mut axes: [(Vector3<f64>, Vector3<f64>, bool); 16] =
            [(Vector3::zeros(), Vector3::zeros(), false); 16];
        let mut overflow = Vec::new();
        for (i, joint) in self.joints.iter().enumerate() {
            let value = q.get(i).copied().unwrap_or(0.0);
            base_from_frame = base_from_frame * joint.parent_from_joint * joint.motion(value);
            let entry = (
                base_from_frame.rotation * joint.axis.into_inner(),
                base_from_frame.translation.vector,
                joint.kind.is_rotational(),
            );
            match axes.get_mut(i) {
                Some(slot) => *slot = entry,
                None => overflow.push(entry),
            }
        }
        let base_from_tcp = base_from_frame * self.last_from_tip * self.tip_from_tcp;
        let tcp = base_from_tcp.translation.vector;
        let n = self.dof();
        for (i, (axis, origin, rotational)) in
            axes.iter().take(n).chain(overflow.iter()).enumerate()
        {
            if i >= jacobian.ncols() {
                break;
            }
            let mut column = jacobian.column_mut(i);
            if *rotational {
                let linear = axis.cross(&(tcp - origin));
                column.fixed_rows_mut::<3>(0).copy_from(&linear);
                column.fixed_rows_mut::<3>(3).copy_from(axis);
            } else {
                column.fixed_rows_mut::<3>(0).copy_from(axis);
                column.fixed_rows_mut::<3>(3).fill(0.0);
            }
        }
        base_from_tcp
    }

    /// For each joint at `q = 0`: its axis and a point on it, in the base frame.
    fn axes_at_zero(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let zeros = vec![0.0; self.dof()];
        self.joint_frames(&zeros)
            .iter()
            .zip(&self.joints)
            .map(|(frame, joint)| {
                (
                    frame.rotation * joint.axis.into_inner(),
                    frame.translation.vector,
                )
            })
            .collect()
    }
}

/// Checks that every value of `iso` is finite; `field` names it in the error.
fn check_isometry(iso: &Isometry3<f64>, field: &str) -> Result<(), ModelError> {
    let values = iso
        .translation
        .vector
        .iter()
        .chain(iso.rotation.coords.iter());
    for value in values {
        if !value.is_finite() {
            return Err(ModelError::NonFinite {
                field: field.to_owned(),
                value: *value,
            });
        }
    }
    Ok(())
}

/// Position error (m) and orientation error (rad) between two poses.
pub fn pose_error(base_from_a: &Isometry3<f64>, base_from_b: &Isometry3<f64>) -> (f64, f64) {
    let position = (base_from_a.translation.vector - base_from_b.translation.vector).norm();
    let a_from_b = base_from_a.rotation.inverse() * base_from_b.rotation;
    // atan2 keeps full precision for tiny angles, where acos(w) does not.
    let orientation = 2.0 * a_from_b.imag().norm().atan2(a_from_b.w.abs());
    (position, orientation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dh::DhTable;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn builtins() -> Vec<crate::BuiltinRobot> {
        crate::load_builtin_robots(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots")).unwrap()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for robot in builtins() {
            let chain = &robot.chain;
            for _ in 0..20 {
                let q = chain.random_configuration(&mut rng);
                let jacobian = chain.jacobian(&q);
                let pose = chain.fk(&q);
                let h = 1e-6;
                for j in 0..chain.dof() {
                    let mut plus = q.as_slice().to_vec();
                    plus[j] += h;
                    let mut minus = q.as_slice().to_vec();
                    minus[j] -= h;
                    let pose_plus = chain.fk_values(&plus);
                    let pose_minus = chain.fk_values(&minus);
                    let linear =
                        (pose_plus.translation.vector - pose_minus.translation.vector) / (2.0 * h);
                    let angular = (pose_plus.rotation * pose_minus.rotation.inverse())
                        .scaled_axis()
                        / (2.0 * h);
                    for r in 0..3 {
                        assert!(
                            (jacobian[(r, j)] - linear[r]).abs() < 1e-6,
                            "{} linear {r},{j}",
                            robot.name
                        );
                        assert!(
                            (jacobian[(r + 3, j)] - angular[r]).abs() < 1e-6,
                            "{} angular {r},{j}",
                            robot.name
                        );
                    }
                }
                // The Jacobian pass and the plain FK agree.
                let mut jac = Matrix6xX::zeros(chain.dof());
                let pose_from_jacobian_pass = chain.fk_jacobian_into(q.as_slice(), &mut jac);
                assert!(
                    (pose_from_jacobian_pass.translation.vector - pose.translation.vector).norm()
                        < 1e-12
                );
            }
        }
    }

    #[test]
    fn bad_joint_vectors_are_rejected() {
        let chain = Chain::from_dh(&DhTable::ur5e()).unwrap();
        assert_eq!(
            chain.joint_vector(vec![0.0; 7]),
            Err(JointError::WrongLength {
                expected: 6,
                got: 7
            })
        );
        assert!(matches!(
            chain.joint_vector(vec![0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
            Err(JointError::NonFinite { index: 2, .. })
        ));
        assert!(matches!(
            chain.joint_vector(vec![f64::INFINITY; 6]),
            Err(JointError::NonFinite { index: 0, .. })
        ));
        let far = chain
            .joint_vector(vec![0.0, 0.0, 0.0, 7.0, 0.0, 0.0])
            .unwrap();
        assert!(matches!(
            chain.check_limits(&far),
            Err(JointError::OutOfLimits { index: 3, .. })
        ));
        assert!(chain.check_limits(&chain.mid_configuration()).is_ok());
    }

    #[test]
    fn limits_of_any_finite_width_are_sampled_and_halved_within_them() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (lower, upper) in [(-f64::MAX, f64::MAX), (1e300, f64::MAX), (-1.0, 2.0)] {
            let limits = JointLimits { lower, upper };
            assert!(limits.contains(limits.mid()), "{limits:?}");
            for _ in 0..100 {
                let value = limits.sample(&mut rng);
                assert!(
                    value.is_finite() && limits.contains(value),
                    "{limits:?}: {value}"
                );
            }
        }
        assert_eq!(
            JointLimits::UNBOUNDED.sampling_range(),
            (-std::f64::consts::PI, std::f64::consts::PI)
        );
    }

    #[test]
    fn link_poses_end_at_the_tip() {
        for robot in builtins() {
            let chain = &robot.chain;
            let q = chain.mid_configuration();
            let poses = chain.link_poses(&q);
            assert_eq!(poses.len(), chain.link_names().len());
            let names = chain.link_names();
            let tip_index = names.iter().position(|n| *n == chain.tip_link()).unwrap();
            let base_from_tcp = poses[tip_index] * chain.tip_from_tcp();
            assert!(
                (base_from_tcp.translation.vector - chain.fk(&q).translation.vector).norm() < 1e-12
            );
            assert_eq!(names[0], chain.base_link());
        }
    }

    #[test]
    fn modified_and_standard_dh_agree() {
        // The UR5e in Craig's convention: (a_{i-1}, α_{i-1}, d_i) with the standard table's
        // a/α shifted by one row, plus the last a/α as a fixed tip (zero for the UR).
        let standard = DhTable::ur5e();
        let mut modified = standard.clone();
        modified.convention = crate::dh::DhConvention::Modified;
        let mut previous = (0.0, 0.0);
        for row in &mut modified.joints {
            let current = (row.a, row.alpha);
            (row.a, row.alpha) = previous;
            previous = current;
        }
        let a = Chain::from_dh(&standard).unwrap();
        let b = Chain::from_dh(&modified).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let q = a.random_configuration(&mut rng);
            let (dp, dr) = pose_error(&a.fk(&q), &b.fk(&q));
            assert!(dp < 1e-12 && dr < 1e-12);
        }
        assert!(b.is_ur_like());
    }
}
