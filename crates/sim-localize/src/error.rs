//! What can go wrong when building anchors or localizing, in domain terms; the
//! service decides the gRPC code of each variant.

use std::path::PathBuf;

use sim_features::{DecodeError, FeatureError};

use crate::anchor::MIN_ANCHOR_POINTS;

/// Every failure of this crate. Messages name the input field they are about.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The input is wrong (corrupt image, sizes that disagree, depth in the
    /// wrong unit, ...).
    #[error("{0}")]
    Invalid(String),
    /// An image over the pixel budget.
    #[error("{0}")]
    TooLarge(String),
    /// Too few keypoints got a 3D point for an anchor (no texture, no depth).
    #[error("anchor: only {kept} of {total} keypoints got a 3D point from {from}, need at least {MIN_ANCHOR_POINTS}")]
    TooFewAnchorPoints {
        kept: usize,
        total: usize,
        /// Where the points came from ("the depth image", ...).
        from: &'static str,
    },
    /// The XFeat model file is missing.
    #[error("feature_type XFEAT: model not found at {}", .0.display())]
    ModelMissing(PathBuf),
    /// The configured ONNX Runtime library is missing.
    #[error("feature_type XFEAT: ONNX Runtime library not found at {}", .0.display())]
    RuntimeMissing(PathBuf),
    /// ONNX Runtime could not load the XFeat model.
    #[error("feature_type XFEAT: cannot load the model with ONNX Runtime: {0}")]
    ModelLoad(String),
    /// A bug or an unexpected library failure.
    #[error("{0}")]
    Internal(String),
}

impl Error {
    /// An invalid `field`.
    pub(crate) fn invalid(field: &str, reason: impl std::fmt::Display) -> Error {
        Error::Invalid(format!("{field}: {reason}"))
    }

    /// An image decoding failure of `field`.
    pub(crate) fn decode(field: &str, e: DecodeError) -> Error {
        match e {
            DecodeError::TooManyPixels { .. } => Error::TooLarge(format!("{field}: {e}")),
            _ => Error::invalid(field, e),
        }
    }

    /// A feature extraction / matching failure in `context`.
    pub(crate) fn feature(context: &str, e: FeatureError) -> Error {
        match e {
            FeatureError::InvalidImage(_) | FeatureError::InvalidArgument(_) => Error::invalid(context, e),
            _ => Error::Internal(format!("{context}: {e}")),
        }
    }
}
