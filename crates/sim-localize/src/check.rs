//! Self-checks of a localized pose (issue 16): are the given intrinsics the
//! ones the correspondences support?
//!
//! With a wrong focal length a mostly planar scene still fits well (focal
//! length and distance trade off), so inliers and RMS alone cannot see it.
//! [`sim_pose::estimate_focal`] refines the pose jointly with a focal scale;
//! a scale off by more than [`FOCAL_TOLERANCE`] and three sigma makes the
//! answer [`crate::Failure::IntrinsicsMismatch`]; a scale whose three sigma
//! cannot tell a [`FOCAL_OBSERVABLE`] error lowers the confidence and says so.

use sim_pose::{Camera, ErrorModel, FocalOptions, Observation, PoseEstimate, RansacOptions, estimate_focal_sweep};

/// Relative focal error above which (and above three sigma) the given
/// intrinsics are refused.
pub const FOCAL_TOLERANCE: f64 = 0.08;
/// The relative focal error a scene must be able to reveal for the check to count.
pub const FOCAL_OBSERVABLE: f64 = 0.15;
/// Confidence of a localized pose whose focal length could not be checked.
pub const UNCHECKED_CONFIDENCE: f64 = 0.5;

/// What the correspondences say about the focal length of the query cameras.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FocalCheck {
    /// `fx` of the first query camera, as given.
    pub given_px: f64,
    /// `fx` the correspondences support.
    pub estimated_px: f64,
    /// One-sigma of `estimated_px`.
    pub sd_px: f64,
    /// Whether a [`FOCAL_OBSERVABLE`] error would stand out.
    pub observable: bool,
    /// The given focal length is refused.
    pub mismatch: bool,
}

impl FocalCheck {
    /// The relative error of the given focal length, `given / estimated − 1`.
    pub fn relative_error(&self) -> f64 {
        self.given_px / self.estimated_px - 1.0
    }
}

/// RANSAC iterations per start of the focal sweep (at the right scale most
/// matches are inliers: 100 samples miss an all-inlier one with p < 1e-10 at
/// a 60 % inlier ratio; starts at wrong scales stop here).
const SWEEP_ITERATIONS: usize = 100;

/// The focal check of a pose estimated over `obs` with `cameras` (with
/// `ransac`'s threshold and minimum inliers); `None` for spherical cameras
/// or when there are too few inliers to fit.
pub fn focal(
    cameras: &[Camera],
    obs: &[Observation],
    est: &PoseEstimate,
    ransac: &RansacOptions,
) -> Option<FocalCheck> {
    let ErrorModel::Pinhole { fx, .. } = cameras.first()?.model else { return None };
    let opts = FocalOptions { threshold: ransac.threshold, ..Default::default() };
    let sweep = RansacOptions { max_iterations: SWEEP_ITERATIONS, ..*ransac };
    let fe = match estimate_focal_sweep(cameras, obs, &est.rig_from_world, &est.inliers, &sweep, &opts) {
        Ok(fe) => fe,
        Err(e) => {
            tracing::debug!(error = %e, "focal check skipped");
            return None;
        }
    };
    let estimated_px = fx * fe.scale;
    Some(FocalCheck {
        given_px: fx,
        estimated_px,
        sd_px: if fe.log_sd.is_finite() { estimated_px * fe.log_sd } else { f64::INFINITY },
        observable: fe.observable(FOCAL_OBSERVABLE),
        mismatch: fe.mismatch(FOCAL_TOLERANCE),
    })
}
