//! Cameras of a (possibly multi-camera) rig, observations and error models.
//!
//! A rig pose `T_r_w` (rig-from-world) maps world points into the rig frame;
//! each [`Camera`] has a fixed `rig_from_camera` extrinsic, so the point in
//! the camera frame is `p_c = T_c_r · T_r_w · X` — the chain of thesis
//! Eq. 5.2 (`K · T_{m_q}^{c_qi} · T_{m_r}^{m_q} · X`), where the rig plays the
//! role of the query map frame `m_q` and each query image is one camera.
//! The per-observation error of an [`ErrorModel`] is the summand of Eq. 5.3.

use nalgebra::{Isometry3, Matrix2x3, Unit, Vector2, Vector3};

/// How the residual of an observation is measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ErrorModel {
    /// Perspective camera: reprojection error in pixels, measured on the
    /// normalised image plane `z = 1` (the plane tangent to the unit sphere at
    /// the optical axis) and scaled by the focal lengths, i.e. the `|x - K T X|`
    /// term of thesis Eq. 5.3 (the principal point cancels). Bearings must have `z > 0`.
    Pinhole {
        /// Focal length along x, in pixels.
        fx: f64,
        /// Focal length along y, in pixels.
        fy: f64,
    },
    /// Central spherical camera (equirectangular panorama, cubemap face, fisheye):
    /// the error is the angle, in radians, between the observed bearing and the
    /// direction to the point.
    Spherical,
}

/// One camera of a rig: its extrinsic and its error model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Pose of the camera in the rig frame (`p_r = rig_from_camera · p_c`).
    pub rig_from_camera: Isometry3<f64>,
    /// Residual model used for scoring and refinement.
    pub model: ErrorModel,
}

impl Camera {
    /// A pinhole camera with focal lengths `fx`, `fy` (pixels).
    pub fn pinhole(rig_from_camera: Isometry3<f64>, fx: f64, fy: f64) -> Self {
        Self { rig_from_camera, model: ErrorModel::Pinhole { fx, fy } }
    }

    /// A spherical (angular error) camera.
    pub fn spherical(rig_from_camera: Isometry3<f64>) -> Self {
        Self { rig_from_camera, model: ErrorModel::Spherical }
    }
}

/// A 2D–3D correspondence: a unit bearing observed by camera `camera`
/// (in that camera's frame) and the world point it is matched to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Index into the camera slice.
    pub camera: usize,
    /// Unit bearing in the camera frame (for pinhole cameras `K⁻¹ [u v 1]ᵀ` normalised).
    pub bearing: Unit<Vector3<f64>>,
    /// Matched world point.
    pub point: nalgebra::Point3<f64>,
}

/// Orthonormal basis `(e1, e2)` of the plane orthogonal to `b`.
pub(crate) fn tangent_basis(b: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if b.x.abs() < 0.6 { Vector3::x() } else { Vector3::y() };
    let e1 = b.cross(&helper).normalize();
    let e2 = b.cross(&e1);
    (e1, e2)
}

impl ErrorModel {
    /// Error magnitude of bearing `b` against the point `p` in camera coordinates:
    /// pixels for [`ErrorModel::Pinhole`], radians for [`ErrorModel::Spherical`].
    /// Returns `f64::INFINITY` if the point is behind a pinhole camera.
    #[inline]
    pub fn error(&self, b: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
        match *self {
            ErrorModel::Pinhole { fx, fy } => {
                if p.z <= 1e-12 * p.norm() || p.z <= 0.0 {
                    return f64::INFINITY;
                }
                let dx = fx * (p.x / p.z - b.x / b.z);
                let dy = fy * (p.y / p.z - b.y / b.z);
                (dx * dx + dy * dy).sqrt()
            }
            ErrorModel::Spherical => b.cross(p).norm().atan2(b.dot(p)),
        }
    }

    /// 2D residual (norm = [`ErrorModel::error`]) and its 2×3 Jacobian with
    /// respect to `p` (camera frame). `basis` is the tangent basis of `b`
    /// (used by the spherical model). `None` if the point is behind a pinhole camera.
    ///
    /// For the spherical model the residual is `θ·u` (θ the angle, `u` the unit
    /// tangent direction) and the Jacobian is that of the tangent components
    /// scaled by `θ / sin θ` (exact at the optimum of noiseless data, O(θ²) otherwise).
    pub(crate) fn residual_jacobian(
        &self,
        b: &Vector3<f64>,
        basis: &(Vector3<f64>, Vector3<f64>),
        p: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        match *self {
            ErrorModel::Pinhole { fx, fy } => {
                if p.z <= 1e-12 * p.norm() || p.z <= 0.0 {
                    return None;
                }
                let iz = 1.0 / p.z;
                let r = Vector2::new(fx * (p.x * iz - b.x / b.z), fy * (p.y * iz - b.y / b.z));
                let j = Matrix2x3::new(fx * iz, 0.0, -fx * p.x * iz * iz, 0.0, fy * iz, -fy * p.y * iz * iz);
                Some((r, j))
            }
            ErrorModel::Spherical => {
                let norm = p.norm();
                if norm <= 0.0 || !norm.is_finite() {
                    return None;
                }
                let n = p / norm;
                let t = Vector2::new(basis.0.dot(&n), basis.1.dot(&n));
                let s = t.norm();
                let c = b.dot(&n);
                let theta = s.atan2(c);
                let scale = if s < 1e-12 { if c > 0.0 { 1.0 } else { 1e12 } } else { theta / s };
                // d n / d p = (I - n nᵀ) / |p|
                let e1 = (basis.0 - n * basis.0.dot(&n)) / norm;
                let e2 = (basis.1 - n * basis.1.dot(&n)) / norm;
                let j = Matrix2x3::new(e1.x, e1.y, e1.z, e2.x, e2.y, e2.z) * scale;
                Some((t * scale, j))
            }
        }
    }
}

/// Camera-from-world poses of every camera for a rig pose.
pub(crate) fn camera_from_world(cameras: &[Camera], rig_from_world: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
    cameras.iter().map(|c| c.rig_from_camera.inverse() * rig_from_world).collect()
}

/// Validates observations against the camera list.
pub(crate) fn validate(cameras: &[Camera], observations: &[Observation]) -> Result<(), crate::PoseError> {
    for (index, o) in observations.iter().enumerate() {
        let Some(cam) = cameras.get(o.camera) else {
            return Err(crate::PoseError::InvalidCamera { index, camera: o.camera, num_cameras: cameras.len() });
        };
        if !(o.bearing.iter().all(|v| v.is_finite()) && o.point.iter().all(|v| v.is_finite())) {
            return Err(crate::PoseError::InvalidObservation { index, reason: "non-finite bearing or point" });
        }
        if let ErrorModel::Pinhole { fx, fy } = cam.model {
            if o.bearing.z <= 1e-9 {
                return Err(crate::PoseError::InvalidObservation { index, reason: "pinhole bearing with z <= 0" });
            }
            if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite()) {
                return Err(crate::PoseError::InvalidObservation { index, reason: "non-positive focal length" });
            }
        }
    }
    Ok(())
}
