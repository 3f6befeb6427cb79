//! Levenberg–Marquardt refinement of a rig pose on SE(3).
//!
//! Minimises thesis Eq. 5.3 in its least-squares form,
//! `½ Σᵢ ρ(|rᵢ|²)`, `rᵢ = err(bᵢ, T_c_r · T_r_w · Xᵢ)`, jointly over all
//! (inlier) observations of all cameras, where the per-observation residual
//! is in pixels (pinhole) or radians (spherical) — see [`crate::ErrorModel`].
//! The pose is updated with left perturbations `T_r_w ← exp(δ) T_r_w`
//! ([`crate::se3`]) and analytic Jacobians; robust losses are handled by
//! iteratively reweighted normal equations (Triggs et al., *Bundle
//! Adjustment — A Modern Synthesis*, 2000, §4.3). Damping follows Marquardt
//! (1963) with `H + λ·diag(H)`.

use crate::camera::{Camera, ErrorModel, Observation, tangent_basis};
use crate::error::{Degeneracy, PoseError};
use crate::se3::{perturb_left, skew};
use nalgebra::{Isometry3, Matrix2x3, Matrix3, Matrix6, SMatrix, Vector3, Vector6};

/// Robust loss `ρ(s)` applied to the squared residual norm `s = |r|²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustLoss {
    /// Plain least squares, `ρ(s) = s`.
    Trivial,
    /// Huber: `ρ(s) = s` for `s ≤ k²`, `2k√s − k²` otherwise (`k` in residual units).
    Huber(f64),
    /// Cauchy: `ρ(s) = k² ln(1 + s/k²)`.
    Cauchy(f64),
}

impl RobustLoss {
    /// `(ρ(s), ρ′(s))`.
    #[inline]
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            RobustLoss::Trivial => (s, 1.0),
            RobustLoss::Huber(k) => {
                let k2 = k * k;
                if s <= k2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * k * r - k2, k / r)
                }
            }
            RobustLoss::Cauchy(k) => {
                let k2 = k * k;
                (k2 * (s / k2).ln_1p(), 1.0 / (1.0 + s / k2))
            }
        }
    }
}

/// Options of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOptions {
    /// Maximum number of LM iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Robust loss.
    pub loss: RobustLoss,
    /// Stop when `‖g‖∞` falls below this.
    pub gradient_tolerance: f64,
    /// Stop when `‖δ‖` falls below this (relative to `1 + ‖t‖`).
    pub step_tolerance: f64,
    /// Stop when the relative cost decrease of an accepted step falls below this.
    pub cost_tolerance: f64,
    /// Initial Marquardt damping `λ`.
    pub initial_lambda: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            loss: RobustLoss::Trivial,
            gradient_tolerance: 1e-12,
            step_tolerance: 1e-12,
            cost_tolerance: 1e-12,
            initial_lambda: 1e-4,
        }
    }
}

/// Result of [`refine_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineResult {
    /// Refined rig-from-world pose.
    pub rig_from_world: Isometry3<f64>,
    /// Robust cost `½ Σ ρ(|r|²)` at the initial pose.
    pub initial_cost: f64,
    /// Robust cost at the refined pose.
    pub final_cost: f64,
    /// RMS of the per-observation error norms (pixels / radians) at the refined pose.
    pub rms_error: f64,
    /// LM iterations performed.
    pub iterations: usize,
    /// Whether a convergence criterion (rather than the iteration cap) stopped LM.
    pub converged: bool,
    /// Number of observations used.
    pub num_observations: usize,
    /// Covariance approximation `σ² (JᵀWJ)⁻¹` of the left perturbation `δ = (v, ω)`
    /// with `σ² = Σ wᵢ|rᵢ|² / (m − 6)` (`m` scalar residuals); `None` if singular or `m ≤ 6`.
    pub covariance: Option<Matrix6<f64>>,
}

/// Pre-processed observation.
struct Obs {
    cam: usize,
    b: Vector3<f64>,
    basis: (Vector3<f64>, Vector3<f64>),
    x: Vector3<f64>,
}

/// Camera-from-rig rotation/translation per camera.
fn cam_from_rig(cameras: &[Camera]) -> Vec<(Matrix3<f64>, Vector3<f64>, ErrorModel)> {
    cameras
        .iter()
        .map(|c| {
            let inv = c.rig_from_camera.inverse();
            (inv.rotation.to_rotation_matrix().into_inner(), inv.translation.vector, c.model)
        })
        .collect()
}

/// Refines `initial` (rig-from-world) by LM over the observations selected by
/// `mask` (all if `None`). Errors: invalid cameras/observations, fewer than 3
/// selected observations, or a point behind a pinhole camera at the start.
pub fn refine_pose(
    cameras: &[Camera],
    observations: &[Observation],
    mask: Option<&[bool]>,
    initial: &Isometry3<f64>,
    options: &RefineOptions,
) -> Result<RefineResult, PoseError> {
    crate::camera::validate(cameras, observations)?;
    if let Some(m) = mask
        && m.len() != observations.len()
    {
        return Err(PoseError::InvalidOptions("mask length differs from observation count"));
    }
    let idx: Vec<usize> = (0..observations.len()).filter(|&i| mask.is_none_or(|m| m[i])).collect();
    refine_indices(cameras, observations, &idx, initial, options)
}

