//! Validation errors shared by every service's typed `Error`.
//!
//! Each service keeps its own `Error` enum and its one `From<Error> for Status`;
//! this type is the common "the request is wrong" variant they wrap.

use tonic::Status;

use crate::convert::ConvertError;
use crate::names::NameError;

/// A request that fails validation: always `INVALID_ARGUMENT`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidRequest {
    #[error(transparent)]
    Name(#[from] NameError),
    #[error(transparent)]
    Value(#[from] ConvertError),
    #[error("{0}")]
    Other(String),
}

impl From<InvalidRequest> for Status {
    fn from(e: InvalidRequest) -> Status {
        Status::invalid_argument(e.to_string())
    }
}
