//! The session service's errors and their one mapping to gRPC status.
//!
//! Errors about one message of a live stream are sent back on the stream as a
//! `SessionError` (built from the same mapping by [`Error::to_session_error`]);
//! only errors before the stream exists, or a refused hello, end the call.

use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;
use tonic::{Code, Status};

/// Everything that can go wrong in the session service.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    #[error("{0}")]
    PermissionDenied(String),
    #[error("{0}")]
    FailedPrecondition(String),
    #[error("{0}")]
    AlreadyExists(String),
    #[error("{0}")]
    ResourceExhausted(String),
    /// A map store call failed; its status code is kept.
    #[error("map store: {}", .0.message())]
    Store(Status),
    /// A version conflict on an annotation.
    #[error("annotation {name} was changed concurrently (current version {current_version})")]
    Conflict { name: String, current_version: i64 },
    #[error("session bus: {0}")]
    Bus(String),
    #[error("invalid map store url {url:?}: {source}")]
    MapStoreUrl { url: String, source: tonic::transport::Error },
    /// A start-up setting is unusable.
    #[error("configuration: {0}")]
    Config(String),
}

impl Error {
    /// A request-validation error with a free-form message.
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(InvalidRequest::Other(message.into()))
    }

    /// The in-stream form of this error, for the operation `operation_id`.
    pub fn to_session_error(self, operation_id: &str) -> pb::SessionError {
        let current_version = match &self {
            Error::Conflict { current_version, .. } => *current_version,
            _ => 0,
        };
        let status = Status::from(self);
        pb::SessionError {
            code: status.code() as i32,
            message: status.message().to_string(),
            operation_id: operation_id.to_string(),
            current_version,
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
        let message = e.to_string();
        match e {
            Error::Invalid(e) => e.into(),
            Error::PermissionDenied(_) => Status::permission_denied(message),
            Error::FailedPrecondition(_) => Status::failed_precondition(message),
            Error::AlreadyExists(_) => Status::already_exists(message),
            Error::ResourceExhausted(_) => Status::resource_exhausted(message),
            Error::Store(s) => match s.code() {
                // The store's own transport failing is our dependency being down.
                Code::Unknown | Code::Internal | Code::Unavailable => Status::unavailable(message),
                code => Status::new(code, message),
            },
            Error::Conflict { .. } => Status::aborted(message),
            Error::Bus(_) => Status::unavailable(message),
            Error::MapStoreUrl { .. } | Error::Config(_) => Status::internal(message),
        }
    }
}
