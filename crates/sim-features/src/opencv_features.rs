//! OpenCV-backed extractors: ORB (Rublee et al., "ORB: an efficient
//! alternative to SIFT or SURF", ICCV 2011) and SIFT (Lowe, "Distinctive image
//! features from scale-invariant keypoints", IJCV 2004) with optional
//! RootSIFT (Arandjelovic & Zisserman, "Three things everyone should know to
//! improve object retrieval", CVPR 2012: L1-normalise, then square root, so
//! that Euclidean distance compares the Hellinger kernel).
//!
//! A detector object is created per call: OpenCV's `Feature2D` is stateful
//! (`&mut self`) while [`FeatureExtractor`] is shared by reference across
//! threads, and creation costs microseconds.

use crate::error::FeatureError;
use crate::types::{Descriptors, FeatureExtractor, FeatureKind, Features, Keypoint, check_grey};
use opencv::core::{CV_8U, CV_32F, Mat, MatTraitConst, Size, Vector, no_array};
use opencv::features2d::{ORB, ORB_ScoreType, SIFT};
use opencv::imgproc;
use opencv::prelude::*;

/// ORB parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbConfig {
    /// Maximum number of features.
    pub n_features: i32,
    /// Pyramid decimation ratio.
    pub scale_factor: f32,
    /// Pyramid levels.
    pub n_levels: i32,
    /// FAST threshold (lower finds more corners on low-texture scenes).
    pub fast_threshold: i32,
    /// Border where no features are detected (>= patch size).
    pub edge_threshold: i32,
}

impl Default for OrbConfig {
    fn default() -> Self {
        Self { n_features: 2500, scale_factor: 1.2, n_levels: 8, fast_threshold: 12, edge_threshold: 31 }
    }
}

/// ORB extractor (binary 256-bit descriptors, Hamming distance).
#[derive(Debug, Clone, Default)]
pub struct OrbExtractor {
    /// Parameters.
    pub config: OrbConfig,
}

impl OrbExtractor {
    /// An extractor with `config`.
    pub fn new(config: OrbConfig) -> Self {
        Self { config }
    }
}

fn keypoints_from(kps: &Vector<opencv::core::KeyPoint>) -> Vec<Keypoint> {
    kps.iter()
        .map(|k| {
            let p = k.pt();
            Keypoint { x: p.x, y: p.y, size: k.size(), angle: k.angle(), response: k.response(), octave: k.octave() }
        })
        .collect()
}

fn check_rows(desc: &Mat, n: usize, cols: i32, depth: i32) -> Result<(), FeatureError> {
    if n == 0 {
        return Ok(());
    }
    if desc.rows() as usize != n || desc.cols() != cols || desc.depth() != depth || !desc.is_continuous() {
        return Err(FeatureError::ModelOutput(format!(
            "descriptor matrix {}x{} depth {} for {n} keypoints",
            desc.rows(),
            desc.cols(),
            desc.depth()
        )));
    }
    Ok(())
}

impl FeatureExtractor for OrbExtractor {
    fn kind(&self) -> FeatureKind {
        FeatureKind::Orb
    }

    fn extract(&self, grey: &Mat) -> Result<Features, FeatureError> {
        check_grey(grey)?;
        let c = &self.config;
        let mut orb = ORB::create(
            c.n_features,
            c.scale_factor,
            c.n_levels,
            c.edge_threshold,
            0,
            2,
            ORB_ScoreType::HARRIS_SCORE,
            31,
            c.fast_threshold,
        )?;
        let mut kps = Vector::new();
        let mut desc = Mat::default();
        orb.detect_and_compute(grey, &no_array(), &mut kps, &mut desc, false)?;
        let keypoints = keypoints_from(&kps);
        check_rows(&desc, keypoints.len(), 32, CV_8U)?;
        let bytes: &[u8] = if keypoints.is_empty() { &[] } else { desc.data_bytes()? };
        let descriptors = bytes
            .chunks_exact(32)
            .map(|r| {
                let mut d = [0u8; 32];
                d.copy_from_slice(r);
                d
            })
            .collect();
        Ok(Features { kind: FeatureKind::Orb, keypoints, descriptors: Descriptors::Binary(descriptors) })
    }
}

/// Default [`SiftConfig::upsample`] (chosen on the TUM bench, BENCHMARKS.md).
pub const UPSAMPLE: f64 = 1.5;

/// SIFT parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiftConfig {
    /// Maximum number of features (0 = all).
    pub n_features: i32,
    /// Layers per octave.
    pub n_octave_layers: i32,
    /// DoG contrast threshold (Lowe: 0.03 on [0,1] images; OpenCV default 0.04).
    pub contrast_threshold: f64,
    /// Edge (principal curvature ratio) threshold.
    pub edge_threshold: f64,
    /// Base blur.
    pub sigma: f64,
    /// Apply the RootSIFT mapping.
    pub root_sift: bool,
    /// Resolution of the first scale-space octave relative to the image: 2
    /// doubles it (octave -1, Lowe 2004 §3.3, OpenCV's only mode), 1 starts
    /// at the image itself (octave 0); see [`SiftExtractor`].
    pub upsample: f64,
}

