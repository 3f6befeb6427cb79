//! Typed errors for every segmentation backend.

use thiserror::Error;

/// Everything that can go wrong while validating an input or running a backend.
#[derive(Debug, Error)]
pub enum SegmentError {
    /// The request carried no seeds at all.
    #[error("no seeds given")]
    NoSeeds,
    /// Only negative seeds: there is nothing to segment.
    #[error("no positive seed given")]
    NoPositiveSeed,
    /// A seed lies outside the image (or the ROI).
    #[error("seed ({x}, {y}) outside the {width}x{height} image")]
    SeedOutOfRange { x: u32, y: u32, width: u32, height: u32 },
    /// A mask does not match the image size.
    #[error("mask is {got_w}x{got_h}, image is {want_w}x{want_h}")]
    MaskSize { got_w: u32, got_h: u32, want_w: u32, want_h: u32 },
    /// Width or height is zero, or the buffer length does not match.
    #[error("empty or malformed image: {0}")]
    BadImage(String),
    /// More pixels than the configured budget.
    #[error("image has {pixels} pixels, budget is {budget}")]
    TooLarge { pixels: u64, budget: u64 },
    /// The ROI is empty, outside the image, or contains no positive seed.
    #[error("invalid ROI: {0}")]
    BadRoi(String),
    /// Bad model manifest or model I/O.
    #[error("model error: {0}")]
    Model(String),
    /// Failure inside OpenCV.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// Failure inside ONNX Runtime.
    #[error("onnx runtime: {0}")]
    Ort(String),
    /// File-system failure (datasets, manifests).
    #[error("io: {0}")]
    Io(#[from] std::io::Error),
    /// Manifest / report (de)serialisation.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

impl From<ort::Error> for SegmentError {
    fn from(e: ort::Error) -> Self {
        SegmentError::Ort(e.to_string())
    }
}
