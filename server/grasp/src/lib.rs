//! Grasp candidates for parallel-jaw grippers: the gripper as data, candidates sampled on a
//! segmented scene (antipodal pairs and normal-aligned hand frames), the hand checked against
//! the scene cloud and the table, analytic quality (force closure, Ferrari–Canny ε, grasp
//! wrench space volume), a pluggable learned scorer, and SE(3) non-maximum suppression.
//!
//! Frames: scene points, normals and grasp poses are in the world frame. The grasp frame has its
//! origin centred between the fingers on their mid-plane, at the contacts' depth; x = approach
//! (palm → object), y = closing axis, z = x × y.

pub mod candidate;
pub mod gripper;
pub mod metrics;
pub mod nms;
pub mod planner;
pub mod sampler;
pub mod scene;

pub use candidate::{Candidate, Rejection};
pub use gripper::{Gripper, GripperError};
pub use metrics::{FRICTION_GRID, Quality};
pub use nms::NmsParams;
pub use planner::{
    GraspCounts, PlanError, PlanParams, PlannedGrasp, Planning, Ranking, Scorer, plan,
};
pub use sampler::{Constraints, RejectedFrame, SamplerParams};
pub use scene::{GraspScene, Plane};
