//! The focal length the correspondences themselves imply (issue 16: a query
//! sent with the wrong intrinsics must not come back as a confident pose).
//!
//! The pose found with the given intrinsics is refined jointly with one
//! focal scale `s` shared by every pinhole camera (`f_true = s · f_given`,
//! principal points kept): the residual of an observation with bearing `b`
//! (computed from the given intrinsics) and a point `p` in camera
//! coordinates is `f · (s · p_xy / p_z − b_xy / b_z)`, in pixels. LM (Huber)
//! runs on `(δ, ln s)` over the inliers, the inliers are re-selected at the
//! new `(pose, s)` and the fit repeated until the set is stable. The one-sigma
//! of `ln s` comes from the covariance `σ² (JᵀWJ)⁻¹`; it is large where focal
//! length and distance trade off (a flat scene seen head-on), which
//! [`FocalEstimate::observable`] reports instead of a verdict.

use crate::camera::{Camera, ErrorModel, Observation, camera_from_world};
use crate::error::PoseError;
use crate::refine::RobustLoss;
use crate::se3::{perturb_left, skew};
use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Vector2, Vector3, Vector6};

type Mat7 = SMatrix<f64, 7, 7>;
type Vec7 = SVector<f64, 7>;

/// Options of [`estimate_focal`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FocalOptions {
    /// Inlier threshold, pixels.
    pub threshold: f64,
    /// Most re-selections of the inliers.
    pub rounds: usize,
    /// LM iterations per round.
    pub iterations: usize,
    /// Focal scale the fit starts from (the pose given must match it).
    pub initial_scale: f64,
}

impl Default for FocalOptions {
    fn default() -> Self {
        Self { threshold: 2.0, rounds: 4, iterations: 30, initial_scale: 1.0 }
    }
}

/// Focal scales [`estimate_focal_sweep`] starts from (a wrong camera mode or
/// a resized image is off by a factor, often 1.5 or 2).
pub const SWEEP_SCALES: [f64; 8] = [0.5, 0.62, 0.8, 0.9, 1.12, 1.25, 1.6, 2.0];

/// The focal scale the correspondences support.
#[derive(Debug, Clone, PartialEq)]
pub struct FocalEstimate {
    /// `f_true / f_given` (1 = the given intrinsics are right).
    pub scale: f64,
    /// One-sigma of `ln scale` (≈ relative one-sigma of the focal length).
    pub log_sd: f64,
    /// Rig-from-world pose with the estimated focal length.
    pub rig_from_world: Isometry3<f64>,
    /// Inliers at `(rig_from_world, scale)`.
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
    /// RMS error over those inliers, pixels.
    pub rms_error: f64,
}

impl FocalEstimate {
    /// Whether a relative focal error of `rel` (e.g. 0.2) would stand out at
    /// three sigma; `false` where focal length and distance trade off.
    pub fn observable(&self, rel: f64) -> bool {
        3.0 * self.log_sd < (1.0 + rel).ln()
    }

    /// Whether the given focal length is off by more than `tol` (relative)
    /// and by more than three sigma.
    pub fn mismatch(&self, tol: f64) -> bool {
        let l = self.scale.ln().abs();
        l > (1.0 + tol).ln() && l > 3.0 * self.log_sd
    }
}

/// A pinhole camera's camera-from-rig rotation, translation and focal lengths.
struct Cam {
    r: Matrix3<f64>,
    t: Vector3<f64>,
    fx: f64,
    fy: f64,
}

/// Residual (pixels) of observation `o` at camera point `p` with scale `s`,
/// and its Jacobians w.r.t. `p` and `ln s`; `None` behind the camera.
fn residual(
    c: &Cam,
    b: &Vector3<f64>,
    p: &Vector3<f64>,
    s: f64,
) -> Option<(Vector2<f64>, SMatrix<f64, 2, 3>, Vector2<f64>)> {
    if p.z <= 1e-12 * p.norm() || p.z <= 0.0 {
        return None;
    }
    let iz = 1.0 / p.z;
    let (x, y) = (p.x * iz, p.y * iz);
    let r = Vector2::new(c.fx * (s * x - b.x / b.z), c.fy * (s * y - b.y / b.z));
    let jp = SMatrix::<f64, 2, 3>::new(c.fx * iz, 0.0, -c.fx * x * iz, 0.0, c.fy * iz, -c.fy * y * iz) * s;
    let jl = Vector2::new(c.fx * s * x, c.fy * s * y);
    Some((r, jp, jl))
}

