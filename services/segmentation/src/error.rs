//! The segmentation service's one error type and its gRPC codes
//! ([`ServiceError`]; the `Status` is built by `sim_kit::service_error`).

use sim_kit::service_error::{InvalidRequest, ServiceError, Upstream};
use sim_measure::MeasureError;
use sim_segment::SegmentError;
use sim_segment::codec::CodecError;
use sim_segment::seeds::SeedError;
use tonic::Code;

/// Everything that can go wrong in a segmentation call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// The measurement failed (no coverage, degenerate hits, bad mask, unusable map mesh).
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// `surface = map`: the camera pose is not in the map's frame.
    #[error("camera_pose.to_frame: {pose_frame:?} is not the frame {map_frame:?} of map {map}")]
    MapFrame { map: String, map_frame: String, pose_frame: String },
    /// A bug or a failed worker task.
    #[error("internal: {0}")]
    Internal(String),
    /// The map store URL in the configuration is not a valid URI.
    #[error("map store URL {url:?} is invalid: {message}")]
    MapStoreUrl { url: String, message: String },
    /// The map store refused or failed a call (its code passes through).
    #[error(transparent)]
    Upstream(#[from] Upstream),
    /// `Segment`: the backend cannot run here (model not loadable, no manifest,
    /// an unknown configured default).
    #[error("segmentation backend {name:?} is unavailable: {message}")]
    BackendUnavailable { name: String, message: String },
    /// `Segment`: the backend rejected its input or failed.
    #[error("segmentation: {0}")]
    Segment(#[from] SegmentError),
    /// `Segment`: the image or previous mask cannot be decoded, or is too large.
    #[error(transparent)]
    Codec(CodecError),
    /// `Segment`: the seeds cannot be used.
    #[error(transparent)]
    Seeds(#[from] SeedError),
}

impl Error {
    /// A failed map store call.
    pub(crate) fn map_store(status: tonic::Status) -> Error {
        Error::Upstream(Upstream { service: "map store", status })
    }
}

impl From<CodecError> for Error {
    fn from(e: CodecError) -> Self {
        match e {
            CodecError::Segment(s) => Error::Segment(s),
            e => Error::Codec(e),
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

impl ServiceError for Error {
    fn code(&self) -> Code {
        match self {
            Error::Invalid(e) => e.code(),
            Error::Measure(m) => match m {
                MeasureError::SurfaceNotCovered { .. }
                | MeasureError::Degenerate
                | MeasureError::NoMeshAsset { .. }
                | MeasureError::MeshAsset { .. } => Code::FailedPrecondition,
                MeasureError::Mask(_) => Code::InvalidArgument,
                MeasureError::MaskTooLarge { .. } | MeasureError::MeshTooLarge { .. } => Code::ResourceExhausted,
                MeasureError::MeshChecksum { .. } => Code::DataLoss,
            },
            Error::MapFrame { .. } | Error::Seeds(_) => Code::InvalidArgument,
            Error::Internal(_) | Error::MapStoreUrl { .. } => Code::Internal,
            Error::Upstream(u) => u.code(),
            Error::BackendUnavailable { .. } => Code::FailedPrecondition,
            Error::Codec(CodecError::TooLarge { .. }) => Code::ResourceExhausted,
            Error::Codec(_) => Code::InvalidArgument,
            Error::Segment(s) => match s {
                SegmentError::TooLarge { .. } => Code::ResourceExhausted,
                SegmentError::Model(_) | SegmentError::Ort(_) => Code::FailedPrecondition,
                SegmentError::OpenCv(_) | SegmentError::Io(_) | SegmentError::Json(_) => Code::Internal,
                SegmentError::NoSeeds
                | SegmentError::NoPositiveSeed
                | SegmentError::SeedOutOfRange { .. }
                | SegmentError::MaskSize { .. }
                | SegmentError::BadImage(_)
                | SegmentError::BadRoi(_) => Code::InvalidArgument,
            },
        }
    }

    fn details(&self) -> sim_kit::service_error::ErrorDetails {
        match self {
            Error::Upstream(u) => u.details(),
            _ => Default::default(),
        }
    }
}

sim_kit::impl_status_from!(Error);

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::Status;

    #[test]
    fn codes() {
        let s: Status = Error::Measure(MeasureError::SurfaceNotCovered { hits: 0, total: 4 }).into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert!(s.message().contains("the surface does not cover the boundary"));
        let s: Status = Error::Measure(MeasureError::Degenerate).into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        let s: Status = Error::Measure(MeasureError::Mask("x".into())).into();
        assert_eq!(s.code(), Code::InvalidArgument);
        let s: Status =
            Error::Measure(MeasureError::NoMeshAsset { map: "sites/s/maps/m".into(), assets: vec![] }).into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert!(s.message().contains("has no mesh asset"), "{}", s.message());
        let e = MeasureError::MeshAsset { asset: "a".into(), error: sim_measure::PlyError::NotPly };
        let s: Status = Error::Measure(e).into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert!(s.message().contains("not a PLY file"), "{}", s.message());
        let up = Upstream { service: "map store", status: Status::permission_denied("no") };
        let s: Status = Error::Upstream(up).into();
        assert_eq!((s.code(), s.message()), (Code::PermissionDenied, "map store: no"));
    }

    #[test]
    fn segment_codes() {
        let s: Status = Error::Segment(SegmentError::TooLarge { pixels: 10, budget: 5 }).into();
        assert_eq!(s.code(), Code::ResourceExhausted);
        let s: Status = Error::Segment(SegmentError::Model("bad".into())).into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        let s: Status = Error::Segment(SegmentError::NoPositiveSeed).into();
        assert_eq!(s.code(), Code::InvalidArgument);
        let big = CodecError::TooLarge { field: "image", width: 10, height: 10, pixels: 100, budget: 50 };
        let s: Status = Error::from(big).into();
        assert_eq!(s.code(), Code::ResourceExhausted);
        assert!(s.message().contains("exceeds the budget of 50"), "{}", s.message());
        let s: Status = Error::BackendUnavailable { name: "onnx".into(), message: "x".into() }.into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        let s: Status = Error::from(CodecError::Segment(SegmentError::BadImage("x".into()))).into();
        assert_eq!((s.code(), s.message()), (Code::InvalidArgument, "segmentation: empty or malformed image: x"));
    }
}
