//! Building a [`Chain`] from a Denavit–Hartenberg table, standard or modified (Craig), and the
//! published DH tables of the Universal Robots UR5 and UR5e.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::chain::{Chain, Joint, JointKind, JointLimits, LinkFrame};
use crate::error::ModelError;

/// Which DH convention a table uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum DhConvention {
    /// `T_i = Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`.
    Standard,
    /// Craig's: `T_i = Rx(α_{i-1}) · Tx(a_{i-1}) · Rz(θ_i) · Tz(d_i)`; row `i` holds `a_{i-1}`,
    /// `α_{i-1}`, `d_i`, `θ_i`.
    Modified,
}

/// Joint type of a DH row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum DhJointKind {
    /// θ is the joint variable.
    #[default]
    Revolute,
    /// d is the joint variable.
    Prismatic,
}

/// One row of a DH table (metres, radians).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct DhRow {
    /// Joint name; `joint{i}` when empty.
    #[serde(default)]
    pub name: String,
    /// Link length a.
    pub a: f64,
    /// Link twist α.
    pub alpha: f64,
    /// Link offset d (for a prismatic joint: its value at q = 0).
    pub d: f64,
    /// θ at q = 0 (for a revolute joint: the joint's zero offset).
    #[serde(default)]
    pub theta_offset: f64,
    /// Revolute or prismatic.
    #[serde(default)]
    pub kind: DhJointKind,
    /// Lower limit.
    pub lower: f64,
    /// Upper limit.
    pub upper: f64,
}

/// A DH table: a convention and one row per joint.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct DhTable {
    /// Standard or modified.
    pub convention: DhConvention,
    /// Rows, base to tip.
    pub joints: Vec<DhRow>,
}

fn ur_table(d1: f64, a2: f64, a3: f64, d4: f64, d5: f64, d6: f64) -> DhTable {
    let rows = [
        (0.0, FRAC_PI_2, d1),
        (a2, 0.0, 0.0),
        (a3, 0.0, 0.0),
        (0.0, FRAC_PI_2, d4),
        (0.0, -FRAC_PI_2, d5),
        (0.0, 0.0, d6),
    ];
    let names = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ];
    DhTable {
        convention: DhConvention::Standard,
        joints: rows
            .iter()
            .zip(names)
            .map(|(&(a, alpha, d), name)| DhRow {
                name: name.to_owned(),
                a,
                alpha,
                d,
                theta_offset: 0.0,
                kind: DhJointKind::Revolute,
                lower: -2.0 * PI,
                upper: 2.0 * PI,
            })
            .collect(),
    }
}

impl DhTable {
    /// Universal Robots' published DH parameters of the UR5e (limits ±2π).
    pub fn ur5e() -> Self {
        ur_table(0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996)
    }

    /// Universal Robots' published DH parameters of the UR5 (CB3, limits ±2π).
    pub fn ur5() -> Self {
        ur_table(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823)
    }

    /// Parses a DH table from TOML (`convention = "standard"` and `[[joints]]` rows).
    pub fn from_toml(text: &str) -> Result<Self, ModelError> {
        toml::from_str(text).map_err(|e| ModelError::BadDh {
            message: e.to_string(),
        })
    }
}

fn rz(theta: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    )
}
fn rx(alpha: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

impl Chain {
    /// Builds a chain from a DH table. Links are named `base`, `link1`, …; the tip is the last
    /// link. Joints rotate (or slide) about their frame's z axis.
    ///
    /// ```
    /// use graspd_kinematics::{Chain, DhTable};
    /// let chain = Chain::from_dh(&DhTable::ur5())?;
    /// assert!(chain.is_ur_like());
    /// assert_eq!(chain.tip_link(), "link6");
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_dh(table: &DhTable) -> Result<Self, ModelError> {
        if table.joints.is_empty() {
            return Err(ModelError::BadDh {
                message: "the table has no rows".to_owned(),
            });
        }
        let mut joints = Vec::with_capacity(table.joints.len());
        let mut links = vec![LinkFrame {
            name: "base".to_owned(),
            after_joint: None,
            joint_from_link: Isometry3::identity(),
        }];
        let mut pending = Isometry3::identity();
        for (i, row) in table.joints.iter().enumerate() {
            for (field, value) in [
                ("a", row.a),
                ("alpha", row.alpha),
                ("d", row.d),
                ("theta_offset", row.theta_offset),
            ] {
                if !value.is_finite() {
                    return Err(ModelError::NonFinite {
                        field: format!("dh.joints[{i}].{field}"),
                        value,
                    });
                }
            }
            let name = if row.name.is_empty() {
                format!("joint{}", i + 1)
            } else {
                row.name.clone()
            };
            let kind = match row.kind {
                DhJointKind::Revolute => JointKind::Revolute,
                DhJointKind::Prismatic => JointKind::Prismatic,
            };
            // The joint variable acts about/along z; whatever follows it in the row commutes
            // with that motion or is carried into the next joint's fixed transform.
            let (before, after) = match table.convention {
                DhConvention::Standard => (
                    Isometry3::identity(),
                    rz(row.theta_offset)
                        * Isometry3::translation(0.0, 0.0, row.d)
                        * Isometry3::translation(row.a, 0.0, 0.0)
                        * rx(row.alpha),
                ),
                DhConvention::Modified => (
                    rx(row.alpha) * Isometry3::translation(row.a, 0.0, 0.0),
                    rz(row.theta_offset) * Isometry3::translation(0.0, 0.0, row.d),
                ),
            };
            joints.push(Joint {
                name,
                kind,
                parent_from_joint: pending * before,
                axis: Vector3::z_axis(),
                limits: JointLimits {
                    lower: row.lower,
                    upper: row.upper,
                },
            });
            pending = after;
            links.push(LinkFrame {
                name: format!("link{}", i + 1),
                after_joint: Some(i),
                joint_from_link: after,
            });
        }
        let tip = format!("link{}", table.joints.len());
        Chain::new("base".to_owned(), tip, joints, links, pending)
    }
}
