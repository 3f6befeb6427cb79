//! The localization service's errors; [`ServiceError`] decides each one's
//! gRPC code (the library's errors keep their meaning, the service its codes).

use sim_kit::env;
use sim_kit::service_error::{InvalidRequest, ServiceError, Upstream};
use tonic::Code;

/// Everything that can go wrong in a localization call.
#[derive(Debug, thiserror::Error)]
pub(crate) enum Error {
    /// The request is wrong (INVALID_ARGUMENT).
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// Anchor building or localization failed (code by kind, see [`ServiceError`]).
    #[error(transparent)]
    Localize(#[from] sim_localize::Error),
    /// No frame of a batch became an anchor (FAILED_PRECONDITION).
    #[error("no frame became an anchor: {0}")]
    NoAnchors(String),
    /// A map store call failed.
    #[error(transparent)]
    Upstream(#[from] Upstream),
    /// A bug or a misconfiguration (INTERNAL).
    #[error("{0}")]
    Internal(String),
}

impl Error {
    /// INVALID_ARGUMENT with a message naming the field.
    pub(crate) fn invalid(msg: impl Into<String>) -> Error {
        Error::Invalid(InvalidRequest::Other(msg.into()))
    }

    /// A map store failure.
    pub(crate) fn map_store(status: tonic::Status) -> Error {
        Error::Upstream(Upstream { service: "map store", status })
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

impl ServiceError for Error {
    fn code(&self) -> Code {
        use sim_localize::Error as L;
        match self {
            Error::Invalid(e) => e.code(),
            Error::Localize(L::Invalid(_)) => Code::InvalidArgument,
            Error::Localize(L::TooLarge(_)) => Code::ResourceExhausted,
            Error::Localize(
                L::TooFewAnchorPoints { .. } | L::ModelMissing(_) | L::RuntimeMissing(_) | L::ModelLoad(_),
            )
            | Error::NoAnchors(_) => Code::FailedPrecondition,
            Error::Localize(L::Internal(_)) | Error::Internal(_) => Code::Internal,
            Error::Upstream(e) => e.code(),
        }
    }

    fn message(&self) -> String {
        use sim_localize::Error as L;
        match self {
            Error::Localize(e @ L::ModelMissing(_)) => {
                format!("{e} (set {} to the directory holding xfeat/xfeat.onnx)", env::MODELS_DIR)
            }
            Error::Localize(e @ (L::RuntimeMissing(_) | L::ModelLoad(_))) => {
                format!("{e} (set {})", env::ORT_DYLIB_PATH)
            }
            Error::Localize(L::Internal(m)) | Error::Internal(m) => format!("localization: {m}"),
            e => e.to_string(),
        }
    }
}

sim_kit::impl_status_from!(Error);

#[cfg(test)]
mod tests {
    use super::*;
    use sim_localize::Error as L;

    fn status(e: impl Into<Error>) -> (Code, String) {
        let s = tonic::Status::from(e.into());
        (s.code(), s.message().to_string())
    }

    #[test]
    fn library_errors_get_the_codes_of_their_kind() {
        assert_eq!(status(L::TooLarge("query.image: pixel budget".into())).0, Code::ResourceExhausted);
        let (c, m) = status(L::ModelMissing("/x/xfeat/xfeat.onnx".into()));
        assert!(c == Code::FailedPrecondition && m.contains(env::MODELS_DIR), "{m}");
        assert_eq!(status(L::Internal("boom".into())), (Code::Internal, "localization: boom".into()));
        let up = status(Error::map_store(tonic::Status::not_found("anchor x")));
        assert_eq!(up, (Code::NotFound, "map store: anchor x".into()));
    }
}
