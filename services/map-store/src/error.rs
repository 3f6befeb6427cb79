//! The service error and its one mapping to `tonic::Status`.

use sim_kit::convert::ConvertError;
use sim_kit::names::NameError;
use tonic::{Code, Status};

/// Why a MapStore call (or server start) failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Store(#[from] sim_store::Error),
    #[error(transparent)]
    Name(#[from] NameError),
    #[error(transparent)]
    Convert(#[from] ConvertError),
    /// A malformed request, with a message naming the field.
    #[error("{0}")]
    Invalid(String),
    /// A ready-made status (authentication, permission).
    #[error("{0}")]
    Status(#[from] Status),
    /// The server stack failed.
    #[error(transparent)]
    Serve(#[from] sim_kit::server::ServeError),
}

/// `Err(Error::Invalid(..))` shorthand.
pub(crate) fn invalid<T>(msg: impl Into<String>) -> Result<T, Error> {
    Err(Error::Invalid(msg.into()))
}

impl From<Error> for Status {
    fn from(e: Error) -> Status {
        use sim_store::Error as S;
        match e {
            Error::Store(S::NotFound { .. }) => Status::not_found(e.to_string()),
            Error::Store(S::AlreadyExists { .. }) => Status::already_exists(e.to_string()),
            Error::Store(S::Conflict { current_version }) => {
                Status::aborted(format!("version conflict: current version {current_version}"))
            }
            Error::Store(S::InvalidArgument(m)) => Status::invalid_argument(m),
            Error::Store(ref s) if s.is_unavailable() => {
                tracing::warn!(error = %s, "map_store.unavailable");
                Status::unavailable("database unavailable, retry later")
            }
            Error::Store(s) => {
                tracing::error!(error = %s, "map_store.internal");
                Status::internal("internal storage error")
            }
            Error::Name(n) => Status::invalid_argument(n.to_string()),
            Error::Convert(c) => Status::invalid_argument(c.to_string()),
            Error::Invalid(m) => Status::invalid_argument(m),
            Error::Status(s) => s,
            Error::Serve(s) => {
                tracing::error!(error = %s, "map_store.serve");
                Status::new(Code::Internal, "server error")
            }
        }
    }
}
