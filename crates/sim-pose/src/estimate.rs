//! Robust rig pose from 2D–3D correspondences: LO-RANSAC + LM refinement.
//!
//! This is the "P3P RANSAC" localisation of thesis Ch. 4 (SSL, Eq. 4.1) and
//! its multi-image generalisation of Ch. 5 (MSL, Eq. 5.2-5.3): all
//! observations of all cameras vote for one rig pose `T_r_w`.
//! * If every used camera shares one optical centre (cubemap faces of a
//!   panorama, a single camera) the minimal solver is Lambda Twist [`crate::p3p()`]
//!   on bearings rotated into the rig frame, sampling across all cameras at once.
//! * Otherwise (a true rig) it is the generalized P3P [`crate::gp3p()`].
//!
//! Models are scored with the per-camera [`crate::ErrorModel`] (threshold in
//! pixels for pinhole cameras, radians for spherical ones), locally optimised
//! with a few LM steps ([`crate::refine`]), and the best one is refined with a
//! Huber loss on its inliers. Degenerate data are reported as errors.

use crate::camera::{Camera, Observation, camera_from_world, validate};
use crate::error::{Degeneracy, PoseError};
use crate::ransac::{Estimator, RansacConfig, lo_ransac};
use crate::refine::{RefineOptions, RobustLoss, refine_indices, require_covariance};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Unit, Vector3};

/// Options of [`estimate_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacOptions {
    /// Inlier threshold: pixels for [`crate::ErrorModel::Pinhole`] cameras, radians
    /// for [`crate::ErrorModel::Spherical`] ones (each camera in its own units).
    pub threshold: f64,
    /// RANSAC confidence in (0, 1) for the adaptive iteration count.
    pub confidence: f64,
    /// Maximum number of RANSAC iterations.
    pub max_iterations: usize,
    /// Minimum number of inliers for the pose to be accepted (at least 4 is enforced).
    pub min_inliers: usize,
    /// Random seed (the result is deterministic for a given seed).
    pub seed: u64,
    /// Run the final robust LM refinement on the inliers.
    pub refine: bool,
}

impl Default for RansacOptions {
    fn default() -> Self {
        Self { threshold: 2.0, confidence: 0.999, max_iterations: 10_000, min_inliers: 12, seed: 0, refine: true }
    }
}

/// Result of [`estimate_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEstimate {
    /// Estimated rig-from-world pose `T_r_w`.
    pub rig_from_world: Isometry3<f64>,
    /// Inlier mask over the observations.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// RMS error over the inliers (pixels / radians per camera model).
    pub rms_error: f64,
    /// RANSAC iterations used.
    pub iterations: usize,
    /// Soft verdict: `true` if the inlier geometry is weak (nearly collinear points
    /// or a poorly conditioned covariance). Hard degeneracies are errors instead.
    pub degenerate: bool,
    /// Pose covariance (left perturbation `δ = (v, ω)`, see [`crate::refine::RefineResult`]).
    pub covariance: Matrix6<f64>,
}

/// Result of the point-configuration check.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spread {
    /// `true` if the points are collinear up to a few stray points / noise.
    weak: bool,
}

/// Line tolerance (fraction of the point-set extent) for the hard check.
const LINE_TOL_HARD: f64 = 1e-3;
/// Line tolerance for the soft verdict.
const LINE_TOL_SOFT: f64 = 2e-2;
/// At least this many points must lie off the dominant line (hard).
const MIN_OFF_LINE_HARD: usize = 3;
/// Fewer than `max(this, n/10)` points off the dominant line makes the verdict "weak".
const MIN_OFF_LINE_SOFT: usize = 6;

/// Largest number of points within `tol` of a line through two of the points,
/// searched over all pairs (small sets) or 64 seeded random pairs.
fn dominant_line_support(pts: &[Vector3<f64>], tol: f64) -> usize {
    let n = pts.len();
    let support = |i: usize, j: usize| -> usize {
        let d = pts[j] - pts[i];
        let len = d.norm();
        if len <= tol {
            return 0;
        }
        let u = d / len;
        pts.iter().filter(|p| (*p - pts[i] - u * u.dot(&(*p - pts[i]))).norm() <= tol).count()
    };
    let mut best = 0;
    if n <= 12 {
        for i in 0..n {
            for j in i + 1..n {
                best = best.max(support(i, j));
            }
        }
    } else {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed_11e5);
        for _ in 0..64 {
            let i = rng.random_range(0..n);
            let j = rng.random_range(0..n);
            if i != j {
                best = best.max(support(i, j));
            }
        }
    }
    best
}

