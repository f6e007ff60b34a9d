//! The one place errors become gRPC statuses, with the small set of codes graspd documents:
//! INVALID_ARGUMENT (bad input, the field named), NOT_FOUND (unknown robot or model),
//! ALREADY_EXISTS (a robot name taken), FAILED_PRECONDITION (a request the chosen robot or model
//! cannot serve), RESOURCE_EXHAUSTED (overload), INTERNAL (a bug or a libtorch failure).
//!
//! Handlers return [`ApiError`]: every domain error converts into it with `?` (a `From` impl
//! each, here), and it becomes the call's `Status`. (The domain errors and `Status` are both
//! foreign to this crate, so the conversion goes through this local type.)

use graspd_grasp::PlanError;
use graspd_kinematics::{IkError, ModelError};
use graspd_perception::PerceptionError;
use graspd_pipeline::{PlanningError, RegistryError, RobotError};
use tonic::Status;

use crate::learned::LearnedError;

/// Bad input: `field` is the request path of the offending field, `problem` what is wrong.
pub fn invalid(field: impl std::fmt::Display, problem: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {problem}"))
}

/// A failed call on its way to the wire.
#[derive(Debug)]
pub struct ApiError(Status);

impl From<ApiError> for Status {
    fn from(err: ApiError) -> Self {
        err.0
    }
}

/// Refusals made while parsing the wire (see [`invalid`]).
impl From<Status> for ApiError {
    fn from(status: Status) -> Self {
        Self(status)
    }
}

impl From<PerceptionError> for ApiError {
    fn from(err: PerceptionError) -> Self {
        match err {
            PerceptionError::Cancelled => Self(Status::cancelled(err.to_string())),
            // Every other perception error names its request field already.
            err => Self(Status::invalid_argument(err.to_string())),
        }
    }
}

impl From<PlanError> for ApiError {
    fn from(err: PlanError) -> Self {
        match err {
            PlanError::Gripper(err) => Self(Status::invalid_argument(err.to_string())),
            PlanError::NoScorer => Self(Status::failed_precondition(err.to_string())),
            PlanError::Cancelled => Self(Status::cancelled(err.to_string())),
            err => internal(&err),
        }
    }
}

impl From<RobotError> for ApiError {
    fn from(err: RobotError) -> Self {
        match err {
            RobotError::Missing => Self(invalid("robot", err)),
            err => Self(Status::not_found(err.to_string())),
        }
    }
}

impl From<PlanningError> for ApiError {
    fn from(err: PlanningError) -> Self {
        match err {
            PlanningError::Setting { .. } => Self(Status::invalid_argument(err.to_string())),
            PlanningError::Perception(err) => err.into(),
            PlanningError::Plan(err) => err.into(),
            PlanningError::Robot(RobotError::Missing) => {
                Self(Status::invalid_argument(err.to_string()))
            }
            PlanningError::Robot(_) => Self(Status::not_found(err.to_string())),
            PlanningError::NoModel => Self(Status::failed_precondition(err.to_string())),
            PlanningError::UnknownModel { .. } => Self(Status::not_found(err.to_string())),
            PlanningError::Cancelled => Self(Status::cancelled(err.to_string())),
            err => internal(&err),
        }
    }
}

impl From<RegistryError> for ApiError {
    fn from(err: RegistryError) -> Self {
        Self(match err {
            RegistryError::Exists(_) => Status::already_exists(format!("name: {err}")),
            RegistryError::Builtin(_) => Status::failed_precondition(format!("name: {err}")),
            // The shared store failing is the server's trouble, and may pass.
            RegistryError::Store(_) => Status::unavailable(err.to_string()),
            RegistryError::Abandoned => Status::cancelled(err.to_string()),
            err => invalid("name", err),
        })
    }
}

impl From<ModelError> for ApiError {
    fn from(err: ModelError) -> Self {
        Self(match err {
            // These name their field already (`urdf: …`, `tip_link: …`).
            ModelError::UrdfParse { .. } | ModelError::MissingLink { .. } => {
                Status::invalid_argument(err.to_string())
            }
            other => invalid("urdf", other),
        })
    }
}

impl From<IkError> for ApiError {
    fn from(err: IkError) -> Self {
        match err {
            // These name their field already (`seed: …`, `target: …`).
            IkError::InvalidSeed(_) | IkError::InvalidTarget => {
                Self(Status::invalid_argument(err.to_string()))
            }
            IkError::NotAnalytic { .. } | IkError::Unreachable(_) => {
                Self(Status::failed_precondition(format!("mode: {err}")))
            }
            err => internal(&err),
        }
    }
}

impl From<LearnedError> for ApiError {
    fn from(err: LearnedError) -> Self {
        match err {
            LearnedError::Shape { .. } | LearnedError::Invalid { .. } => {
                Self(Status::invalid_argument(err.to_string()))
            }
            LearnedError::UnknownPolicy { .. } => Self(Status::not_found(err.to_string())),
            LearnedError::NoCuda => Self(Status::failed_precondition(err.to_string())),
            err => internal(&err),
        }
    }
}

