//! The one place domain errors become gRPC statuses, with the small set of codes graspd
//! documents: INVALID_ARGUMENT (bad input, the field named), NOT_FOUND (unknown robot or model),
//! FAILED_PRECONDITION (a request the chosen robot or model cannot serve), RESOURCE_EXHAUSTED
//! (overload), INTERNAL (a bug or a libtorch failure).

use tonic::Status;

use crate::learned::LearnedError;

/// Bad input: `field` is the request path of the offending field, `problem` what is wrong.
pub fn invalid(field: impl std::fmt::Display, problem: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {problem}"))
}

impl From<LearnedError> for Status {
    fn from(err: LearnedError) -> Self {
        match err {
            LearnedError::Shape { .. } => Status::invalid_argument(err.to_string()),
            LearnedError::NoCuda => Status::failed_precondition(err.to_string()),
            LearnedError::Load { .. } | LearnedError::Inference { .. } => {
                tracing::error!(error = %err, "model failure");
                Status::internal(err.to_string())
            }
        }
    }
}
