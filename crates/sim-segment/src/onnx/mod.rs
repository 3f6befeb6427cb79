//! ONNX Runtime backends (through `ort`): click-map models in the style of f-BRS / RITM
//! (Sofiiuk et al. 2020, 2022: image + positive/negative click maps + previous mask -> logits)
//! and two-stage prompt models in the style of SAM (Kirillov et al. 2023: image encoder once
//! per image, cached by content hash; a light decoder per round fed point coords + labels).
//! Each model is described by a small JSON [`Manifest`].

mod clickmap;
mod manifest;
mod prompt;

pub use clickmap::ClickMapSegmenter;
pub use manifest::{ClickEncoding, Manifest, ModelKind};
pub use prompt::PromptSegmenter;

use ort::environment::Environment;
use std::sync::OnceLock;

use crate::error::SegmentError;
use crate::types::{Image, Seed};

static ENV: OnceLock<Result<Environment, String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment (one per process), loading the shared library
/// from `ORT_DYLIB_PATH` (or the system default name).
pub fn environment() -> Result<&'static Environment, SegmentError> {
    environment_from(None)
}

/// Like [`environment`], but the first call may name the shared library explicitly
/// (`ORT_DYLIB_PATH` still wins when set). Later calls return the existing environment.
pub fn environment_from(dylib: Option<&std::path::Path>) -> Result<&'static Environment, SegmentError> {
    let r = ENV.get_or_init(|| {
        let path = std::env::var_os("ORT_DYLIB_PATH")
            .map(std::path::PathBuf::from)
            .or(dylib.map(std::path::Path::to_path_buf));
        let b = match path {
            Some(p) => ort::init_from(p).map_err(|e| e.to_string())?,
            None => ort::init(),
        };
        b.with_name("sim-segment").build().map_err(|e| e.to_string())
    });
    r.as_ref().map_err(|e| SegmentError::Ort(e.clone()))
}

/// Load a session from a file with one intra-op thread.
pub(crate) fn session(path: &std::path::Path) -> Result<ort::session::Session, SegmentError> {
    let env = environment()?;
    let mut b = ort::session::Session::builder(env)?;
    b = b.with_intra_threads(1).map_err(|e| SegmentError::Ort(e.to_string()))?;
    Ok(b.commit_from_file(path)?)
}

/// Resize to (h, w) and normalise to NCHW RGB: ((p / 255) - mean) / std.
pub(crate) fn image_tensor(
    img: &Image,
    h: u32,
    w: u32,
    mean: [f32; 3],
    std: [f32; 3],
) -> Result<Vec<f32>, SegmentError> {
    let m = crate::cvutil::image_to_mat(img)?;
    let mut r = opencv::core::Mat::default();
    let src = if (img.width(), img.height()) != (w, h) {
        opencv::imgproc::resize(
            &m,
            &mut r,
            opencv::core::Size::new(w as i32, h as i32),
            0.0,
            0.0,
            opencv::imgproc::INTER_LINEAR,
        )?;
        r
    } else {
        m
    };
    use opencv::prelude::*;
    let d = src.data_bytes()?;
    let n = (w * h) as usize;
    let mut out = vec![0f32; 3 * n];
    for i in 0..n {
        for c in 0..3 {
            // BGR buffer -> RGB planes.
            let p = d[i * 3 + (2 - c)] as f32 / 255.0;
            out[c * n + i] = (p - mean[c]) / std[c].max(1e-12);
        }
    }
    Ok(out)
}

/// Seed position in model-input pixel coordinates (continuous, pixel centres).
pub(crate) fn seed_to_model(s: &Seed, img: &Image, h: u32, w: u32) -> (f32, f32) {
    let sx = w as f32 / img.width() as f32;
    let sy = h as f32 / img.height() as f32;
    ((s.x as f32 + 0.5) * sx - 0.5, (s.y as f32 + 0.5) * sy - 0.5)
}

/// Bilinearly resize a logit map to the image size and threshold it into a mask; the
/// quality hint is the mean |sigmoid - 0.5| * 2 over the map.
pub(crate) fn logits_to_mask(
    logits: &[f32],
    lh: u32,
    lw: u32,
    img: &Image,
    thr: f32,
) -> Result<crate::SegmentOutput, SegmentError> {
    let up = crate::cvutil::resize_f32(lw, lh, logits, img.width(), img.height())?;
    let data: Vec<u8> = up.iter().map(|&v| u8::from(v > thr)).collect();
    let conf = logits.iter().map(|&v| ((1.0 / (1.0 + (-v).exp())) - 0.5).abs() * 2.0).sum::<f32>()
        / logits.len().max(1) as f32;
    Ok(crate::SegmentOutput {
        mask: crate::Mask::from_binary_unchecked(img.width(), img.height(), data),
        quality: conf,
    })
}
