//! The segmentation service's errors and their one mapping to gRPC status.

use sim_kit::service_error::InvalidRequest;
use tonic::Status;

use sim_segment::SegmentError;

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
    /// `surface = map`: the map has no PLY mesh asset.
    #[error("map {map} has no mesh asset (upload a PLY with media type application/vnd.ply); its assets: [{}]", assets.join(", "))]
    MapNoMesh { map: String, assets: Vec<String> },
    /// `surface = map`: the mesh asset cannot be parsed as a surface.
    #[error("mesh asset {asset} is unusable: {error}")]
    MapMesh { asset: String, error: crate::measure::ply::PlyError },
    /// `surface = map`: the downloaded bytes do not hash to the stored SHA-256.
    #[error("mesh asset {asset}: downloaded bytes hash to {actual}, the store recorded {expected}")]
    MapMeshChecksum { asset: String, expected: String, actual: String },
    /// `surface = map`: the mesh asset exceeds the configured size limit.
    #[error("mesh asset {asset} exceeds the limit of {max_bytes} bytes")]
    MapMeshTooLarge { asset: String, max_bytes: u64 },
    /// `surface = map`: the camera pose is not in the map's frame.
    #[error("camera_pose.to_frame: {pose_frame:?} is not the frame {map_frame:?} of map {map}")]
    MapFrame { map: String, map_frame: String, pose_frame: String },
    /// A bug or a failed worker task.
    #[error("internal: {0}")]
    Internal(String),
    /// The map store URL in the configuration is not a valid URI.
    #[error("map store URL {url:?} is invalid: {message}")]
    MapStoreUrl { url: String, message: String },
    /// The map store refused or failed to store the annotation.
    #[error("map store: {0}")]
    Store(Status),
    /// `Segment`: a decoded image would exceed the configured pixel budget.
    #[error("{field}: {width}x{height} = {pixels} pixels exceeds the budget of {budget}")]
    ImageTooLarge { field: &'static str, width: u32, height: u32, pixels: u64, budget: u64 },
    /// `Segment`: the backend cannot run here (model not loadable, no manifest,
    /// an unknown configured default).
    #[error("segmentation backend {name:?} is unavailable: {message}")]
    BackendUnavailable { name: String, message: String },
    /// `Segment`: the backend rejected its input or failed.
    #[error("segmentation: {0}")]
    Segment(#[from] SegmentError),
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
            e @ (Error::MapNoMesh { .. } | Error::MapMesh { .. }) => Status::failed_precondition(e.to_string()),
            e @ Error::MapMeshChecksum { .. } => Status::data_loss(e.to_string()),
            e @ Error::MapMeshTooLarge { .. } => Status::resource_exhausted(e.to_string()),
            e @ Error::MapFrame { .. } => Status::invalid_argument(e.to_string()),
            e @ Error::Internal(_) => Status::internal(e.to_string()),
            e @ Error::MapStoreUrl { .. } => Status::internal(e.to_string()),
            // The store's own status (PERMISSION_DENIED, NOT_FOUND, UNAVAILABLE, ...)
            // is what the caller needs to see; only the message is prefixed.
            Error::Store(s) => Status::new(s.code(), format!("map store: {}", s.message())),
            e @ Error::ImageTooLarge { .. } => Status::resource_exhausted(e.to_string()),
            e @ Error::BackendUnavailable { .. } => Status::failed_precondition(e.to_string()),
            Error::Segment(s) => {
                let msg = format!("segmentation: {s}");
                match s {
                    SegmentError::TooLarge { .. } => Status::resource_exhausted(msg),
                    SegmentError::Model(_) | SegmentError::Ort(_) => Status::failed_precondition(msg),
                    SegmentError::OpenCv(_) | SegmentError::Io(_) | SegmentError::Json(_) => Status::internal(msg),
                    SegmentError::NoSeeds
                    | SegmentError::NoPositiveSeed
                    | SegmentError::SeedOutOfRange { .. }
                    | SegmentError::MaskSize { .. }
                    | SegmentError::BadImage(_)
                    | SegmentError::BadRoi(_) => Status::invalid_argument(msg),
                }
            }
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
        let s: Status = Error::MapNoMesh { map: "sites/s/maps/m".into(), assets: vec![] }.into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        assert!(s.message().contains("has no mesh asset"), "{}", s.message());
        let s: Status = Error::MapMesh { asset: "a".into(), error: crate::measure::ply::PlyError::NotPly }.into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        assert!(s.message().contains("not a PLY file"), "{}", s.message());
        let s: Status = Error::Store(Status::permission_denied("no")).into();
        assert_eq!(s.code(), tonic::Code::PermissionDenied);
    }

    #[test]
    fn segment_codes() {
        let s: Status = Error::Segment(SegmentError::TooLarge { pixels: 10, budget: 5 }).into();
        assert_eq!(s.code(), tonic::Code::ResourceExhausted);
        let s: Status = Error::Segment(SegmentError::Model("bad".into())).into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
        let s: Status = Error::Segment(SegmentError::NoPositiveSeed).into();
        assert_eq!(s.code(), tonic::Code::InvalidArgument);
        let s: Status = Error::ImageTooLarge { field: "image", width: 10, height: 10, pixels: 100, budget: 50 }.into();
        assert_eq!(s.code(), tonic::Code::ResourceExhausted);
        assert!(s.message().contains("exceeds the budget of 50"), "{}", s.message());
        let s: Status = Error::BackendUnavailable { name: "onnx".into(), message: "x".into() }.into();
        assert_eq!(s.code(), tonic::Code::FailedPrecondition);
    }
}
