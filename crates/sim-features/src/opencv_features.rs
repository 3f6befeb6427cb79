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
use opencv::core::{Mat, MatTraitConst, Vector, no_array, CV_32F, CV_8U};
use opencv::features2d::{ORB, ORB_ScoreType, SIFT};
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
        Self {
            n_features: 2500,
            scale_factor: 1.2,
            n_levels: 8,
            fast_threshold: 12,
            edge_threshold: 31,
        }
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
            Keypoint {
                x: p.x,
                y: p.y,
                size: k.size(),
                angle: k.angle(),
                response: k.response(),
                octave: k.octave(),
            }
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
        Ok(Features {
            kind: FeatureKind::Orb,
            keypoints,
            descriptors: Descriptors::Binary(descriptors),
        })
    }
}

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
        }
    }
}

/// SIFT / RootSIFT extractor (128-d float, unit L2 norm).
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
        if self.config.root_sift {
            FeatureKind::RootSift
        } else {
            FeatureKind::Sift
        }
    }

    fn extract(&self, grey: &Mat) -> Result<Features, FeatureError> {
        check_grey(grey)?;
        let c = &self.config;
        let mut sift = SIFT::create(
            c.n_features,
            c.n_octave_layers,
            c.contrast_threshold,
            c.edge_threshold,
            c.sigma,
        )?;
        let mut kps = Vector::new();
        let mut desc = Mat::default();
        sift.detect_and_compute(grey, &no_array(), &mut kps, &mut desc, false)?;
        let keypoints = keypoints_from(&kps);
        check_rows(&desc, keypoints.len(), 128, CV_32F)?;
        let mut data: Vec<f32> = if keypoints.is_empty() {
            Vec::new()
        } else {
            desc.data_typed::<f32>()?.to_vec()
        };
        data.chunks_exact_mut(128)
            .for_each(|d| normalize_sift(d, c.root_sift));
        Ok(Features {
            kind: self.kind(),
            keypoints,
            descriptors: Descriptors::Float(data, 128),
        })
    }
}
