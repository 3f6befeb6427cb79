//! Local features, matching, anchor serialization and global retrieval for
//! SIM image-based localization (thesis Ch. 4 SSL, Eq. 4.2 anchor
//! `A = (X^{c_r}, d^r, T^{m_r}_{c_r})` and Eq. 4.3/4.4 localization; Ch. 5 MSL).
//!
//! * [`decode`] — JPEG/PNG bytes to grey/BGR `Mat` under a pixel budget.
//! * [`FeatureExtractor`] with [`OrbExtractor`], [`SiftExtractor`] (RootSIFT) and
//!   [`XFeatExtractor`] (ONNX Runtime).
//! * [`matching`] — brute-force Hamming / L2 with Lowe ratio and mutual check;
//!   [`lighterglue`] — the learned LighterGlue matcher for XFeat (ONNX Runtime).
//! * [`blob`] — versioned binary encoding of an anchor's features (`bytea`).
//! * [`vlad`] / [`retrieval`] — VLAD global descriptors over a site vocabulary,
//!   a vocabulary-free hashed bag-of-words fallback, cosine ranking.
//!
//! Keypoints are in distorted pixels; undistortion belongs to the caller's camera model.

pub mod blob;
pub mod decode;
pub mod error;
pub mod lighterglue;
pub mod matching;
mod opencv_features;
pub mod retrieval;
mod types;
pub mod vlad;
pub mod xfeat;
mod xfeat_post;

pub use blob::{AnchorFeatures, DescriptorEncoding};
pub use decode::{ColorMode, DEFAULT_MAX_PIXELS, ImageFormat, decode, probe};
pub use error::{BlobError, DecodeError, FeatureError};
pub use lighterglue::{GlueInput, LighterGlue};
pub use matching::{HammingKernel, Match, MatchOptions, match_descriptors, match_descriptors_with};
pub use opencv_features::{OrbConfig, OrbExtractor, SiftConfig, SiftExtractor, normalize_sift};
pub use retrieval::{GlobalDescriptor, GlobalEncoder, HashedBow, Retrieval};
pub use types::{Descriptors, FeatureExtractor, FeatureKind, Features, Keypoint};
pub use vlad::Vocabulary;
pub use xfeat::{XFeatConfig, XFeatExtractor};
