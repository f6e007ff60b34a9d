//! Grasp candidates for parallel-jaw grippers: the gripper as data, candidates sampled on a
//! segmented scene (normal-aligned hand frames, frames closing across thin upright faces, and
//! antipodal pairs), the hand checked against the scene cloud and the table, and then (with a
//! depth view) the hand and its approach from the pre-grasp checked to lie in space the camera
//! saw empty, analytic quality (force closure, Ferrari–Canny ε, grasp wrench space volume), a
//! pluggable learned scorer, and SE(3) non-maximum suppression. [`plan`] runs it all on a [`GraspScene`] and answers the
//! grasps with one [`GraspCounts`] of what was sampled, refused and kept.
//!
//! Frames: scene points, normals and grasp poses are in the world frame. The grasp frame has its
//! origin centred between the fingers on their mid-plane, at the contacts' depth; x = approach
//! (palm → object), y = closing axis, z = x × y.
//!
//! The box, plane and depth-view types are [`graspd_geometry`]'s, re-exported here as [`Aabb`],
//! [`Plane`] and [`DepthView`] (the same types perception uses).

pub mod candidate;
pub mod constraints;
pub mod counts;
pub mod features;
pub mod gripper;
pub mod metrics;
pub mod nms;
pub mod planner;
pub mod sampler;
pub mod scene;
pub mod visibility;

pub use candidate::{Candidate, Rejection};
pub use constraints::{ApproachCone, Constraints};
pub use counts::GraspCounts;
pub use features::{FEATURE_LEN, FEATURE_SPEC, FeatureContext};
pub use graspd_geometry::{Aabb, DepthView, Plane, Seen};
pub use gripper::{Gripper, GripperError};
pub use metrics::{FRICTION_GRID, Quality};
pub use nms::NmsParams;
pub use planner::{
    LEARNED_FRONT, PlanError, PlanParams, PlannedGrasp, Planning, Ranking, Scorer, plan,
};
pub use sampler::{RejectedFrame, SamplerParams};
pub use scene::GraspScene;
pub use visibility::VisibilityParams;