impl From<tokio::task::JoinError> for ApiError {
    fn from(err: tokio::task::JoinError) -> Self {
        internal(&format_args!("worker failed: {err}"))
    }
}

impl From<super::heavy::HeavyError> for ApiError {
    fn from(err: super::heavy::HeavyError) -> Self {
        internal(&err)
    }
}

/// A broken invariant or a library failure: logged here, once, and answered INTERNAL.
fn internal(err: &dyn std::fmt::Display) -> ApiError {
    tracing::error!(error = %err, "internal error");
    ApiError(Status::internal(err.to_string()))
}

#[cfg(test)]
mod tests {
    use tonic::Code;

    use super::*;

    fn status(err: impl Into<ApiError>) -> Status {
        Status::from(err.into())
    }

    #[test]
    fn bad_input_names_the_field() {
        let s = invalid("grasp.friction", "-1 is not a positive number");
        assert_eq!(s.code(), Code::InvalidArgument);
        assert_eq!(s.message(), "grasp.friction: -1 is not a positive number");
        let s = status(PerceptionError::InvalidValue {
            field: "perception.voxel_size",
            value: -1.0,
            expected: "a finite value > 0",
        });
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(
            s.message().starts_with("perception.voxel_size"),
            "{}",
            s.message()
        );
        let s = status(ModelError::MissingLink {
            field: "tip_link",
            link: "hand".into(),
        });
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().starts_with("tip_link: "), "{}", s.message());
        let s = status(ModelError::Loop { link: "l".into() });
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(
            s.message().starts_with("urdf: kinematic loop"),
            "{}",
            s.message()
        );
    }

    #[test]
    fn robots_not_known_are_not_found_and_taken_names_already_exist() {
        let unknown = RobotError::Unknown {
            name: "arm".into(),
            known: vec!["panda".into(), "ur5e".into()],
        };
        let s = status(unknown.clone());
        assert_eq!(s.code(), Code::NotFound);
        assert_eq!(
            s.message(),
            "robot `arm` is not known; known robots: panda, ur5e"
        );
        let s = status(PlanningError::Robot(unknown));
        assert_eq!(s.code(), Code::NotFound);
        assert!(s.message().starts_with("reachability.robot: robot `arm`"));
        let s = status(RobotError::Missing);
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().starts_with("robot: missing"));
        assert_eq!(
            status(RegistryError::Exists("a".into())).code(),
            Code::AlreadyExists
        );
        assert_eq!(
            status(RegistryError::Builtin("ur5e".into())).code(),
            Code::FailedPrecondition
        );
        let s = status(RegistryError::BadName("a b".into()));
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().starts_with("name: "));
        let s = status(PlanningError::UnknownModel {
            name: "x".into(),
            loaded: vec!["grasp_quality".into()],
        });
        assert_eq!(s.code(), Code::NotFound);
        assert!(s.message().starts_with("grasp_model: ") && s.message().contains("grasp_quality"));
    }

    #[test]
    fn requests_nobody_can_serve_fail_their_precondition() {
        assert_eq!(
            status(PlanningError::NoModel).code(),
            Code::FailedPrecondition
        );
        assert_eq!(status(PlanError::NoScorer).code(), Code::FailedPrecondition);
        let s = status(IkError::NotAnalytic { dof: 7 });
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert!(s.message().starts_with("mode: analytic IK needs"));
        assert_eq!(
            status(LearnedError::NoCuda).code(),
            Code::FailedPrecondition
        );
    }

    #[test]
    fn broken_invariants_and_model_failures_are_internal() {
        assert_eq!(
            status(PlanError::Scorer("boom".into())).code(),
            Code::Internal
        );
        let s = status(LearnedError::Inference {
            model: "m".into(),
            reason: "boom".into(),
        });
        assert_eq!(s.code(), Code::Internal);
        assert_eq!(s.message(), "model `m` failed: boom");
        let s = status(PlanningError::Scene(
            graspd_grasp::scene::SceneError::Lengths {
                points: 1,
                normals: 0,
                labels: 0,
            },
        ));
        assert_eq!(s.code(), Code::Internal);
    }

    #[test]
    fn unknown_policies_are_not_found_and_bad_observations_invalid() {
        let s = status(LearnedError::UnknownPolicy {
            name: "p".into(),
            loaded: vec!["grasp_lift".into()],
        });
        assert_eq!(s.code(), Code::NotFound);
        assert_eq!(
            s.message(),
            "model `p` is not a loaded policy; loaded policies: [grasp_lift]"
        );
        let s = status(LearnedError::Invalid {
            field: "observation",
            problem: "value 3 is NaN".into(),
        });
        assert_eq!(s.code(), Code::InvalidArgument);
        assert_eq!(s.message(), "observation: value 3 is NaN");
    }
}
