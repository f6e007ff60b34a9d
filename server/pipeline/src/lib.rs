//! One PlanGrasps call in domain terms, between the gRPC layer and the domain crates.
//!
//! The flow of [`Pipeline::plan`]: the request's settings get their defaults and are checked
//! against their bounds ([`settings`]), the frame is decoded into a checked camera-frame cloud
//! ([`frame`]), perception finds the table and the objects (`graspd-perception`), the planner
//! samples, checks and ranks hand frames (`graspd-grasp`, with a learned
//! [`Scorer`](graspd_grasp::Scorer) picked by name from the [`Scorers`]), every grasp gets the motion a cell executes — pre-grasp,
//! grasp and lift poses and the opening to command ([`motion`]) — and, when the request names a
//! robot, only grasps the arm can reach along that motion are kept ([`reach`],
//! `graspd-kinematics`). An
//! [`Observer`] (inspection) sees each call and never changes it.
//!
//! This crate knows nothing of gRPC, libtorch or rerun: the rpc layer turns protobuf into a
//! [`PlanRequest`] and maps [`PlanningError`] to statuses; the learned scorer and the recorder
//! come in through traits.

pub mod error;
pub mod frame;
pub mod motion;
pub mod observer;
pub mod plan;
pub mod reach;
pub mod robots;
pub mod scorers;
pub mod settings;
pub mod store;

pub use error::PlanningError;
pub use frame::{Frame, TargetSpec};
pub use motion::{GraspMotion, MotionPoses};
pub use observer::{Observer, PlanRecord, Unobserved};
pub use plan::{GraspOut, Pipeline, PlanOut, PlanRequest, grasp_from_tcp};
pub use reach::{Reach, ReachOut};
pub use robots::{RegistryError, Robot, RobotError, RobotRegistry};
pub use scorers::Scorers;
pub use settings::{
    ApproachSetting, CustomGripper, GraspSettings, GripperChoice, MotionSettings,
    PerceptionSettings, RankingChoice, ReachSettings,
};
pub use store::{RobotSource, RobotStore, StoreError};