struct Problem<'a> {
    cams: Vec<Cam>,
    obs: &'a [Observation],
}

impl Problem<'_> {
    /// Per-observation error norms (pixels; ∞ behind the camera).
    fn errors(&self, pose: &Isometry3<f64>, s: f64) -> Vec<f64> {
        let (r, t) = (pose.rotation.to_rotation_matrix().into_inner(), pose.translation.vector);
        self.obs
            .iter()
            .map(|o| {
                let c = &self.cams[o.camera];
                let p = c.r * (r * o.point.coords + t) + c.t;
                residual(c, &o.bearing, &p, s).map_or(f64::INFINITY, |(e, _, _)| e.norm())
            })
            .collect()
    }

    /// Robust cost and the IRLS normal equations over `idx`, plus `Σ w |r|²`.
    fn normal(&self, idx: &[usize], pose: &Isometry3<f64>, s: f64, loss: RobustLoss) -> (f64, Mat7, Vec7, f64) {
        let (r, t) = (pose.rotation.to_rotation_matrix().into_inner(), pose.translation.vector);
        let (mut cost, mut h, mut g, mut wsq) = (0.0, Mat7::zeros(), Vec7::zeros(), 0.0);
        for &i in idx {
            let o = &self.obs[i];
            let c = &self.cams[o.camera];
            let pr = r * o.point.coords + t;
            let p = c.r * pr + c.t;
            let Some((res, jp, jl)) = residual(c, &o.bearing, &p, s) else {
                return (f64::INFINITY, h, g, wsq);
            };
            let sq = res.norm_squared();
            let (rho, w) = loss.evaluate(sq);
            cost += 0.5 * rho;
            // dp/dδ = R_c_r [I | −[p_r]×] (left perturbation, as in `refine`).
            let jr = jp * c.r;
            let jw = -jr * skew(&pr);
            let mut j = SMatrix::<f64, 2, 7>::zeros();
            j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jr);
            j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jw);
            j.fixed_view_mut::<2, 1>(0, 6).copy_from(&jl);
            h += j.transpose() * j * w;
            g += j.transpose() * res * w;
            wsq += w * sq;
        }
        (cost, h, g, wsq)
    }

    /// LM on `(δ, ln s)` over `idx`.
    fn fit(&self, idx: &[usize], pose: Isometry3<f64>, s: f64, opts: &FocalOptions) -> (Isometry3<f64>, f64) {
        let loss = RobustLoss::Huber(opts.threshold);
        let (mut pose, mut s) = (pose, s);
        let (mut cost, mut h, mut g, _) = self.normal(idx, &pose, s, loss);
        let mut lambda = 1e-4;
        for _ in 0..opts.iterations {
            let mut damped = h;
            for i in 0..7 {
                damped[(i, i)] += lambda * h[(i, i)].max(1e-12);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let d = -chol.solve(&g);
            let delta = Vector6::new(d[0], d[1], d[2], d[3], d[4], d[5]);
            let (cp, cs) = (perturb_left(&pose, &delta), s * d[6].clamp(-0.5, 0.5).exp());
            let (c2, h2, g2, _) = self.normal(idx, &cp, cs, loss);
            if c2.is_finite() && c2 < cost {
                let rel = (cost - c2) / cost.max(1e-300);
                (pose, s, cost, h, g) = (cp, cs, c2, h2, g2);
                lambda = (lambda * 0.1).max(1e-12);
                if rel < 1e-10 {
                    break;
                }
            } else {
                lambda *= 10.0;
                if lambda > 1e10 {
                    break;
                }
            }
        }
        (pose, s)
    }
}