/// [`refine_pose`] on an index subset (no validation; used by RANSAC's LO).
pub(crate) fn refine_indices(
    cameras: &[Camera],
    observations: &[Observation],
    idx: &[usize],
    initial: &Isometry3<f64>,
    options: &RefineOptions,
) -> Result<RefineResult, PoseError> {
    if idx.len() < 3 {
        return Err(PoseError::TooFewCorrespondences { got: idx.len(), need: 3 });
    }
    let cams = cam_from_rig(cameras);
    let obs: Vec<Obs> = idx
        .iter()
        .map(|&i| {
            let o = &observations[i];
            Obs { cam: o.camera, b: o.bearing.into_inner(), basis: tangent_basis(&o.bearing), x: o.point.coords }
        })
        .collect();

    let mut pose = *initial;
    let (mut cost, _) = cost_and_rms(&cams, &obs, &pose, options.loss);
    if !cost.is_finite() {
        let bad = obs.iter().position(|o| {
            let (rc, tc, model) = &cams[o.cam];
            let p = rc * (pose * nalgebra::Point3::from(o.x)).coords + tc;
            !model.error(&o.b, &p).is_finite()
        });
        return Err(PoseError::InvalidObservation {
            index: bad.map_or(idx[0], |k| idx[k]),
            reason: "point behind a pinhole camera at the initial pose",
        });
    }
    let initial_cost = cost;
    let mut lambda = options.initial_lambda;
    let mut converged = false;
    let mut iterations = 0;
    let (mut h, mut g) = normal_equations(&cams, &obs, &pose, options.loss).0;
    while iterations < options.max_iterations {
        iterations += 1;
        if g.amax() < options.gradient_tolerance {
            converged = true;
            break;
        }
        let mut damped = h;
        for i in 0..6 {
            damped[(i, i)] += lambda * h[(i, i)].max(1e-12);
        }
        let Some(chol) = damped.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let delta: Vector6<f64> = -chol.solve(&g);
        let cand = perturb_left(&pose, &delta);
        let (new_cost, _) = cost_and_rms(&cams, &obs, &cand, options.loss);
        if new_cost.is_finite() && new_cost < cost {
            let rel = (cost - new_cost) / cost.max(1e-300);
            pose = cand;
            cost = new_cost;
            lambda = (lambda * 0.1).max(1e-12);
            (h, g) = normal_equations(&cams, &obs, &pose, options.loss).0;
            if rel < options.cost_tolerance
                || delta.norm() < options.step_tolerance * (1.0 + pose.translation.vector.norm())
            {
                converged = true;
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                converged = true; // no further decrease possible
                break;
            }
        }
    }
    let (_, rms_error) = cost_and_rms(&cams, &obs, &pose, options.loss);
    let ((h, _), wsq) = normal_equations(&cams, &obs, &pose, options.loss);
    let m = 2 * obs.len();
    let covariance = if m > 6 {
        let sigma2 = wsq / (m - 6) as f64;
        h.cholesky().map(|c| c.inverse() * sigma2).filter(|c| c.iter().all(|v| v.is_finite()))
    } else {
        None
    };
    Ok(RefineResult {
        rig_from_world: pose,
        initial_cost,
        final_cost: cost,
        rms_error,
        iterations,
        converged,
        num_observations: obs.len(),
        covariance,
    })
}

/// Robust cost `½ Σ ρ(e²)` and RMS error; `∞` if any point is behind a pinhole camera.
fn cost_and_rms(
    cams: &[(Matrix3<f64>, Vector3<f64>, ErrorModel)],
    obs: &[Obs],
    pose: &Isometry3<f64>,
    loss: RobustLoss,
) -> (f64, f64) {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut cost = 0.0;
    let mut sq = 0.0;
    for o in obs {
        let (rc, tc, model) = &cams[o.cam];
        let p = rc * (r * o.x + t) + tc;
        let e = model.error(&o.b, &p);
        let e2 = e * e;
        cost += 0.5 * loss.evaluate(e2).0;
        sq += e2;
    }
    (cost, (sq / obs.len() as f64).sqrt())
}

type Normal = (Matrix6<f64>, Vector6<f64>);

/// IRLS normal equations `H = Σ w JᵀJ`, `g = Σ w Jᵀr` and `Σ w |r|²`.
fn normal_equations(
    cams: &[(Matrix3<f64>, Vector3<f64>, ErrorModel)],
    obs: &[Obs],
    pose: &Isometry3<f64>,
    loss: RobustLoss,
) -> (Normal, f64) {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let mut wsq = 0.0;
    for o in obs {
        let (rc, tc, model) = &cams[o.cam];
        let pr = r * o.x + t;
        let p = rc * pr + tc;
        let Some((res, jp)) = model.residual_jacobian(&o.b, &o.basis, &p) else {
            continue;
        };
        let s = res.norm_squared();
        let w = loss.evaluate(s).1;
        // dp/dδ = R_c_r [I | −[p_r]×]
        let jr: Matrix2x3<f64> = jp * rc;
        let jw: Matrix2x3<f64> = -jr * skew(&pr);
        let mut j = SMatrix::<f64, 2, 6>::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jr);
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jw);
        h += j.transpose() * j * w;
        g += j.transpose() * res * w;
        wsq += w * s;
    }
    ((h, g), wsq)
}

/// Returns `Degenerate(IllConditioned)` if a covariance is missing.
pub(crate) fn require_covariance(r: &RefineResult) -> Result<Matrix6<f64>, PoseError> {
    r.covariance.ok_or(PoseError::Degenerate(Degeneracy::IllConditioned))
}
