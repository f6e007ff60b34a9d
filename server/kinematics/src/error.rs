//! Typed errors of the kinematics crate: building a model, checking joint inputs, loading the
//! built-in robots. Inverse-kinematics failures live in [`crate::ik::IkError`].

use std::path::PathBuf;

/// A robot model could not be built from its description (URDF, DH table, manifest).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF text is not valid URDF/XML.
    #[error("urdf: cannot parse: {message}")]
    UrdfParse {
        /// The parser's message.
        message: String,
    },
    /// A link named by the request does not exist in the model.
    #[error("{field}: no link named `{link}` in the model")]
    MissingLink {
        /// Which argument named it (`base_link` or `tip_link`).
        field: &'static str,
        /// The link name that was asked for.
        link: String,
    },
    /// The tip is not a descendant of the base.
    #[error("no kinematic path from base link `{base}` to tip link `{tip}`")]
    NoPath {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// A link is the child of more than one joint (the model is not a tree).
    #[error("link `{link}` has several parent joints ({joints:?}); a serial chain needs a tree")]
    MultipleParents {
        /// The link.
        link: String,
        /// Joints naming it as their child.
        joints: Vec<String>,
    },
    /// Following parents from the tip came back to a link already visited.
    #[error("kinematic loop through link `{link}`")]
    Loop {
        /// A link on the loop.
        link: String,
    },
    /// A mimic joint lies on the path; its coupling is not modelled by a serial chain.
    #[error(
        "joint `{joint}` on the chain mimics `{mimics}`; mimic joints are not supported on the path"
    )]
    MimicJoint {
        /// The mimic joint.
        joint: String,
        /// The joint it follows.
        mimics: String,
    },
    /// A joint kind a serial chain cannot represent (floating, planar, spherical).
    #[error(
        "joint `{joint}` has unsupported type `{kind}` (only revolute, continuous, prismatic and fixed)"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// Joint limits are not finite or lower > upper.
    #[error("joint `{joint}`: invalid limits [{lower}, {upper}]")]
    BadLimits {
        /// The joint.
        joint: String,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A joint axis is zero or not finite.
    #[error("joint `{joint}`: axis {axis:?} is not a finite non-zero vector")]
    BadAxis {
        /// The joint.
        joint: String,
        /// The axis as given.
        axis: [f64; 3],
    },
    /// A number of the description is not finite (NaN or infinite).
    #[error("{field}: value {value} is not finite")]
    NonFinite {
        /// Where it was found.
        field: String,
        /// The value.
        value: f64,
    },
    /// The chain between base and tip has no movable joint.
    #[error("chain from `{base}` to `{tip}` has no movable joint")]
    NoJoints {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// A DH table is malformed (columns of different lengths, empty).
    #[error("dh: {message}")]
    BadDh {
        /// What is wrong.
        message: String,
    },
    /// A file of the robots directory could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The robots manifest or a DH file is not valid.
    #[error("{path}: {message}")]
    Manifest {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A model of the manifest failed to build.
    #[error("robot `{robot}`: {source}")]
    Robot {
        /// The robot's name in the manifest.
        robot: String,
        /// Why it failed.
        source: Box<ModelError>,
    },
}

/// A joint vector handed in from outside is not usable for this chain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum JointError {
    /// The number of values is not the chain's degrees of freedom.
    #[error("joint vector has {got} values, the chain has {expected} joints")]
    WrongLength {
        /// The chain's DoF.
        expected: usize,
        /// The number of values given.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("joint {index} (`{joint}`): value {value} is not finite")]
    NonFinite {
        /// Index of the joint.
        index: usize,
        /// Its name.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A value is outside the joint's limits.
    #[error("joint {index} (`{joint}`): value {value} is outside its limits [{lower}, {upper}]")]
    OutOfLimits {
        /// Index of the joint.
        index: usize,
        /// Its name.
        joint: String,
        /// The value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}
