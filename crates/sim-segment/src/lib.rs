//! Seeded interactive segmentation for SIM's XRIV module (thesis Ch. 3, §4.4).
//!
//! The thesis uses f-BRS (Sofiiuk et al., CVPR 2020) with many seeds processed in one batch,
//! then extracts the damage boundary with `findContours`. This crate provides:
//! * the [`Segmenter`] trait and its request/response types;
//! * weight-free backends: seeded GrabCut ([`grabcut`]), geodesic propagation
//!   ([`geodesic`]), superpixel voting ([`superpixel`]), and thin-structure (crack) mode
//!   ([`thin`]); [`default_segmenter`] picks the best measured combination;
//! * ONNX backends ([`onnx`]): click-map models (RITM-style) and two-stage prompt models
//!   (SAM-style, Kirillov et al. 2023);
//! * boundary extraction with holes ([`boundary`]), image and mask codecs with
//!   pixel budgets ([`codec`]), seeds given as pixels or 3D points projected
//!   by Eq. 3.2 ([`seeds`]);
//! * the click-protocol evaluator ([`eval`]) and metrics ([`metrics`]).

pub mod boundary;
pub mod codec;
pub mod cvutil;
pub mod error;
pub mod eval;
pub mod geodesic;
pub mod grabcut;
pub mod metrics;
pub mod onnx;
pub mod quality;
pub mod refine;
pub mod seeds;
pub mod sizing;
pub mod superpixel;
pub mod thin;
pub mod types;
pub mod validate;
pub mod work;

pub use error::SegmentError;
pub use types::{Image, Mask, Mode, Polarity, Roi, Seed, SegmentInput, SegmentOutput};

/// A seeded interactive segmentation backend.
///
/// Every call gets all seeds of the session so far and, optionally, the previous mask
/// (f-BRS-style batch of seeds, thesis §3.3). Implementations must be thread-safe; any
/// per-image caches are internal.
pub trait Segmenter: Send + Sync {
    /// Short backend name used in reports.
    fn name(&self) -> &str;
    /// Segment `input.image` from its seeds.
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError>;
}

/// Dispatches on [`Mode`]: region requests to one backend, thin-structure requests to another.
#[derive(Debug)]
pub struct ModeDispatch<R, T> {
    /// Region-mode backend.
    pub region: R,
    /// Thin-structure backend.
    pub thin: T,
}

impl<R: Segmenter, T: Segmenter> Segmenter for ModeDispatch<R, T> {
    fn name(&self) -> &str {
        self.region.name()
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        match input.mode {
            Mode::Region => self.region.segment(input),
            Mode::ThinStructure => self.thin.segment(input),
        }
    }
}

/// The default weight-free segmenter (best measured on grabcut; see crate README numbers).
pub fn default_segmenter() -> ModeDispatch<grabcut::GrabCutSegmenter, thin::ThinSegmenter> {
    ModeDispatch { region: grabcut::GrabCutSegmenter::hybrid(), thin: thin::ThinSegmenter::default() }
}
