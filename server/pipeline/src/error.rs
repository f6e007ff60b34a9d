//! Why a PlanGrasps call failed, in domain terms. Every variant says whose fault it is: a
//! request field out of bounds or an unusable frame (the caller's, the field named), a robot not
//! known, a ranking nobody can serve, or a broken invariant (ours).

use crate::robots::RobotError;

/// Planning failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanningError {
    /// A request setting is out of its bounds.
    #[error("{field}: {problem}")]
    Setting {
        /// The request path of the field, e.g. `grasp.friction`.
        field: &'static str,
        /// What is wrong with its value.
        problem: String,
    },
    /// The frame or a perception parameter is unusable (the message names the field).
    #[error(transparent)]
    Perception(#[from] graspd_perception::PerceptionError),
    /// The planner refused: a gripper it cannot use, or a scorer that failed.
    #[error(transparent)]
    Plan(#[from] graspd_grasp::PlanError),
    /// The reachability robot is not known.
    #[error("reachability.robot: {0}")]
    Robot(#[from] RobotError),
    /// Learned ranking was asked for and no grasp-quality model is loaded.
    #[error("ranking: LEARNED needs a grasp-quality model and none is loaded (see ListModels)")]
    NoModel,
    /// The request names a grasp-quality model that is not loaded.
    #[error("grasp_model: no grasp-quality model `{name}` is loaded; loaded: [{}]", loaded.join(", "))]
    UnknownModel {
        /// The name asked for.
        name: String,
        /// The loaded grasp-quality models.
        loaded: Vec<String>,
    },
    /// The call was cancelled (its client went away or its deadline passed) mid-way.
    #[error("cancelled: the call's client went away or its deadline passed")]
    Cancelled,
    /// The perceived scene did not make a grasp scene (a broken invariant, not bad input).
    #[error(transparent)]
    Scene(#[from] graspd_grasp::scene::SceneError),
}

impl PlanningError {
    /// A setting refused: `field` is its request path, `problem` what is wrong.
    pub(crate) fn setting(field: &'static str, problem: impl std::fmt::Display) -> Self {
        Self::Setting {
            field,
            problem: problem.to_string(),
        }
    }
}
