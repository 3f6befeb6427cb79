//! The localization service's errors and their one mapping to gRPC status.

use sim_features::{DecodeError, FeatureError};
use sim_kit::service_error::InvalidRequest;
use tonic::Status;

/// Everything that can go wrong in a localization call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The request is wrong (INVALID_ARGUMENT).
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// An image over the pixel budget (RESOURCE_EXHAUSTED).
    #[error("{0}")]
    TooLarge(String),
    /// The request is valid but cannot be served in the current state
    /// (missing model / runtime, too few 3D points, ...): FAILED_PRECONDITION.
    #[error("{0}")]
    Precondition(String),
    /// A referenced resource does not exist (NOT_FOUND).
    #[error("{0}")]
    NotFound(String),
    /// A bug or an unexpected library failure (INTERNAL).
    #[error("{0}")]
    Internal(String),
    /// A map store call failed; its status is passed through with context.
    #[error("map store: {0}")]
    Upstream(Status),
}

impl Error {
    /// INVALID_ARGUMENT with a message.
    pub fn invalid(msg: impl Into<String>) -> Error {
        Error::Invalid(InvalidRequest::Other(msg.into()))
    }

    /// Maps an image decoding failure of `field`.
    pub fn decode(field: &str, e: DecodeError) -> Error {
        match e {
            DecodeError::TooManyPixels { .. } => Error::TooLarge(format!("{field}: {e}")),
            _ => Error::invalid(format!("{field}: {e}")),
        }
    }

    /// Maps a feature extraction / matching failure.
    pub fn feature(context: &str, e: FeatureError) -> Error {
        match e {
            FeatureError::InvalidImage(_) | FeatureError::InvalidArgument(_) => {
                Error::invalid(format!("{context}: {e}"))
            }
            _ => Error::Internal(format!("{context}: {e}")),
        }
    }
}

impl From<sim_kit::names::NameError> for Error {
    fn from(e: sim_kit::names::NameError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<sim_kit::convert::ConvertError> for Error {
    fn from(e: sim_kit::convert::ConvertError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<Error> for Status {
    fn from(e: Error) -> Status {
        match e {
            Error::Invalid(e) => e.into(),
            Error::TooLarge(m) => Status::resource_exhausted(m),
            Error::Precondition(m) => Status::failed_precondition(m),
            Error::NotFound(m) => Status::not_found(m),
            Error::Internal(m) => Status::internal(format!("localization: {m}")),
            Error::Upstream(s) => Status::new(s.code(), format!("map store: {}", s.message())),
        }
    }
}