/// Classifies a point configuration. `Err(CoincidentPoints)` if all points
/// coincide; `Err(CollinearPoints)` if fewer than [`MIN_OFF_LINE_HARD`] points lie
/// off the dominant line (a line plus one or two strays — typically outliers —
/// fixes the rotation about the line only through those strays); `Ok` with a soft
/// "weak" flag for nearly collinear configurations.
pub(crate) fn point_spread<'a>(points: impl Iterator<Item = &'a Point3<f64>>) -> Result<Spread, PoseError> {
    let pts: Vec<Vector3<f64>> = points.map(|p| p.coords).collect();
    if pts.is_empty() {
        return Err(PoseError::Degenerate(Degeneracy::CoincidentPoints));
    }
    let n = pts.len();
    let mean = pts.iter().fold(Vector3::zeros(), |a, p| a + p) / n as f64;
    let extent = pts.iter().fold(0.0f64, |m, p| m.max((p - mean).norm()));
    if extent <= 1e-9 * mean.norm().max(1.0) {
        return Err(PoseError::Degenerate(Degeneracy::CoincidentPoints));
    }
    if n - dominant_line_support(&pts, LINE_TOL_HARD * extent) < MIN_OFF_LINE_HARD {
        return Err(PoseError::Degenerate(Degeneracy::CollinearPoints));
    }
    let weak = n - dominant_line_support(&pts, LINE_TOL_SOFT * extent) < MIN_OFF_LINE_SOFT.max(n / 10);
    Ok(Spread { weak })
}

/// The RANSAC problem: observations with bearings pre-rotated into the rig frame.
struct PoseProblem<'a> {
    cameras: &'a [Camera],
    observations: &'a [Observation],
    /// Common optical centre (rig frame) if the used cameras are central.
    centre: Option<Vector3<f64>>,
    origins: Vec<Point3<f64>>,
    directions: Vec<Unit<Vector3<f64>>>,
    lo_options: RefineOptions,
}

impl Estimator for PoseProblem<'_> {
    type Model = Isometry3<f64>;

    fn sample_size(&self) -> usize {
        3
    }

    fn num_data(&self) -> usize {
        self.observations.len()
    }

    fn is_sample_degenerate(&self, s: &[usize]) -> bool {
        let x = |i: usize| self.observations[s[i]].point.coords;
        let (e1, e2) = (x(1) - x(0), x(2) - x(0));
        let e3 = x(2) - x(1);
        let max_edge2 = e1.norm_squared().max(e2.norm_squared()).max(e3.norm_squared());
        // Twice the triangle area vs. the squared longest edge: rejects near-collinear
        // and coincident samples (sin of the smallest angle below ~1e-4).
        e1.cross(&e2).norm() <= 1e-4 * max_edge2 || max_edge2 == 0.0
    }

    fn minimal_solve(&self, s: &[usize], models: &mut Vec<Isometry3<f64>>) {
        let pts = [s[0], s[1], s[2]].map(|i| self.observations[i].point);
        let dirs = [s[0], s[1], s[2]].map(|i| self.directions[i]);
        match self.centre {
            Some(c) => {
                crate::p3p::p3p_into(&dirs, &pts, models);
                let shift = Translation3::from(c);
                for m in models.iter_mut() {
                    *m = shift * *m;
                }
            }
            None => {
                let origins = [s[0], s[1], s[2]].map(|i| self.origins[i]);
                crate::gp3p::gp3p_into(&origins, &dirs, &pts, models);
            }
        }
    }

    fn errors(&self, model: &Isometry3<f64>, out: &mut [f64]) {
        let cw: Vec<_> = camera_from_world(self.cameras, model)
            .into_iter()
            .map(|t| (t.rotation.to_rotation_matrix().into_inner(), t.translation.vector))
            .collect();
        for (o, e) in self.observations.iter().zip(out.iter_mut()) {
            let (r, t) = &cw[o.camera];
            let p = r * o.point.coords + t;
            *e = self.cameras[o.camera].model.error(&o.bearing, &p);
        }
    }

    fn local_optimize(&self, model: &Isometry3<f64>, inliers: &[usize]) -> Option<Isometry3<f64>> {
        refine_indices(self.cameras, self.observations, inliers, model, &self.lo_options).ok().map(|r| r.rig_from_world)
    }
}

/// Whether all cameras referenced by `observations` share one optical centre;
/// returns that centre in the rig frame.
fn common_centre(cameras: &[Camera], observations: &[Observation]) -> Option<Vector3<f64>> {
    let mut used = vec![false; cameras.len()];
    for o in observations {
        used[o.camera] = true;
    }
    let mut centres = cameras.iter().zip(&used).filter(|(_, u)| **u).map(|(c, _)| c.rig_from_camera.translation.vector);
    let first = centres.next()?;
    let tol = 1e-9 * (1.0 + first.norm());
    centres.all(|c| (c - first).norm() <= tol).then_some(first)
}

