//! Building a [`Chain`] from URDF text: the path from a base link to a tip link, fixed joints
//! folded into the next transform, and the structural errors (missing link, no path, loops,
//! several parents, mimic joints on the path).

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::chain::{Chain, Joint, JointKind, JointLimits, LinkFrame};
use crate::error::ModelError;

/// URDF files from other tools often use extension elements or attributes with a namespace
/// prefix they never declare (`<drake:joint_type>`, `gazebo:reference=…`); URDF readers that
/// ignore namespaces accept them, an XML parser does not. This declares each such prefix on
/// the `<robot>` element so the document parses; the extensions themselves are ignored.
fn declare_unbound_prefixes(urdf_text: &str) -> std::borrow::Cow<'_, str> {
    let is_name = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    let mut used: Vec<&str> = Vec::new();
    let mut declared: Vec<&str> = Vec::new();
    let bytes = urdf_text.as_bytes();
    for (colon, _) in urdf_text.match_indices(':') {
        let start = urdf_text[..colon]
            .char_indices()
            .rev()
            .take_while(|&(_, c)| is_name(c))
            .last()
            .map_or(colon, |(i, _)| i);
        let prefix = &urdf_text[start..colon];
        let before = start.checked_sub(1).and_then(|i| bytes.get(i)).copied();
        let after_is_name = urdf_text[colon + 1..].chars().next().is_some_and(is_name);
        if prefix.is_empty()
            || !after_is_name
            || !matches!(before, Some(b'<' | b'/' | b' ' | b'\t' | b'\n' | b'\r'))
        {
            continue;
        }
        if prefix == "xmlns" {
            let name_end = urdf_text[colon + 1..]
                .find(|c: char| !is_name(c))
                .map_or(urdf_text.len(), |i| colon + 1 + i);
            declared.push(&urdf_text[colon + 1..name_end]);
        } else if prefix != "xml" && !used.contains(&prefix) {
            used.push(prefix);
        }
    }
    let missing: Vec<&str> = used.into_iter().filter(|p| !declared.contains(p)).collect();
    let Some(robot_tag) = urdf_text.find("<robot").map(|i| i + "<robot".len()) else {
        return std::borrow::Cow::Borrowed(urdf_text);
    };
    if missing.is_empty() {
        return std::borrow::Cow::Borrowed(urdf_text);
    }
    let declarations: String = missing
        .iter()
        .map(|p| format!(" xmlns:{p}=\"urn:graspd:undeclared:{p}\""))
        .collect();
    std::borrow::Cow::Owned(format!(
        "{}{declarations}{}",
        &urdf_text[..robot_tag],
        &urdf_text[robot_tag..]
    ))
}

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
        let robot =
            urdf_rs::read_from_string(&declare_unbound_prefixes(urdf_text)).map_err(|e| {
                ModelError::UrdfParse {
                    message: e.to_string(),
                }
            })?;
        Self::from_urdf_robot(&robot, base_link, tip_link)
    }

    /// Builds the chain from an already parsed [`urdf_rs::Robot`].
    pub fn from_urdf_robot(
        robot: &urdf_rs::Robot,
        base_link: &str,
        tip_link: &str,
    ) -> Result<Self, ModelError> {
        check_links_exist(robot, base_link, tip_link)?;
        let parents = parent_joints(robot);
        check_no_loops(robot, &parents)?;
        let path = path_to_tip(&parents, base_link, tip_link)?;
        let folded = fold_path(&path, base_link)?;
        Chain::new(
            base_link.to_owned(),
            tip_link.to_owned(),
            folded.joints,
            folded.links,
            folded.last_from_tip,
        )
    }
}

/// Per link, the joints that have it as their child (one in a valid tree, none at a root).
type ParentJoints<'r> = HashMap<&'r str, Vec<&'r urdf_rs::Joint>>;

/// Checks that the base and tip links exist in the model.
fn check_links_exist(
    robot: &urdf_rs::Robot,
    base_link: &str,
    tip_link: &str,
) -> Result<(), ModelError> {
    let link_names: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    for (field, link) in [("base_link", base_link), ("tip_link", tip_link)] {
        if !link_names.contains(link) {
            return Err(ModelError::MissingLink {
                field,
                link: link.to_owned(),
            });
        }
    }
    Ok(())
}

/// The joints above each link, in the model's order.
fn parent_joints(robot: &urdf_rs::Robot) -> ParentJoints<'_> {
    let mut parents: ParentJoints<'_> = HashMap::new();
    for joint in &robot.joints {
        parents
            .entry(joint.child.link.as_str())
            .or_default()
            .push(joint);
    }
    parents
}

