//! Building a [`Chain`] from URDF text: the path from a base link to a tip link, fixed joints
//! folded into the next transform, and the structural errors (missing link, no path, loops,
//! several parents, mimic joints on the path).

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::chain::{Chain, Joint, JointKind, JointLimits, LinkFrame};
use crate::error::ModelError;

impl Chain {
    /// Builds the serial chain from `base_link` to `tip_link` of a URDF model.
    ///
    /// ```
    /// use graspd_kinematics::Chain;
    /// let urdf = r#"<robot name="two">
    ///   <link name="base"/><link name="l1"/><link name="tool"/>
    ///   <joint name="j1" type="revolute">
    ///     <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    ///     <limit lower="-3" upper="3" effort="1" velocity="1"/>
    ///   </joint>
    ///   <joint name="flange" type="fixed">
    ///     <parent link="l1"/><child link="tool"/><origin xyz="0.5 0 0"/>
    ///   </joint>
    /// </robot>"#;
    /// let chain = Chain::from_urdf(urdf, "base", "tool")?;
    /// assert_eq!(chain.joint_names(), ["j1"]);
    /// let q = chain.joint_vector(vec![std::f64::consts::FRAC_PI_2])?;
    /// assert!((chain.fk(&q).translation.y - 0.5).abs() < 1e-12);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_urdf(urdf_text: &str, base_link: &str, tip_link: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(urdf_text)
            .map_err(|e| ModelError::UrdfParse { message: e.to_string() })?;
        Self::from_urdf_robot(&robot, base_link, tip_link)
    }

    /// Builds the chain from an already parsed [`urdf_rs::Robot`].
    pub fn from_urdf_robot(
        robot: &urdf_rs::Robot,
        base_link: &str,
        tip_link: &str,
    ) -> Result<Self, ModelError> {
        let link_names: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        for (field, link) in [("base_link", base_link), ("tip_link", tip_link)] {
            if !link_names.contains(link) {
                return Err(ModelError::MissingLink { field, link: link.to_owned() });
            }
        }
        let mut parent_joint: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for joint in &robot.joints {
            parent_joint.entry(joint.child.link.as_str()).or_default().push(joint);
        }
        // Walk up from the tip to the base.
        let mut path: Vec<&urdf_rs::Joint> = Vec::new();
        let mut visited: HashSet<&str> = HashSet::new();
        let mut link = tip_link;
        while link != base_link {
            if !visited.insert(link) {
                return Err(ModelError::Loop { link: link.to_owned() });
            }
            let joint = match parent_joint.get(link).map(Vec::as_slice) {
                None | Some([]) => {
                    return Err(ModelError::NoPath { base: base_link.to_owned(), tip: tip_link.to_owned() });
                }
                Some([joint]) => *joint,
                Some(several) => {
                    return Err(ModelError::MultipleParents {
                        link: link.to_owned(),
                        joints: several.iter().map(|j| j.name.clone()).collect(),
                    });
                }
            };
            path.push(joint);
            link = joint.parent.link.as_str();
        }
        path.reverse();

        let mut joints = Vec::new();
        let mut links = vec![LinkFrame {
            name: base_link.to_owned(),
            after_joint: None,
            joint_from_link: Isometry3::identity(),
        }];
        // Fixed transform accumulated since the last movable joint's moving frame.
        let mut pending = Isometry3::identity();
        for joint in path {
            let origin = pose_to_isometry(&joint.origin, &joint.name)?;
            let kind = match joint.joint_type {
                urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
                urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
                urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                urdf_rs::JointType::Fixed => None,
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            match kind {
                None => {
                    pending *= origin;
                    links.push(LinkFrame {
                        name: joint.child.link.clone(),
                        after_joint: joints.len().checked_sub(1),
                        joint_from_link: pending,
                    });
                }
                Some(kind) => {
                    if let Some(mimic) = &joint.mimic {
                        return Err(ModelError::MimicJoint {
                            joint: joint.name.clone(),
                            mimics: mimic.joint.clone(),
                        });
                    }
                    let [x, y, z] = joint.axis.xyz.0;
                    let axis = Vector3::new(x, y, z);
                    let axis = if axis.iter().all(|v| v.is_finite()) && axis.norm() > 1e-12 {
                        Unit::new_normalize(axis)
                    } else {
                        return Err(ModelError::BadAxis { joint: joint.name.clone(), axis: [x, y, z] });
                    };
                    let limits = match kind {
                        JointKind::Continuous => JointLimits::UNBOUNDED,
                        _ => JointLimits { lower: joint.limit.lower, upper: joint.limit.upper },
                    };
                    joints.push(Joint {
                        name: joint.name.clone(),
                        kind,
                        parent_from_joint: pending * origin,
                        axis,
                        limits,
                    });
                    pending = Isometry3::identity();
                    links.push(LinkFrame {
                        name: joint.child.link.clone(),
                        after_joint: joints.len().checked_sub(1),
                        joint_from_link: Isometry3::identity(),
                    });
                }
            }
        }
        Chain::new(base_link.to_owned(), tip_link.to_owned(), joints, links, pending)
    }
}

