//! Typed errors for `sim-scene`.

use std::path::PathBuf;

use thiserror::Error;

/// Errors raised while loading textures, building scenes or writing datasets.
#[derive(Debug, Error)]
pub enum SceneError {
    /// Filesystem error, with the path involved.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// Path being read or written.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// PNG decoding failed.
    #[error("cannot decode PNG {path}: {source}")]
    PngDecode {
        /// File being decoded.
        path: PathBuf,
        /// Underlying decoder error.
        #[source]
        source: png::DecodingError,
    },
    /// PNG encoding failed.
    #[error("cannot encode PNG {path}: {source}")]
    PngEncode {
        /// File being written.
        path: PathBuf,
        /// Underlying encoder error.
        #[source]
        source: png::EncodingError,
    },
    /// A PNG uses a colour type / bit depth this crate does not read.
    #[error("unsupported PNG format in {path}: {what}")]
    UnsupportedPng {
        /// File being decoded.
        path: PathBuf,
        /// What was unsupported.
        what: String,
    },
    /// Caller input was rejected (empty texture, bad polygon, mismatched sizes...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
}

impl SceneError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }

    pub(crate) fn invalid(msg: impl Into<String>) -> Self {
        Self::InvalidInput(msg.into())
    }
}
