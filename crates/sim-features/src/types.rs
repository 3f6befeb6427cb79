//! Keypoints, descriptors and feature sets.

use crate::error::FeatureError;

/// Which detector/descriptor produced a feature set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FeatureKind {
    /// ORB, 256-bit binary (Rublee et al., ICCV 2011).
    Orb = 1,
    /// SIFT, 128-d float, L2-normalized (Lowe, IJCV 2004).
    Sift = 2,
    /// RootSIFT: Hellinger-mapped SIFT (Arandjelovic & Zisserman, CVPR 2012).
    RootSift = 3,
    /// XFeat, 64-d float, L2-normalized (Potje et al., CVPR 2024).
    XFeat = 4,
}

impl FeatureKind {
    /// Decodes the `repr(u8)` tag.
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::Orb),
            2 => Some(Self::Sift),
            3 => Some(Self::RootSift),
            4 => Some(Self::XFeat),
            _ => None,
        }
    }

    /// `true` for binary (Hamming) descriptors.
    pub fn is_binary(self) -> bool {
        matches!(self, Self::Orb)
    }

    /// Descriptor dimension (bits/8 for binary, floats otherwise).
    pub fn descriptor_dim(self) -> usize {
        match self {
            Self::Orb => 32,
            Self::Sift | Self::RootSift => 128,
            Self::XFeat => 64,
        }
    }
}

/// A detected keypoint in (distorted) image pixels; the caller undistorts it
/// with its own camera model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Keypoint {
    /// Column, pixels (pixel centres at integer coordinates, OpenCV convention).
    pub x: f32,
    /// Row, pixels.
    pub y: f32,
    /// Diameter of the meaningful neighbourhood, pixels.
    pub size: f32,
    /// Orientation in degrees \[0, 360), or -1 if not applicable.
    pub angle: f32,
    /// Detector response (larger is stronger).
    pub response: f32,
    /// Pyramid octave (OpenCV packing for SIFT).
    pub octave: i32,
}

/// Descriptors of a feature set, row `i` belongs to keypoint `i`.
#[derive(Debug, Clone, PartialEq)]
pub enum Descriptors {
    /// 256-bit binary descriptors (ORB).
    Binary(Vec<[u8; 32]>),
    /// Row-major float descriptors `(data, dim)`, `data.len() == n * dim`.
    Float(Vec<f32>, usize),
}

impl Descriptors {
    /// Number of descriptors.
    pub fn len(&self) -> usize {
        match self {
            Self::Binary(v) => v.len(),
            Self::Float(v, d) => v.len().checked_div(*d).unwrap_or(0),
        }
    }

    /// `true` if there are no descriptors.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Float dimension, or `None` for binary descriptors.
    pub fn float_dim(&self) -> Option<usize> {
        match self {
            Self::Binary(_) => None,
            Self::Float(_, d) => Some(*d),
        }
    }

    /// Row `i` of a float set.
    pub fn float_row(&self, i: usize) -> Option<&[f32]> {
        match self {
            Self::Float(v, d) => v.get(i * d..(i + 1) * d),
            Self::Binary(_) => None,
        }
    }

    /// Keeps the rows listed in `idx` (in that order); out-of-range indices are errors.
    pub fn select(&self, idx: &[usize]) -> Result<Descriptors, FeatureError> {
        let n = self.len();
        if let Some(&bad) = idx.iter().find(|&&i| i >= n) {
            return Err(FeatureError::InvalidArgument(format!("row {bad} out of {n}")));
        }
        Ok(match self {
            Self::Binary(v) => Self::Binary(idx.iter().map(|&i| v[i]).collect()),
            Self::Float(v, d) => {
                let mut out = Vec::with_capacity(idx.len() * d);
                for &i in idx {
                    out.extend_from_slice(&v[i * d..(i + 1) * d]);
                }
                Self::Float(out, *d)
            }
        })
    }

    /// Checks internal consistency (`dim > 0`, whole rows, finite values).
    pub fn validate(&self) -> Result<(), FeatureError> {
        if let Self::Float(v, d) = self {
            if *d == 0 || v.len() % d != 0 {
                return Err(FeatureError::InvalidArgument(format!("float descriptors: {} values, dim {d}", v.len())));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(FeatureError::InvalidArgument("non-finite descriptor".into()));
            }
        }
        Ok(())
    }
}

/// Keypoints and their descriptors.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    /// Producer of the set.
    pub kind: FeatureKind,
    /// Keypoints, pixels of the input image.
    pub keypoints: Vec<Keypoint>,
    /// One descriptor per keypoint.
    pub descriptors: Descriptors,
}

impl Features {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// `true` if empty.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Keeps the features listed in `idx`.
    pub fn select(&self, idx: &[usize]) -> Result<Features, FeatureError> {
        let descriptors = self.descriptors.select(idx)?;
        Ok(Features { kind: self.kind, keypoints: idx.iter().map(|&i| self.keypoints[i]).collect(), descriptors })
    }
}

/// A local feature detector + descriptor.
///
/// Implementations are `Send + Sync` so one instance can serve concurrent
/// localization requests.
pub trait FeatureExtractor: Send + Sync {
    /// The kind of features produced.
    fn kind(&self) -> FeatureKind;
    /// Detects and describes features in an 8-bit single-channel image.
    fn extract(&self, grey: &opencv::core::Mat) -> Result<Features, FeatureError>;
}

/// Validates an extractor input: non-empty `CV_8UC1`.
pub(crate) fn check_grey(img: &opencv::core::Mat) -> Result<(), FeatureError> {
    use opencv::core::{CV_8UC1, MatTraitConst};
    if img.empty() {
        return Err(FeatureError::InvalidImage("empty image".into()));
    }
    if img.typ() != CV_8UC1 {
        return Err(FeatureError::InvalidImage(format!("expected CV_8UC1, got type {}", img.typ())));
    }
    Ok(())
}
