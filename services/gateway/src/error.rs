//! The gateway's errors and their one mapping to gRPC codes
//! ([`sim_kit::service_error::ServiceError`]).

use sim_kit::service_error::{InvalidRequest, ServiceError};
use tonic::Code;

/// Why the gateway refused or failed a call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No or a malformed `authorization` header, or an unknown token.
    #[error("{0}")]
    Unauthenticated(&'static str),
    /// The caller's role may not call this method.
    #[error("role {role} may not call {service}/{method}")]
    RoleDenied { role: &'static str, service: &'static str, method: String },
    /// Token management is for admins.
    #[error("role {role} may not manage tokens")]
    NotAdmin { role: &'static str },
    /// Too many failed authentications from the caller's address.
    #[error("too many failed authentications from this address: retry in {} s", .retry_after.as_secs().max(1))]
    Throttled { retry_after: std::time::Duration },
    /// The caller may not touch that site (token management).
    #[error("principal {subject} may not manage tokens of site {site:?}")]
    SiteDenied { subject: String, site: String },
    /// The caller may not touch what it asked for.
    #[error(transparent)]
    AccessDenied(#[from] sim_kit::principal::AccessDenied),
    /// The request is malformed.
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// The token store does not know the token.
    #[error("{0}")]
    TokenNotFound(String),
    /// The token store (PostgreSQL) failed.
    #[error("token store: {0}")]
    TokenStore(sim_store::Error),
    /// The backend serving the call cannot be reached.
    #[error("backend for {service} is unavailable: {error}")]
    BackendUnavailable { service: &'static str, error: String },
    /// A backend URL in the configuration is not a valid URI (start-up).
    #[error("invalid backend url {url:?}: {source}")]
    BackendUrl { url: String, source: tonic::transport::Error },
    /// The token store could not be opened (start-up).
    #[error("token store: {0}")]
    Store(#[from] sim_store::Error),
}

impl Error {
    /// INVALID_ARGUMENT with a message naming the field.
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(InvalidRequest::Other(message.into()))
    }

    /// A token-store failure of a call: a missing token or a bad page token
    /// is the caller's; anything else is the store's.
    pub(crate) fn token_store(e: sim_store::Error) -> Self {
        match e {
            sim_store::Error::NotFound { .. } => Error::TokenNotFound(e.to_string()),
            sim_store::Error::InvalidArgument(m) => Error::invalid(m),
            other => Error::TokenStore(other),
        }
    }
}

impl ServiceError for Error {
    fn code(&self) -> Code {
        match self {
            Error::Unauthenticated(_) => Code::Unauthenticated,
            Error::RoleDenied { .. } | Error::NotAdmin { .. } | Error::SiteDenied { .. } | Error::AccessDenied(_) => {
                Code::PermissionDenied
            }
            Error::Throttled { .. } => Code::ResourceExhausted,
            Error::Invalid(_) => Code::InvalidArgument,
            Error::TokenNotFound(_) => Code::NotFound,
            Error::TokenStore(_) | Error::BackendUnavailable { .. } => Code::Unavailable,
            Error::BackendUrl { .. } | Error::Store(_) => Code::Internal,
        }
    }

    fn retry_after(&self) -> Option<std::time::Duration> {
        match self {
            Error::Throttled { retry_after } => Some(*retry_after),
            _ => None,
        }
    }

    fn message(&self) -> String {
        match self {
            // The database's own words stay in the log.
            Error::TokenStore(_) => "token store unavailable, retry later".into(),
            other => other.to_string(),
        }
    }
}

sim_kit::impl_status_from!(Error);
