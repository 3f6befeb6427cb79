//! The map store's one error type; its gRPC code, client message and details
//! are decided here ([`ServiceError`]) and turned into a `Status` only by
//! [`sim_kit::service_error::into_status`].

use sim_kit::convert::ConvertError;
use sim_kit::names::NameError;
use sim_kit::principal::{AccessDenied, Unauthenticated};
use sim_kit::service_error::{ErrorDetails, InvalidRequest, ServiceError};
use sim_store::Error as Store;
use sim_store::compare::CompareError;
use tonic::Code;

/// Why a MapStore call (or server start) failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Store(#[from] Store),
    /// A malformed request; the message names the field.
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// No valid signed caller identity.
    #[error(transparent)]
    Unauthenticated(#[from] Unauthenticated),
    /// The caller may not touch the site it named.
    #[error(transparent)]
    Denied(#[from] AccessDenied),
    /// The client's upload stream broke (its status is passed on, as
    /// `sim_kit::service_error::Upstream` does for other services' answers).
    #[error("upload stream: {}", .0.message())]
    Receive(tonic::Status),
    /// An asset's bytes could not be read while streaming them.
    #[error("reading asset: {0}")]
    ReadAsset(#[source] std::io::Error),
    /// The server stack failed.
    #[error(transparent)]
    Serve(#[from] sim_kit::server::ServeError),
    /// Two inspections cannot be compared (never its `Store` variant, which
    /// becomes [`Error::Store`]).
    #[error(transparent)]
    Compare(CompareError),
    /// An export could not be encoded (a bug, never the client's input).
    #[error("export: {0}")]
    Export(String),
}

impl From<CompareError> for Error {
    fn from(e: CompareError) -> Self {
        match e {
            CompareError::Store(s) => Error::Store(s),
            e => Error::Compare(e),
        }
    }
}

impl From<NameError> for Error {
    fn from(e: NameError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<ConvertError> for Error {
    fn from(e: ConvertError) -> Self {
        Error::Invalid(e.into())
    }
}

/// `Err(INVALID_ARGUMENT)` with `msg` (which names the field).
pub(crate) fn invalid<T>(msg: impl Into<String>) -> Result<T, Error> {
    Err(Error::Invalid(InvalidRequest::Other(msg.into())))
}

impl ServiceError for Error {
    fn code(&self) -> Code {
        match self {
            Error::Store(Store::NotFound { .. }) => Code::NotFound,
            Error::Store(Store::AlreadyExists { .. }) => Code::AlreadyExists,
            Error::Store(Store::Conflict { .. }) => Code::Aborted,
            Error::Store(Store::InvalidArgument(_)) | Error::Invalid(_) => Code::InvalidArgument,
            Error::Store(s) if s.is_unavailable() => Code::Unavailable,
            Error::Store(_) | Error::ReadAsset(_) | Error::Serve(_) | Error::Export(_) => Code::Internal,
            Error::Unauthenticated(_) => Code::Unauthenticated,
            Error::Denied(_) => Code::PermissionDenied,
            Error::Receive(s) => s.code(),
            Error::Compare(CompareError::SameInspection(_)) => Code::InvalidArgument,
            Error::Compare(CompareError::TooLarge { .. }) => Code::ResourceExhausted,
            Error::Compare(_) => Code::FailedPrecondition,
        }
    }

    /// Internal failures are logged with their full text by `into_status`;
    /// the client reads only what failed, never why.
    fn message(&self) -> String {
        match self {
            Error::Store(s) if s.is_unavailable() => "database unavailable, retry later".into(),
            Error::Store(Store::Database(_) | Store::Migrate(_) | Store::Object(_) | Store::Corrupt(_)) => {
                "internal storage error".into()
            }
            Error::ReadAsset(_) => "failed to read asset".into(),
            Error::Serve(_) => "server error".into(),
            Error::Export(_) => "failed to encode the export".into(),
            Error::Receive(s) => s.message().into(),
            e => e.to_string(),
        }
    }

    /// On `ABORTED`, the version currently stored (metadata
    /// `sim-current-version`; the message says it too, for older clients).
    fn details(&self) -> ErrorDetails {
        match self {
            Error::Store(Store::Conflict { current_version }) => {
                ErrorDetails { current_version: Some(*current_version) }
            }
            _ => ErrorDetails::default(),
        }
    }
}

sim_kit::impl_status_from!(Error);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conflict_carries_its_version_and_internals_stay_inside() {
        let s = tonic::Status::from(Error::Store(Store::Conflict { current_version: 3 }));
        assert_eq!((s.code(), s.message()), (Code::Aborted, "version conflict: current version 3"));
        let v = s.metadata().get(sim_kit::service_error::CURRENT_VERSION_HEADER).and_then(|v| v.to_str().ok());
        assert_eq!(v, Some("3"));
        let s = tonic::Status::from(Error::Store(Store::Corrupt("row 7 of table x".into())));
        assert_eq!((s.code(), s.message()), (Code::Internal, "internal storage error"));
        let denied = AccessDenied::Site { subject: "tokens/t".into(), site: "b".into() };
        let s = tonic::Status::from(Error::Denied(denied));
        assert_eq!((s.code(), s.message()), (Code::PermissionDenied, "principal tokens/t may not access site \"b\""));
    }
}
