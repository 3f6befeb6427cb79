//! The segmentation service's errors and their one mapping to gRPC status.

use sim_kit::service_error::InvalidRequest;
use tonic::Status;

use crate::measure::MeasureError;

/// Everything that can go wrong in a segmentation call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    #[error("{0} is not implemented yet")]
    Unimplemented(&'static str),
    /// The measurement itself failed (no coverage, degenerate hits, bad mask).
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// `surface = map`: stored site meshes are not loadable here yet.
    #[error("measuring against stored site maps needs a mesh asset loader; send the mesh in the request")]
    MapSurface,
    /// The map store URL in the configuration is not a valid URI.
    #[error("map store URL {url:?} is invalid: {message}")]
    MapStoreUrl { url: String, message: String },
    /// The map store refused or failed to store the annotation.
    #[error("map store: {0}")]
    Store(Status),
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
            Error::Unimplemented(what) => Status::unimplemented(format!("segmentation: {what} is not implemented yet")),
            Error::Measure(m @ (MeasureError::SurfaceNotCovered { .. } | MeasureError::Degenerate)) => {
                Status::failed_precondition(m.to_string())
            }
            Error::Measure(m @ MeasureError::Mask(_)) => Status::invalid_argument(m.to_string()),
            Error::Measure(m @ MeasureError::MaskTooLarge { .. }) => Status::resource_exhausted(m.to_string()),
            e @ Error::MapSurface => Status::failed_precondition(e.to_string()),
            e @ Error::MapStoreUrl { .. } => Status::internal(e.to_string()),
            // The store's own status (PERMISSION_DENIED, NOT_FOUND, UNAVAILABLE, ...)
            // is what the caller needs to see; only the message is prefixed.
            Error::Store(s) => Status::new(s.code(), format!("map store: {}", s.message())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes() {
        let s: Status = Error::Measure(MeasureError::SurfaceNotCovered { hits: 0, total: 4 }).into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        assert!(s.message().contains("the surface does not cover the boundary"));
        let s: Status = Error::Measure(MeasureError::Degenerate).into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        let s: Status = Error::Measure(MeasureError::Mask("x".into())).into();
        assert_eq!(s.code(), tonic::Code::InvalidArgument);
        let s: Status = Error::MapSurface.into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        let s: Status = Error::Store(Status::permission_denied("no")).into();
        assert_eq!(s.code(), tonic::Code::PermissionDenied);
    }
}
