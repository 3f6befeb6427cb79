//! What can go wrong in the session service, in its own terms; the gRPC code
//! of each is decided once, in [`ServiceError::code`].
//!
//! Errors about one message of a live stream are sent back on the stream as a
//! `SessionError` (built from the same trait by [`Error::to_session_error`]);
//! only errors before the stream exists, or a refused hello, end the call.

use sim_geometry::FrameMismatch;
use sim_kit::names::{AlignmentName, NameError};
use sim_kit::principal::AccessDenied;
use sim_kit::service_error::{ErrorDetails, InvalidRequest, ServiceError, Upstream};
use sim_proto::v1 as pb;
use tonic::Code;

/// Everything that can go wrong in the session service.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A malformed message or request.
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// The caller may not touch the site.
    #[error(transparent)]
    Access(#[from] AccessDenied),
    /// A spatial value in the wrong frame.
    #[error(transparent)]
    Frame(#[from] FrameMismatch),
    /// A second hello on one stream.
    #[error("already joined: hello may be sent only once per stream")]
    AlreadyJoined,
    /// Annotations and robot targets are placed in m_r: the sender needs an alignment first.
    #[error("{what} need an alignment: send one first")]
    NotAligned { what: &'static str },
    /// This kind of participant may not send this message.
    #[error("only {allowed} participants may {action}")]
    NotAllowed { allowed: &'static str, action: &'static str },
    /// The participant's role (from its token) may not run this operation
    /// (the one policy, `sim_kit::policy`).
    #[error("role {role} may not {op} on a session stream")]
    RoleDenied { role: &'static str, op: &'static str },
    /// A message on the stream larger than the server accepts.
    #[error("message too large: {0}")]
    TooLarge(String),
    /// A robot target for a participant that is not in the session.
    #[error("no participant {0:?} in this session")]
    NoSuchParticipant(String),
    /// A robot target for a participant that is not a robot.
    #[error("participant {0:?} is not a robot")]
    NotARobot(String),
    /// A robot target for a robot whose frame is not known yet.
    #[error("robot {0:?} has no alignment yet")]
    RobotNotAligned(String),
    /// A stored resource the session cannot use (e.g. a malformed alignment).
    #[error("{resource} is unusable: {reason}")]
    Unusable { resource: String, reason: String },
    /// An alignment to another map than the inspection's.
    #[error("alignment {alignment} is to map {map}, the inspection uses {inspection_map}")]
    AlignmentOtherMap { alignment: AlignmentName, map: String, inspection_map: String },
    /// An alignment whose source frame is not the participant's local frame.
    #[error("alignment {alignment} maps from frame {from:?}, not the participant's local frame {local:?}")]
    AlignmentOtherSource { alignment: AlignmentName, from: String, local: String },
    /// An alignment into another frame than the session's reference frame.
    #[error("alignment {alignment} maps into {into:?}, the session's reference frame is {reference:?}")]
    AlignmentOtherTarget { alignment: AlignmentName, into: String, reference: String },
    /// The participant id is connected by another principal.
    #[error("participant {0:?} is already connected by another principal")]
    ParticipantTaken(String),
    /// A newer stream of the same participant took over.
    #[error("replaced by a newer connection of the same participant")]
    Replaced,
    /// A map store call failed; its status is kept.
    #[error(transparent)]
    Store(#[from] Upstream),
    /// A version conflict on an annotation.
    #[error("annotation {name} was changed concurrently (current version {current_version})")]
    Conflict { name: String, current_version: i64 },
    /// The session was dropped on this replica while joining.
    #[error("the session was just closed on this replica: send hello again")]
    SessionClosed,
    /// The session bus failed.
    #[error("session bus: {0}")]
    Bus(String),
    /// The connection's operation worker ended.
    #[error("the operation worker stopped")]
    WorkerStopped,
    /// The map store URL is unusable.
    #[error(transparent)]
    MapStoreUrl(#[from] sim_client::ClientError),
    /// A start-up setting is unusable.
    #[error("configuration: {0}")]
    Config(String),
}

impl Error {
    /// A request-validation error with a free-form message.
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(InvalidRequest::Other(message.into()))
    }

    /// What a failed read of the participant's stream means for the client:
    /// an undecodable message (tonic: INTERNAL "failed to decode") is
    /// INVALID_ARGUMENT, an oversized one RESOURCE_EXHAUSTED; `None` when the
    /// client went away (cancelled, reset).
    pub(crate) fn from_inbound(status: &tonic::Status) -> Option<Self> {
        let short: String = status.message().chars().take(160).collect();
        match status.code() {
            Code::Internal if status.message().contains("decode") => {
                Some(Error::invalid(format!("JoinRequest: undecodable message: {short}")))
            }
            Code::OutOfRange | Code::ResourceExhausted => Some(Error::TooLarge(short)),
            _ => None,
        }
    }

    /// A failed map store call.
    pub(crate) fn store(status: tonic::Status) -> Self {
        Error::Store(Upstream { service: "map store", status })
    }

    /// Whether this is the map store answering `code`.
    pub(crate) fn is_store(&self, code: Code) -> bool {
        matches!(self, Error::Store(u) if u.status.code() == code)
    }

    /// The in-stream form of this error, for the operation `operation_id`:
    /// the code and (cut) message of the one status mapping, and the details.
    pub(crate) fn to_session_error(&self, operation_id: &str) -> pb::SessionError {
        let status = sim_kit::service_error::into_status(self);
        pb::SessionError {
            code: status.code() as i32,
            message: status.message().to_string(),
            operation_id: operation_id.to_string(),
            current_version: self.details().current_version.unwrap_or(0),
        }
    }
}

impl ServiceError for Error {
    fn code(&self) -> Code {
        match self {
            Error::Invalid(e) => e.code(),
            Error::Access(e) => e.code(),
            Error::Frame(_) | Error::AlignmentOtherSource { .. } => Code::InvalidArgument,
            Error::NotAllowed { .. } | Error::RoleDenied { .. } => Code::PermissionDenied,
            Error::TooLarge(_) => Code::ResourceExhausted,
            Error::AlreadyJoined
            | Error::NotAligned { .. }
            | Error::NoSuchParticipant(_)
            | Error::NotARobot(_)
            | Error::RobotNotAligned(_)
            | Error::Unusable { .. }
            | Error::AlignmentOtherMap { .. }
            | Error::AlignmentOtherTarget { .. } => Code::FailedPrecondition,
            Error::ParticipantTaken(_) => Code::AlreadyExists,
            Error::Replaced | Error::Conflict { .. } => Code::Aborted,
            Error::Store(e) => e.code(),
            Error::SessionClosed | Error::Bus(_) => Code::Unavailable,
            Error::WorkerStopped | Error::MapStoreUrl(_) | Error::Config(_) => Code::Internal,
        }
    }

    fn details(&self) -> ErrorDetails {
        match self {
            Error::Conflict { current_version, .. } => ErrorDetails { current_version: Some(*current_version) },
            Error::Store(e) => e.details(),
            _ => ErrorDetails::default(),
        }
    }
}

sim_kit::impl_status_from!(Error);

impl From<NameError> for Error {
    fn from(e: NameError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<sim_kit::convert::ConvertError> for Error {
    fn from(e: sim_kit::convert::ConvertError) -> Self {
        Error::Invalid(e.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn store_statuses_keep_their_code_and_version() {
        let mut s = tonic::Status::aborted("version conflict: current version 7");
        s.metadata_mut().insert(sim_kit::service_error::CURRENT_VERSION_HEADER, "7".parse().expect("ascii"));
        let e = Error::store(s).to_session_error("op");
        assert_eq!((e.code, e.current_version, e.operation_id.as_str()), (Code::Aborted as i32, 7, "op"));
        let down = Error::store(tonic::Status::internal("db gone")).to_session_error("");
        assert_eq!(down.code, Code::Unavailable as i32);
        let c = Error::Conflict { name: "n".into(), current_version: 3 }.to_session_error("");
        assert_eq!((c.code, c.current_version), (Code::Aborted as i32, 3));
    }
}