/// A URDF is a tree: following parents from any link must end at a root. (The walk from the tip
/// in [`path_to_tip`] stops at the base, so a cycle above the base would go unseen there.)
fn check_no_loops(robot: &urdf_rs::Robot, parents: &ParentJoints<'_>) -> Result<(), ModelError> {
    for start in &robot.links {
        let mut link = start.name.as_str();
        for _ in 0..=robot.links.len() {
            match parents.get(link).and_then(|joints| joints.first()) {
                Some(joint) => link = joint.parent.link.as_str(),
                None => break,
            }
        }
        if parents.contains_key(link) {
            return Err(ModelError::Loop {
                link: start.name.clone(),
            });
        }
    }
    Ok(())
}

/// The joints from the base link down to the tip link, walking up from the tip.
fn path_to_tip<'r>(
    parents: &ParentJoints<'r>,
    base_link: &str,
    tip_link: &str,
) -> Result<Vec<&'r urdf_rs::Joint>, ModelError> {
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut visited: HashSet<&str> = HashSet::new();
    let mut link = tip_link;
    while link != base_link {
        if !visited.insert(link) {
            return Err(ModelError::Loop {
                link: link.to_owned(),
            });
        }
        let joint = match parents.get(link).map(Vec::as_slice) {
            None | Some([]) => {
                return Err(ModelError::NoPath {
                    base: base_link.to_owned(),
                    tip: tip_link.to_owned(),
                });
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
    Ok(path)
}

/// A base-to-tip path of URDF joints as the chain sees it.
struct FoldedPath {
    /// The movable joints, fixed joints before each folded into its transform.
    joints: Vec<Joint>,
    /// Every link on the path, base first.
    links: Vec<LinkFrame>,
    /// The fixed transform from the last movable joint's frame to the tip.
    last_from_tip: Isometry3<f64>,
}

/// Folds `path` (base to tip) into movable joints and link frames: fixed joints fold into the
/// next movable joint's transform, or after the last one into the tip's.
fn fold_path(path: &[&urdf_rs::Joint], base_link: &str) -> Result<FoldedPath, ModelError> {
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
        match movable_kind(joint)? {
            None => {
                pending *= origin;
                links.push(LinkFrame {
                    name: joint.child.link.clone(),
                    after_joint: joints.len().checked_sub(1),
                    joint_from_link: pending,
                });
            }
            Some(kind) => {
                joints.push(movable_joint(joint, kind, pending * origin)?);
                pending = Isometry3::identity();
                links.push(LinkFrame {
                    name: joint.child.link.clone(),
                    after_joint: joints.len().checked_sub(1),
                    joint_from_link: Isometry3::identity(),
                });
            }
        }
    }
    Ok(FoldedPath {
        joints,
        links,
        last_from_tip: pending,
    })
}

/// How a URDF joint moves; `None` for a fixed joint, an error for floating and planar joints.
fn movable_kind(joint: &urdf_rs::Joint) -> Result<Option<JointKind>, ModelError> {
    match joint.joint_type {
        urdf_rs::JointType::Revolute => Ok(Some(JointKind::Revolute)),
        urdf_rs::JointType::Continuous => Ok(Some(JointKind::Continuous)),
        urdf_rs::JointType::Prismatic => Ok(Some(JointKind::Prismatic)),
        urdf_rs::JointType::Fixed => Ok(None),
        ref other => Err(ModelError::UnsupportedJoint {
            joint: joint.name.clone(),
            kind: format!("{other:?}").to_lowercase(),
        }),
    }
}

/// The chain joint for a movable URDF joint of `kind`, at `parent_from_joint` from the previous
/// movable joint's frame; mimic joints and unusable axes are errors.
fn movable_joint(
    joint: &urdf_rs::Joint,
    kind: JointKind,
    parent_from_joint: Isometry3<f64>,
) -> Result<Joint, ModelError> {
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
        return Err(ModelError::BadAxis {
            joint: joint.name.clone(),
            axis: [x, y, z],
        });
    };
    let limits = match kind {
        JointKind::Continuous => JointLimits::UNBOUNDED,
        _ => JointLimits {
            lower: joint.limit.lower,
            upper: joint.limit.upper,
        },
    };
    Ok(Joint {
        name: joint.name.clone(),
        kind,
        parent_from_joint,
        axis,
        limits,
    })
}

/// A URDF origin (xyz, roll-pitch-yaw) as an isometry; non-finite values are errors.
fn pose_to_isometry(pose: &urdf_rs::Pose, joint: &str) -> Result<Isometry3<f64>, ModelError> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    for value in [x, y, z, roll, pitch, yaw] {
        if !value.is_finite() {
            return Err(ModelError::NonFinite {
                field: format!("joint `{joint}` origin"),
                value,
            });
        }
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    ))
}