/// Estimates the focal scale of the pinhole cameras from `observations`,
/// starting at `initial` (the pose found with the given intrinsics) and its
/// `inliers`. Errors: a spherical camera, fewer than 8 inliers. Singular
/// normal equations give an infinite [`FocalEstimate::log_sd`].
pub fn estimate_focal(
    cameras: &[Camera],
    observations: &[Observation],
    initial: &Isometry3<f64>,
    inliers: &[bool],
    opts: &FocalOptions,
) -> Result<FocalEstimate, PoseError> {
    crate::camera::validate(cameras, observations)?;
    if inliers.len() != observations.len() {
        return Err(PoseError::InvalidOptions("inlier mask length differs from observation count"));
    }
    let mut cams = Vec::with_capacity(cameras.len());
    for (c, cw) in cameras.iter().zip(camera_from_world(cameras, &Isometry3::identity())) {
        let ErrorModel::Pinhole { fx, fy } = c.model else {
            return Err(PoseError::InvalidOptions("focal estimation needs pinhole cameras"));
        };
        cams.push(Cam { r: cw.rotation.to_rotation_matrix().into_inner(), t: cw.translation.vector, fx, fy });
    }
    let pb = Problem { cams, obs: observations };
    let mut idx: Vec<usize> = (0..inliers.len()).filter(|&i| inliers[i]).collect();
    const MIN: usize = 8;
    if idx.len() < MIN {
        return Err(PoseError::TooFewInliers { found: idx.len(), need: MIN });
    }
    let (mut pose, mut s) = (*initial, opts.initial_scale);
    let t = opts.threshold;
    for _ in 0..opts.rounds.max(1) {
        (pose, s) = pb.fit(&idx, pose, s, opts);
        let next: Vec<usize> =
            pb.errors(&pose, s).iter().enumerate().filter(|(_, e)| **e < t).map(|(i, _)| i).collect();
        if next.len() < MIN {
            break;
        }
        let same = next == idx;
        idx = next;
        if same {
            break;
        }
    }
    let (_, h, _, wsq) = pb.normal(&idx, &pose, s, RobustLoss::Huber(t));
    let m = 2 * idx.len();
    let cov = h.cholesky().map(|c| c.inverse() * (wsq / (m.saturating_sub(7).max(1)) as f64));
    // Singular normal equations: the focal length is not determined at all.
    let log_sd = cov.map(|c| c[(6, 6)].sqrt()).filter(|v| v.is_finite()).unwrap_or(f64::INFINITY);
    let errors = pb.errors(&pose, s);
    let inl: Vec<bool> = errors.iter().map(|e| *e < t).collect();
    let n = inl.iter().filter(|b| **b).count();
    let rms = (errors.iter().zip(&inl).filter(|(_, b)| **b).map(|(e, _)| e * e).sum::<f64>() / n.max(1) as f64).sqrt();
    Ok(FocalEstimate { scale: s, log_sd, rig_from_world: pose, inliers: inl, num_inliers: n, rms_error: rms })
}

/// [`estimate_focal`] from several starts, since a pose found with a wrong
/// focal length can hold the joint fit in a local minimum: from `initial`
/// (the pose with the given focal length and its `inliers`) and from a
/// RANSAC pose at every scale of [`SWEEP_SCALES`] (the bearings re-scaled
/// as that focal length would give them). The fit with the most inliers
/// wins (ties: the smaller RMS).
pub fn estimate_focal_sweep(
    cameras: &[Camera],
    observations: &[Observation],
    initial: &Isometry3<f64>,
    inliers: &[bool],
    ransac: &crate::RansacOptions,
    opts: &FocalOptions,
) -> Result<FocalEstimate, PoseError> {
    let mut best = estimate_focal(cameras, observations, initial, inliers, opts)?;
    let mut refit = false;
    for s0 in SWEEP_SCALES {
        let cams: Vec<Camera> = cameras
            .iter()
            .map(|c| match c.model {
                ErrorModel::Pinhole { fx, fy } => Camera::pinhole(c.rig_from_camera, fx * s0, fy * s0),
                ErrorModel::Spherical => *c,
            })
            .collect();
        let obs: Vec<Observation> = observations
            .iter()
            .map(|o| {
                let b = o.bearing;
                let v = Vector3::new(b.x / (s0 * b.z), b.y / (s0 * b.z), 1.0);
                Observation { bearing: nalgebra::Unit::new_normalize(v), ..*o }
            })
            .collect();
        let Ok(est) = crate::estimate_pose(&cams, &obs, ransac) else { continue };
        if est.num_inliers <= best.num_inliers / 2 {
            continue;
        }
        // A start only has to reach the right basin; the winner is refitted below.
        let start = FocalOptions { initial_scale: s0, rounds: 2, iterations: 15, ..*opts };
        let Ok(fe) = estimate_focal(cameras, observations, &est.rig_from_world, &est.inliers, &start) else { continue };
        if fe.num_inliers > best.num_inliers || (fe.num_inliers == best.num_inliers && fe.rms_error < best.rms_error) {
            best = fe;
            refit = true;
        }
    }
    if refit {
        let fit = FocalOptions { initial_scale: best.scale, ..*opts };
        if let Ok(fe) = estimate_focal(cameras, observations, &best.rig_from_world, &best.inliers, &fit) {
            best = fe;
        }
    }
    Ok(best)
}
