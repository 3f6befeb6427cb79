//! One error contract for every service, and its one mapping to `tonic::Status`
//! (after Quickwit's `ServiceError`).
//!
//! Every service's `Error` implements [`ServiceError`]: which gRPC code the
//! failure is, the message a client may read, and optional details (the
//! current version of a conflicting resource). [`into_status`] is the only
//! place a `Status` is built from an error; [`impl_status_from!`] gives a
//! service's `Error` the `From` that lets handlers use `?`. Handlers never
//! build a `Status` themselves.
//!
//! Internal failures (`INTERNAL`, `UNAVAILABLE` from our own dependencies) are
//! logged here with their full text, and the client gets the message of
//! [`ServiceError::message`], which a service keeps free of internals.

use tonic::{Code, Status};

use crate::convert::ConvertError;
use crate::names::NameError;

/// Longest message sent to a client; longer ones are cut (an error must never
/// echo more than a short excerpt of its input).
pub const MAX_MESSAGE_CHARS: usize = 512;

/// Machine-readable extras of an error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ErrorDetails {
    /// `ABORTED` on a stale version: the version currently stored.
    pub current_version: Option<i64>,
}

/// Metadata key carrying [`ErrorDetails::current_version`].
pub const CURRENT_VERSION_HEADER: &str = "sim-current-version";

/// What every service error tells its caller.
pub trait ServiceError: std::error::Error {
    /// The gRPC code of this failure.
    fn code(&self) -> Code;

    /// The message for the client (default: the `Display` text).
    fn message(&self) -> String {
        self.to_string()
    }

    /// Machine-readable extras (default: none).
    fn details(&self) -> ErrorDetails {
        ErrorDetails::default()
    }

    /// For a throttled call: when to retry (default: none). Sent as
    /// `grpc-retry-pushback-ms` (gRPC's retry pushback) and `retry-after` (s).
    fn retry_after(&self) -> Option<std::time::Duration> {
        None
    }
}

/// Metadata key of the retry pushback, milliseconds (gRPC A6).
pub const RETRY_PUSHBACK_HEADER: &str = "grpc-retry-pushback-ms";

/// The one conversion of a service error into a `Status`.
pub fn into_status<E: ServiceError + ?Sized>(e: &E) -> Status {
    let code = e.code();
    let mut message = e.message();
    if message.chars().count() > MAX_MESSAGE_CHARS {
        message = message.chars().take(MAX_MESSAGE_CHARS).collect::<String>() + "…";
    }
    match code {
        Code::Internal | Code::Unknown | Code::DataLoss => tracing::error!(error = %e, "rpc.internal"),
        Code::Unavailable => tracing::warn!(error = %e, "rpc.unavailable"),
        Code::Ok => {}
        // A client's mistake: INFO with its code (issue 13, finding 9).
        _ => tracing::info!(code = ?code, error = %message, "rpc.client_error"),
    }
    let mut status = Status::new(code, message);
    if let Some(v) = e.details().current_version
        && let Ok(v) = v.to_string().parse()
    {
        status.metadata_mut().insert(CURRENT_VERSION_HEADER, v);
    }
    if let Some(after) = e.retry_after() {
        if let Ok(v) = after.as_millis().to_string().parse() {
            status.metadata_mut().insert(RETRY_PUSHBACK_HEADER, v);
        }
        if let Ok(v) = after.as_secs().max(1).to_string().parse() {
            status.metadata_mut().insert("retry-after", v);
        }
    }
    status
}

/// Implements `From<$error> for tonic::Status` through [`into_status`], so
/// handlers can use `?`. One line per service error type.
#[macro_export]
macro_rules! impl_status_from {
    ($($t:ty),+ $(,)?) => {
        $(impl ::std::convert::From<$t> for ::tonic::Status {
            fn from(e: $t) -> ::tonic::Status {
                $crate::service_error::into_status(&e)
            }
        })+
    };
}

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

impl ServiceError for InvalidRequest {
    fn code(&self) -> Code {
        Code::InvalidArgument
    }
}

impl_status_from!(InvalidRequest);

/// A status received from another SIM service (the map store, the session
/// service), carried through with its code. An upstream's own failure
/// (`INTERNAL`, `UNKNOWN`, `UNAVAILABLE`) is our dependency being down:
/// `UNAVAILABLE` to our caller.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{service}: {}", .status.message())]
pub struct Upstream {
    /// Which service answered ("map store").
    pub service: &'static str,
    /// Its answer.
    pub status: Status,
}

impl ServiceError for Upstream {
    fn code(&self) -> Code {
        match self.status.code() {
            Code::Unknown | Code::Internal | Code::Unavailable | Code::DataLoss => Code::Unavailable,
            code => code,
        }
    }

    fn details(&self) -> ErrorDetails {
        let current_version = self
            .status
            .metadata()
            .get(CURRENT_VERSION_HEADER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse().ok());
        ErrorDetails { current_version }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("{0}")]
    struct Conflict(String, i64);
    impl ServiceError for Conflict {
        fn code(&self) -> Code {
            Code::Aborted
        }
        fn details(&self) -> ErrorDetails {
            ErrorDetails { current_version: Some(self.1) }
        }
    }

    #[test]
    fn code_message_and_details_survive_a_hop() {
        let s = into_status(&Conflict("annotation changed".into(), 7));
        assert_eq!(s.code(), Code::Aborted);
        assert_eq!(s.message(), "annotation changed");
        let up = Upstream { service: "map store", status: s };
        assert_eq!(up.code(), Code::Aborted);
        assert_eq!(up.details().current_version, Some(7));
        let down = Upstream { service: "map store", status: Status::internal("boom") };
        assert_eq!(down.code(), Code::Unavailable);
    }

    #[test]
    fn long_messages_are_cut() {
        let s = into_status(&Conflict("x".repeat(10_000), 1));
        assert!(s.message().chars().count() <= MAX_MESSAGE_CHARS + 1);
    }
}