fn pose_to_isometry(pose: &urdf_rs::Pose, joint: &str) -> Result<Isometry3<f64>, ModelError> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    for value in [x, y, z, roll, pitch, yaw] {
        if !value.is_finite() {
            return Err(ModelError::NonFinite { field: format!("joint `{joint}` origin"), value });
        }
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
        format!(
            r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>"#
        )
    }

    fn robot(links: &[&str], joints: &[String]) -> String {
        let links: String = links.iter().map(|l| format!(r#"<link name="{l}"/>"#)).collect();
        format!(r#"<robot name="t">{links}{}</robot>"#, joints.concat())
    }

    #[test]
    fn missing_link() {
        let text = robot(&["a", "b"], &[joint("j", "revolute", "a", "b", "")]);
        let err = Chain::from_urdf(&text, "a", "nope").unwrap_err();
        assert!(matches!(err, ModelError::MissingLink { field: "tip_link", .. }), "{err}");
        let err = Chain::from_urdf(&text, "zz", "b").unwrap_err();
        assert!(matches!(err, ModelError::MissingLink { field: "base_link", .. }), "{err}");
    }

    #[test]
    fn no_path_between_siblings() {
        let text = robot(&["a", "b", "c"], &[joint("j1", "revolute", "a", "b", ""), joint("j2", "revolute", "a", "c", "")]);
        assert!(matches!(Chain::from_urdf(&text, "b", "c"), Err(ModelError::NoPath { .. })));
    }

    #[test]
    fn loop_is_detected() {
        let text = robot(
            &["a", "b", "c", "d"],
            &[joint("j1", "revolute", "b", "c", ""), joint("j2", "revolute", "c", "b", ""), joint("j3", "revolute", "a", "d", "")],
        );
        assert!(matches!(Chain::from_urdf(&text, "a", "c"), Err(ModelError::Loop { .. })));
    }

    #[test]
    fn several_parents() {
        let text = robot(&["a", "b", "c"], &[joint("j1", "revolute", "a", "c", ""), joint("j2", "revolute", "b", "c", "")]);
        let err = Chain::from_urdf(&text, "a", "c").unwrap_err();
        assert!(matches!(&err, ModelError::MultipleParents { link, .. } if link == "c"), "{err}");
    }

    #[test]
    fn mimic_on_path_is_rejected() {
        let text = robot(
            &["a", "b", "c"],
            &[joint("j1", "revolute", "a", "b", ""), joint("j2", "revolute", "b", "c", r#"<mimic joint="j1"/>"#)],
        );
        let err = Chain::from_urdf(&text, "a", "c").unwrap_err();
        assert!(matches!(&err, ModelError::MimicJoint { joint, mimics } if joint == "j2" && mimics == "j1"), "{err}");
        // Off the path, a mimic joint is fine.
        assert!(Chain::from_urdf(&text, "a", "b").is_ok());
    }

    #[test]
    fn fixed_joints_fold_and_kinds_map() {
        let text = robot(
            &["a", "b", "c", "d"],
            &[
                joint("f", "fixed", "a", "b", ""),
                joint("p", "prismatic", "b", "c", ""),
                joint("r", "continuous", "c", "d", ""),
            ],
        );
        let chain = Chain::from_urdf(&text, "a", "d").unwrap();
        assert_eq!(chain.joint_names(), ["p", "r"]);
        assert_eq!(chain.joints()[0].kind, JointKind::Prismatic);
        assert_eq!(chain.joints()[1].limits, JointLimits::UNBOUNDED);
        let q = chain.joint_vector(vec![0.25, 1.0]).unwrap();
        // 0.1 (fixed) + 0.1 + 0.25 (prismatic) + 0.1 (continuous joint origin).
        assert!((chain.fk(&q).translation.z - 0.55).abs() < 1e-12);
        assert_eq!(chain.link_names(), ["a", "b", "c", "d"]);
    }

    #[test]
    fn unsupported_and_garbage() {
        let text = robot(&["a", "b"], &[joint("j", "floating", "a", "b", "")]);
        assert!(matches!(Chain::from_urdf(&text, "a", "b"), Err(ModelError::UnsupportedJoint { .. })));
        assert!(matches!(Chain::from_urdf("<robot", "a", "b"), Err(ModelError::UrdfParse { .. })));
        let text = robot(&["a", "b"], &[joint("j", "fixed", "a", "b", "")]);
        assert!(matches!(Chain::from_urdf(&text, "a", "b"), Err(ModelError::NoJoints { .. })));
    }
}
