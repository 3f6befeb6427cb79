//! Typed errors of the crate.

use thiserror::Error;

/// Errors of [`crate::decode`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum DecodeError {
    /// The byte buffer is empty.
    #[error("empty image buffer")]
    Empty,
    /// Neither a JPEG nor a PNG signature.
    #[error("unsupported image format (only JPEG and PNG are accepted)")]
    UnsupportedFormat,
    /// The header or the compressed data could not be parsed.
    #[error("corrupt image: {0}")]
    Corrupt(String),
    /// The declared size exceeds the pixel budget (checked before decoding).
    #[error("image {width}x{height} exceeds the pixel budget of {max_pixels}")]
    TooManyPixels {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// The budget.
        max_pixels: u64,
    },
}

/// Errors of extraction, matching and encoding.
#[derive(Debug, Error)]
pub enum FeatureError {
    /// The input image is empty or has the wrong type.
    #[error("invalid image: {0}")]
    InvalidImage(String),
    /// Descriptor sets cannot be compared (binary vs float, different dims).
    #[error("incompatible descriptors: {0}")]
    Incompatible(String),
    /// Invalid configuration / argument.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// OpenCV failure.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// ONNX Runtime failure (environment, session, inference).
    #[error("onnx runtime: {0}")]
    Ort(String),
    /// The model produced outputs of an unexpected shape.
    #[error("unexpected model output: {0}")]
    ModelOutput(String),
}

impl From<ort::Error> for FeatureError {
    fn from(e: ort::Error) -> Self {
        FeatureError::Ort(e.to_string())
    }
}

/// Errors of blob / vocabulary deserialization.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum BlobError {
    /// The blob ended before the declared content.
    #[error("truncated blob: need {need} bytes, have {have}")]
    Truncated {
        /// Bytes needed.
        need: usize,
        /// Bytes available.
        have: usize,
    },
    /// Wrong magic number (not a blob of this kind).
    #[error("bad magic")]
    BadMagic,
    /// A version this build cannot read.
    #[error("unsupported version {0}")]
    UnsupportedVersion(u16),
    /// CRC-32 mismatch (corruption).
    #[error("checksum mismatch")]
    Checksum,
    /// Structurally invalid content (unknown tags, inconsistent sizes, non-finite values).
    #[error("invalid blob: {0}")]
    Invalid(String),
}
