//! XFeat extractor on ONNX Runtime (Potje et al., CVPR 2024).
//!
//! The image is letterboxed into the fixed `640 x 640` network input (scaled so
//! the longer side fits, padded bottom/right with its mean grey level), run
//! through the network, post-processed by NMS + top-k + descriptor sampling
//! (see `xfeat_post`) and keypoints are mapped back to input pixels.
//!
//! One ONNX Runtime environment per process lives in a [`OnceLock`]; each
//! extractor owns a session behind a mutex (`Session::run` needs `&mut`).

use crate::error::FeatureError;
use crate::types::{Descriptors, FeatureExtractor, FeatureKind, Features, Keypoint, check_grey};
use crate::xfeat_post::{RawOutputs, detect};
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::Tensor;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Network input side.
pub const INPUT_SIZE: usize = 640;

static ENV: OnceLock<Result<Environment, String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment; the library is loaded from
/// `dylib` if given on first use, else from `ORT_DYLIB_PATH` / the system path.
pub fn ort_environment(dylib: Option<&Path>) -> Result<&'static Environment, FeatureError> {
    let env = ENV.get_or_init(|| {
        let builder = match dylib {
            Some(p) => ort::init_from(p).map_err(|e| e.to_string())?,
            None => ort::init(),
        };
        builder.with_name("sim-features").build().map_err(|e| e.to_string())
    });
    env.as_ref().map_err(|e| FeatureError::Ort(e.clone()))
}

/// XFeat parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct XFeatConfig {
    /// Maximum keypoints (XFeat default 4096).
    pub top_k: usize,
    /// Heatmap threshold before NMS (XFeat default 0.05).
    pub detection_threshold: f32,
    /// ONNX Runtime intra-op threads.
    pub intra_threads: usize,
    /// ONNX Runtime shared library to load (else `ORT_DYLIB_PATH`).
    pub dylib_path: Option<PathBuf>,
}

impl Default for XFeatConfig {
    fn default() -> Self {
        Self { top_k: 2048, detection_threshold: 0.05, intra_threads: 1, dylib_path: None }
    }
}

/// XFeat extractor (64-d float descriptors, unit norm).
#[derive(Debug)]
pub struct XFeatExtractor {
    session: Mutex<Session>,
    config: XFeatConfig,
}

impl XFeatExtractor {
    /// Loads the ONNX model at `model`.
    pub fn new(model: &Path, config: XFeatConfig) -> Result<Self, FeatureError> {
        let env = ort_environment(config.dylib_path.as_deref())?;
        let session = Session::builder(env)?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| FeatureError::Ort(e.to_string()))?
            .with_intra_threads(config.intra_threads.max(1))
            .map_err(|e| FeatureError::Ort(e.to_string()))?
            .commit_from_file(model)?;
        Ok(Self { session: Mutex::new(session), config })
    }

    /// Letterboxed network input `1x3x640x640` in [0, 1] and the scale applied.
    fn preprocess(grey: &Mat) -> Result<(Vec<f32>, f32, usize, usize), FeatureError> {
        let (w, h) = (grey.cols() as usize, grey.rows() as usize);
        let s = (INPUT_SIZE as f32 / w as f32).min(INPUT_SIZE as f32 / h as f32);
        let (nw, nh) = (
            ((w as f32 * s).round() as usize).clamp(1, INPUT_SIZE),
            ((h as f32 * s).round() as usize).clamp(1, INPUT_SIZE),
        );
        let img = if (nw, nh) == (w, h) {
            grey.try_clone()?
        } else {
            let mut out = Mat::default();
            let interp = if s < 1.0 { imgproc::INTER_AREA } else { imgproc::INTER_LINEAR };
            imgproc::resize(grey, &mut out, Size::new(nw as i32, nh as i32), 0.0, 0.0, interp)?;
            out
        };
        let img = if img.is_continuous() { img } else { img.try_clone()? };
        let px = img.data_bytes()?;
        let mean = px.iter().map(|&v| f64::from(v)).sum::<f64>() / px.len().max(1) as f64;
        let plane = INPUT_SIZE * INPUT_SIZE;
        let mut data = vec![(mean / 255.0) as f32; 3 * plane];
        for (y, row) in px.chunks_exact(nw).enumerate() {
            for (x, &v) in row.iter().enumerate() {
                let f = f32::from(v) / 255.0;
                for c in 0..3 {
                    data[c * plane + y * INPUT_SIZE + x] = f;
                }
            }
        }
        Ok((data, s, nw, nh))
    }
}

impl FeatureExtractor for XFeatExtractor {
    fn kind(&self) -> FeatureKind {
        FeatureKind::XFeat
    }

    fn extract(&self, grey: &Mat) -> Result<Features, FeatureError> {
        check_grey(grey)?;
        let (data, scale, nw, nh) = Self::preprocess(grey)?;
        let input = Tensor::from_array(([1usize, 3, INPUT_SIZE, INPUT_SIZE], data))?;
        let mut session = self.session.lock().map_err(|_| FeatureError::Ort("session mutex poisoned".into()))?;
        let outputs = session.run(ort::inputs![input])?;
        let (mut desc, mut logits, mut rel) = (None, None, None);
        for i in 0..outputs.len() {
            let value = &outputs[i];
            let (shape, v) = value.try_extract_tensor::<f32>()?;
            let dims: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
            let (c, hc, wc) = match dims.as_slice() {
                [1, c, h, w] | [c, h, w] => (*c, *h, *w),
                _ => return Err(FeatureError::ModelOutput(format!("shape {dims:?}"))),
            };
            match c {
                65 => logits = Some((v, hc, wc)),
                1 => rel = Some((v, hc, wc)),
                _ => desc = Some((v, c, hc, wc)),
            }
        }
        let ((desc, dim, hc, wc), (logits, lh, lw), (rel, rh, rw)) = match (desc, logits, rel) {
            (Some(d), Some(l), Some(r)) => (d, l, r),
            _ => return Err(FeatureError::ModelOutput("expected descriptor, logit and reliability maps".into())),
        };
        if (lh, lw) != (hc, wc) || (rh, rw) != (hc, wc) || hc * 8 != INPUT_SIZE || wc * 8 != INPUT_SIZE {
            return Err(FeatureError::ModelOutput(format!("grids {hc}x{wc}, {lh}x{lw}, {rh}x{rw}")));
        }
        let raw = RawOutputs { desc, dim, logits, reliability: rel, hc, wc };
        let dets = detect(&raw, self.config.detection_threshold, self.config.top_k, nw, nh);
        drop(outputs);
        drop(session);
        let mut keypoints = Vec::with_capacity(dets.len());
        let mut flat = Vec::with_capacity(dets.len() * dim);
        for d in dets {
            keypoints.push(Keypoint {
                x: d.x / scale,
                y: d.y / scale,
                size: 8.0 / scale,
                angle: -1.0,
                response: d.score,
                octave: 0,
            });
            flat.extend_from_slice(&d.desc);
        }
        Ok(Features { kind: FeatureKind::XFeat, keypoints, descriptors: Descriptors::Float(flat, dim) })
    }
}