impl Default for SiftConfig {
    fn default() -> Self {
        Self {
            n_features: 2000,
            n_octave_layers: 3,
            contrast_threshold: 0.02,
            edge_threshold: 10.0,
            sigma: 1.6,
            root_sift: true,
            upsample: UPSAMPLE,
        }
    }
}

/// SIFT / RootSIFT extractor (128-d float, unit L2 norm).
///
/// OpenCV 4.6 always doubles the image first (octave -1), about three
/// quarters of the extraction time at 640x480 (BENCHMARKS.md). A smaller
/// [`SiftConfig::upsample`] `u` runs the detector on the image resized by
/// `f = u/2` (area interpolation), so OpenCV's internal doubling builds the
/// first octave at `u` times the image resolution. Pixel centres stay
/// consistent (`x_s = (x + 1/2) f - 1/2` down, `x_d = 2 x_s + 1/2` up): with
/// OpenCV's reported `x' = x_d / 2`, keypoints map back by
/// `x = (2 x' + 1/2) / (2 f) - 1/2` and sizes by `1/f`. At `u = 1` the grid is
/// the image's own and lacks only frequencies above a quarter of the sampling
/// rate, which the octave base blur `sigma = 1.6` removes anyway (Gaussian
/// response `exp(-2 pi^2 sigma^2 f^2) = 0.04` at 0.25 cycles/px): octaves >= 0
/// of the full image without the doubled one. (OpenCV's own doubled-octave
/// positions are a quarter pixel off: it reports `x_d / 2` for the doubled
/// pixel centred at `x_d / 2 - 1/4`; the mapping here has no such shift,
/// `tests/real_data.rs` measures both.)
#[derive(Debug, Clone, Default)]
pub struct SiftExtractor {
    /// Parameters.
    pub config: SiftConfig,
}

impl SiftExtractor {
    /// An extractor with `config`.
    pub fn new(config: SiftConfig) -> Self {
        Self { config }
    }
}

/// Normalises one descriptor in place: RootSIFT (L1 then sqrt) or plain L2.
pub fn normalize_sift(d: &mut [f32], root: bool) {
    if root {
        let l1: f32 = d.iter().map(|v| v.abs()).sum();
        let inv = if l1 > 0.0 { 1.0 / l1 } else { 0.0 };
        d.iter_mut().for_each(|v| *v = (v.abs() * inv).sqrt());
    } else {
        let l2 = d.iter().map(|v| v * v).sum::<f32>().sqrt();
        let inv = if l2 > 0.0 { 1.0 / l2 } else { 0.0 };
        d.iter_mut().for_each(|v| *v *= inv);
    }
}

impl FeatureExtractor for SiftExtractor {
    fn kind(&self) -> FeatureKind {
        if self.config.root_sift { FeatureKind::RootSift } else { FeatureKind::Sift }
    }

    fn extract(&self, grey: &Mat) -> Result<Features, FeatureError> {
        check_grey(grey)?;
        let c = &self.config;
        let mut sift = SIFT::create(c.n_features, c.n_octave_layers, c.contrast_threshold, c.edge_threshold, c.sigma)?;
        let mut kps = Vector::new();
        let mut desc = Mat::default();
        let (w, h) = (grey.cols(), grey.rows());
        let f = c.upsample / 2.0;
        let small = (f > 0.0 && f < 1.0 && w >= 32 && h >= 32).then(|| {
            Size::new(((f64::from(w) * f).round() as i32).max(16), ((f64::from(h) * f).round() as i32).max(16))
        });
        if let Some(size) = small {
            let mut img = Mat::default();
            imgproc::resize(grey, &mut img, size, 0.0, 0.0, imgproc::INTER_AREA)?;
            sift.detect_and_compute(&img, &no_array(), &mut kps, &mut desc, false)?;
        } else {
            sift.detect_and_compute(grey, &no_array(), &mut kps, &mut desc, false)?;
        }
        let mut keypoints = keypoints_from(&kps);
        if let Some(size) = small {
            // Reported positions -> this image (the actual, rounded scale per axis).
            let (fx, fy) = (size.width as f32 / w as f32, size.height as f32 / h as f32);
            for k in &mut keypoints {
                k.x = (2.0 * k.x + 0.5) / (2.0 * fx) - 0.5;
                k.y = (2.0 * k.y + 0.5) / (2.0 * fy) - 0.5;
                k.size /= fx;
            }
        }
        check_rows(&desc, keypoints.len(), 128, CV_32F)?;
        let mut data: Vec<f32> = if keypoints.is_empty() { Vec::new() } else { desc.data_typed::<f32>()?.to_vec() };
        data.chunks_exact_mut(128).for_each(|d| normalize_sift(d, c.root_sift));
        Ok(Features { kind: self.kind(), keypoints, descriptors: Descriptors::Float(data, 128) })
    }
}
