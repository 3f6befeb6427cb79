//! Typed errors for pose estimation and triangulation.
//!
//! The estimators never return a confident pose on bad data: too few
//! correspondences, too few inliers and degenerate geometry (collinear or
//! coincident points) are reported as [`PoseError`] variants, and
//! triangulation failures (cheirality, parallax, error bounds) as
//! [`TriangulationError`] variants.

use thiserror::Error;

/// Why a degenerate configuration was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Degeneracy {
    /// All (inlier) world points coincide (or there are fewer than three distinct points).
    CoincidentPoints,
    /// All (inlier) world points lie on (or very near) a single line; the pose is then
    /// free to rotate about that line (thesis Ch. 4: P3P needs three non-collinear points).
    CollinearPoints,
    /// The normal equations of the pose refinement are (numerically) singular.
    IllConditioned,
}

impl std::fmt::Display for Degeneracy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Degeneracy::CoincidentPoints => f.write_str("coincident world points"),
            Degeneracy::CollinearPoints => f.write_str("collinear world points"),
            Degeneracy::IllConditioned => f.write_str("ill-conditioned normal equations"),
        }
    }
}

/// Errors of absolute pose estimation ([`crate::estimate_pose`], [`crate::refine_pose`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PoseError {
    /// Fewer correspondences than the minimal solver (3) or `min_inliers` requires.
    #[error("too few correspondences: got {got}, need at least {need}")]
    TooFewCorrespondences {
        /// Number of correspondences supplied.
        got: usize,
        /// Number required.
        need: usize,
    },
    /// RANSAC found a model but it is supported by fewer than `min_inliers` observations.
    #[error("too few inliers: found {found}, need at least {need}")]
    TooFewInliers {
        /// Inliers of the best model.
        found: usize,
        /// Required minimum (`RansacOptions::min_inliers`, at least 3).
        need: usize,
    },
    /// The data (or the inlier set) is geometrically degenerate.
    #[error("degenerate geometry: {0}")]
    Degenerate(Degeneracy),
    /// An observation references a camera that does not exist.
    #[error("observation {index} references camera {camera}, but only {num_cameras} cameras exist")]
    InvalidCamera {
        /// Observation index.
        index: usize,
        /// Camera index referenced.
        camera: usize,
        /// Number of cameras supplied.
        num_cameras: usize,
    },
    /// An observation is not usable (non-finite values, or a pinhole bearing with `z <= 0`).
    #[error("observation {index} is invalid: {reason}")]
    InvalidObservation {
        /// Observation index.
        index: usize,
        /// Human readable reason.
        reason: &'static str,
    },
    /// An option is out of range (threshold <= 0, confidence outside (0, 1), ...).
    #[error("invalid option: {0}")]
    InvalidOptions(&'static str),
    /// No minimal sample produced a pose (e.g. all samples degenerate).
    #[error("no pose hypothesis could be generated")]
    NoModel,
}

/// Errors of [`crate::triangulate()`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TriangulationError {
    /// Fewer than two views.
    #[error("too few views: got {0}, need at least 2")]
    TooFewViews(usize),
    /// Non-finite input.
    #[error("view {0} has a non-finite pose or bearing")]
    InvalidInput(usize),
    /// Rays are (nearly) parallel: the triangulation angle is below the minimum.
    #[error("insufficient parallax: {parallax_deg:.4} deg < {min_deg} deg")]
    InsufficientParallax {
        /// Largest pairwise ray angle (degrees).
        parallax_deg: f64,
        /// Required minimum (degrees).
        min_deg: f64,
    },
    /// The point lies behind (or on the principal plane of) one of the cameras.
    #[error("point is behind camera of view {0}")]
    BehindCamera(usize),
    /// The angular error of one view exceeds the allowed maximum.
    #[error("angular error {error_rad:.3e} rad in view {view} exceeds {max_rad:.3e} rad")]
    LargeError {
        /// View index with the largest error.
        view: usize,
        /// Its angular error (radians).
        error_rad: f64,
        /// Allowed maximum (radians).
        max_rad: f64,
    },
}