#[cfg(test)]
mod tests {
    #[test]
    fn undeclared_extension_prefixes_are_tolerated() {
        let urdf = r#"<?xml version="1.0"?>
<robot name="r">
  <link name="a"/><link name="b"/>
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
    <drake:rotor_inertia value="0.1"/>
  </joint>
  <gazebo gz:reference="b"><!-- note: ignored --></gazebo>
</robot>"#;
        let chain = super::Chain::from_urdf(urdf, "a", "b").unwrap();
        assert_eq!(chain.dof(), 1);
        let fixed = super::declare_unbound_prefixes(urdf);
        assert!(
            fixed.contains("xmlns:drake=") && fixed.contains("xmlns:gz="),
            "{fixed}"
        );
        assert!(!fixed.contains("xmlns:note"), "{fixed}");
        // Declared prefixes and plain documents are left as they are.
        let declared = urdf.replace(
            "<robot name=\"r\">",
            "<robot name=\"r\" xmlns:drake=\"d\" xmlns:gz=\"g\">",
        );
        assert!(matches!(
            super::declare_unbound_prefixes(&declared),
            std::borrow::Cow::Borrowed(_)
        ));
    }

    use super::*;

    fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
        format!(
            r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>"#
        )
    }

    fn robot(links: &[&str], joints: &[String]) -> String {
        let links: String = links
            .iter()
            .map(|l| format!(r#"<link name="{l}"/>"#))
            .collect();
        format!(r#"<robot name="t">{links}{}</robot>"#, joints.concat())
    }

    #[test]
    fn missing_link() {
        let text = robot(&["a", "b"], &[joint("j", "revolute", "a", "b", "")]);
        let err = Chain::from_urdf(&text, "a", "nope").unwrap_err();
        assert!(
            matches!(
                err,
                ModelError::MissingLink {
                    field: "tip_link",
                    ..
                }
            ),
            "{err}"
        );
        let err = Chain::from_urdf(&text, "zz", "b").unwrap_err();
        assert!(
            matches!(
                err,
                ModelError::MissingLink {
                    field: "base_link",
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn no_path_between_siblings() {
        let text = robot(
            &["a", "b", "c"],
            &[
                joint("j1", "revolute", "a", "b", ""),
                joint("j2", "revolute", "a", "c", ""),
            ],
        );
        assert!(matches!(
            Chain::from_urdf(&text, "b", "c"),
            Err(ModelError::NoPath { .. })
        ));
    }

    #[test]
    fn loop_is_detected() {
        let text = robot(
            &["a", "b", "c", "d"],
            &[
                joint("j1", "revolute", "b", "c", ""),
                joint("j2", "revolute", "c", "b", ""),
                joint("j3", "revolute", "a", "d", ""),
            ],
        );
        assert!(matches!(
            Chain::from_urdf(&text, "a", "c"),
            Err(ModelError::Loop { .. })
        ));
    }

    #[test]
    fn several_parents() {
        let text = robot(
            &["a", "b", "c"],
            &[
                joint("j1", "revolute", "a", "c", ""),
                joint("j2", "revolute", "b", "c", ""),
            ],
        );
        let err = Chain::from_urdf(&text, "a", "c").unwrap_err();
        assert!(
            matches!(&err, ModelError::MultipleParents { link, .. } if link == "c"),
            "{err}"
        );
    }

    #[test]
    fn mimic_on_path_is_rejected() {
        let text = robot(
            &["a", "b", "c"],
            &[
                joint("j1", "revolute", "a", "b", ""),
                joint("j2", "revolute", "b", "c", r#"<mimic joint="j1"/>"#),
            ],
        );
        let err = Chain::from_urdf(&text, "a", "c").unwrap_err();
        assert!(
            matches!(&err, ModelError::MimicJoint { joint, mimics } if joint == "j2" && mimics == "j1"),
            "{err}"
        );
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
        assert!(matches!(
            Chain::from_urdf(&text, "a", "b"),
            Err(ModelError::UnsupportedJoint { .. })
        ));
        assert!(matches!(
            Chain::from_urdf("<robot", "a", "b"),
            Err(ModelError::UrdfParse { .. })
        ));
        let text = robot(&["a", "b"], &[joint("j", "fixed", "a", "b", "")]);
        assert!(matches!(
            Chain::from_urdf(&text, "a", "b"),
            Err(ModelError::NoJoints { .. })
        ));
    }
}
