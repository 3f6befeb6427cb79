//! Multi-view triangulation of a point from posed bearings.
//!
//! Linear initialisation by the N-view midpoint method (the least-squares
//! point closest to all rays; Hartley & Sturm, *Triangulation*, CVIU 1997 §5.3),
//! followed by Gauss-Newton on the angular residuals (the spherical error of
//! [`crate::ErrorModel`]), then cheirality, parallax and error checks — the
//! triangulation of co-visible features used to build the 3D feature map in
//! thesis Ch. 4 (refs. [118, 103]).

use crate::camera::{ErrorModel, tangent_basis};
use crate::error::TriangulationError;
use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};

/// Options of [`triangulate_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulationOptions {
    /// Minimum parallax (largest pairwise angle between the rays at the point), degrees.
    pub min_parallax_deg: f64,
    /// Maximum angular error in any view, radians.
    pub max_angular_error: f64,
    /// Gauss-Newton iterations.
    pub iterations: usize,
}

impl Default for TriangulationOptions {
    fn default() -> Self {
        Self { min_parallax_deg: 1.0, max_angular_error: 0.01, iterations: 10 }
    }
}

/// A triangulated point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangulated {
    /// The world point.
    pub point: Point3<f64>,
    /// Largest angular error over the views (radians).
    pub max_angular_error: f64,
    /// Largest pairwise angle between the viewing rays at the point (degrees).
    pub parallax_deg: f64,
}

/// [`triangulate_with`] with default options (1° parallax, 0.01 rad error).
pub fn triangulate(views: &[(Isometry3<f64>, Unit<Vector3<f64>>)]) -> Result<Triangulated, TriangulationError> {
    triangulate_with(views, &TriangulationOptions::default())
}

/// Triangulates a world point from `(camera_from_world, bearing)` views.
///
/// Fails with [`TriangulationError`] for fewer than two views, non-finite
/// input, near-parallel rays, a point behind any camera, or an angular error
/// above `max_angular_error`.
pub fn triangulate_with(
    views: &[(Isometry3<f64>, Unit<Vector3<f64>>)],
    options: &TriangulationOptions,
) -> Result<Triangulated, TriangulationError> {
    if views.len() < 2 {
        return Err(TriangulationError::TooFewViews(views.len()));
    }
    let mut centres = Vec::with_capacity(views.len());
    let mut dirs = Vec::with_capacity(views.len());
    for (i, (pose, b)) in views.iter().enumerate() {
        let ok =
            pose.translation.vector.iter().chain(pose.rotation.coords.iter()).chain(b.iter()).all(|v| v.is_finite());
        if !ok {
            return Err(TriangulationError::InvalidInput(i));
        }
        let inv = pose.inverse();
        centres.push(inv.translation.vector);
        dirs.push(inv.rotation * b.into_inner());
    }
    let min_deg = options.min_parallax_deg;
    let ray_parallax = max_pairwise_angle(&dirs).to_degrees();
    if ray_parallax < min_deg || ray_parallax.is_nan() {
        return Err(TriangulationError::InsufficientParallax { parallax_deg: ray_parallax, min_deg });
    }

    // N-view midpoint: Σ (I − d dᵀ) X = Σ (I − d dᵀ) c.
    let mut a = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (c, d) in centres.iter().zip(&dirs) {
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        rhs += p * c;
    }
    let mut x = a
        .cholesky()
        .map(|ch| ch.solve(&rhs))
        .ok_or(TriangulationError::InsufficientParallax { parallax_deg: ray_parallax, min_deg })?;

    // Gauss-Newton on the angular residuals.
    let bases: Vec<_> = views.iter().map(|(_, b)| tangent_basis(b)).collect();
    let cost = |x: &Vector3<f64>| -> f64 {
        views.iter().map(|(pose, b)| ErrorModel::Spherical.error(b, &(pose * Point3::from(*x)).coords).powi(2)).sum()
    };
    let mut current = cost(&x);
    for _ in 0..options.iterations {
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for ((pose, b), basis) in views.iter().zip(&bases) {
            let p = (pose * Point3::from(x)).coords;
            let Some((r, jp)) = ErrorModel::Spherical.residual_jacobian(b, basis, &p) else {
                continue;
            };
            let j = jp * pose.rotation.to_rotation_matrix().matrix();
            h += j.transpose() * j;
            g += j.transpose() * r;
        }
        let Some(step) = h.cholesky().map(|c| -c.solve(&g)) else {
            break;
        };
        let cand = x + step;
        let c = cost(&cand);
        if c < current {
            x = cand;
            let done = current - c <= 1e-15 * current.max(1e-300) || step.norm() <= 1e-15 * (1.0 + x.norm());
            current = c;
            if done {
                break;
            }
        } else {
            break;
        }
    }

    let point = Point3::from(x);
    let mut max_err: f64 = 0.0;
    let mut worst = 0;
    for (i, (pose, b)) in views.iter().enumerate() {
        let p = (pose * point).coords;
        if b.dot(&p) <= 0.0 {
            return Err(TriangulationError::BehindCamera(i));
        }
        let e = ErrorModel::Spherical.error(b, &p);
        if e > max_err {
            max_err = e;
            worst = i;
        }
    }
    let rays: Vec<Vector3<f64>> = centres.iter().map(|c| x - c).collect();
    let parallax_deg = max_pairwise_angle(&rays).to_degrees();
    if parallax_deg < min_deg || parallax_deg.is_nan() {
        return Err(TriangulationError::InsufficientParallax { parallax_deg, min_deg });
    }
    if max_err > options.max_angular_error {
        return Err(TriangulationError::LargeError {
            view: worst,
            error_rad: max_err,
            max_rad: options.max_angular_error,
        });
    }
    Ok(Triangulated { point, max_angular_error: max_err, parallax_deg })
}

/// Largest angle (radians) between any two vectors.
fn max_pairwise_angle(v: &[Vector3<f64>]) -> f64 {
    let mut best: f64 = 0.0;
    for i in 0..v.len() {
        for j in i + 1..v.len() {
            best = best.max(v[i].cross(&v[j]).norm().atan2(v[i].dot(&v[j])));
        }
    }
    best
}
