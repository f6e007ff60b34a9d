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