/// Estimates the rig-from-world pose from 2D–3D observations of one or more cameras.
///
/// Errors: [`PoseError::TooFewCorrespondences`] (fewer than `max(4, min_inliers)`
/// observations — three points admit up to four poses, thesis Ch. 4),
/// [`PoseError::Degenerate`] (coincident / collinear points overall or among the
/// inliers, singular normal equations), [`PoseError::TooFewInliers`],
/// [`PoseError::NoModel`], and validation errors.
pub fn estimate_pose(
    cameras: &[Camera],
    observations: &[Observation],
    options: &RansacOptions,
) -> Result<PoseEstimate, PoseError> {
    if !(options.threshold > 0.0 && options.threshold.is_finite()) {
        return Err(PoseError::InvalidOptions("threshold must be positive and finite"));
    }
    if !(options.confidence > 0.0 && options.confidence < 1.0) {
        return Err(PoseError::InvalidOptions("confidence must be in (0, 1)"));
    }
    if options.max_iterations == 0 {
        return Err(PoseError::InvalidOptions("max_iterations must be at least 1"));
    }
    let need = options.min_inliers.max(4);
    if observations.len() < need {
        return Err(PoseError::TooFewCorrespondences { got: observations.len(), need });
    }
    validate(cameras, observations)?;
    point_spread(observations.iter().map(|o| &o.point))?;

    let centre = common_centre(cameras, observations);
    let problem = PoseProblem {
        cameras,
        observations,
        centre,
        origins: observations
            .iter()
            .map(|o| Point3::from(cameras[o.camera].rig_from_camera.translation.vector))
            .collect(),
        directions: observations.iter().map(|o| cameras[o.camera].rig_from_camera.rotation * o.bearing).collect(),
        lo_options: RefineOptions { max_iterations: 5, ..RefineOptions::default() },
    };
    let cfg = RansacConfig {
        threshold: options.threshold,
        confidence: options.confidence,
        max_iterations: options.max_iterations,
        seed: options.seed,
        ..RansacConfig::default()
    };
    let best = lo_ransac(&problem, &cfg).ok_or(PoseError::NoModel)?;
    if best.num_inliers < need {
        return Err(PoseError::TooFewInliers { found: best.num_inliers, need });
    }

    let mut pose = best.model;
    let mut inliers = best.inliers;
    let t2 = options.threshold * options.threshold;
    let mut errors = vec![0.0; observations.len()];
    if options.refine {
        let idx: Vec<usize> = (0..inliers.len()).filter(|&i| inliers[i]).collect();
        let ropts = RefineOptions { loss: RobustLoss::Huber(options.threshold), ..RefineOptions::default() };
        if let Ok(r) = refine_indices(cameras, observations, &idx, &pose, &ropts) {
            problem.errors(&r.rig_from_world, &mut errors);
            let score: f64 = errors.iter().map(|e| (e * e).min(t2)).sum();
            if score <= best.score * (1.0 + 1e-9) {
                pose = r.rig_from_world;
                inliers = errors.iter().map(|e| e * e < t2).collect();
            }
        }
    }
    let idx: Vec<usize> = (0..inliers.len()).filter(|&i| inliers[i]).collect();
    if idx.len() < need {
        return Err(PoseError::TooFewInliers { found: idx.len(), need });
    }
    let spread = point_spread(idx.iter().map(|&i| &observations[i].point))?;
    // Covariance (and final RMS) at the final pose, without moving it.
    let stats = refine_indices(
        cameras,
        observations,
        &idx,
        &pose,
        &RefineOptions { max_iterations: 0, ..RefineOptions::default() },
    )?;
    let covariance = require_covariance(&stats)?;
    let scene = idx
        .iter()
        .map(|&i| (observations[i].point.coords - pose.inverse().translation.vector).norm())
        .fold(0.0, f64::max)
        .max(1e-9);
    let weak_cov = covariance_is_weak(&covariance, scene);
    Ok(PoseEstimate {
        rig_from_world: pose,
        num_inliers: idx.len(),
        inliers,
        rms_error: stats.rms_error,
        iterations: best.iterations,
        degenerate: spread.weak || weak_cov,
        covariance,
    })
}

/// Flags covariances whose rotational or (scene-normalised) translational
/// standard deviation exceeds ~5.7° / 10 % of the scene depth.
fn covariance_is_weak(cov: &Matrix6<f64>, scene: f64) -> bool {
    let t_sd = (cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)]).sqrt() / scene;
    let r_sd = (cov[(3, 3)] + cov[(4, 4)] + cov[(5, 5)]).sqrt();
    !(t_sd < 0.1 && r_sd < 0.1)
}
