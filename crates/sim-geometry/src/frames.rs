//! Rigid transforms tagged with compile-time frame types.
//!
//! # Convention
//!
//! [`Transform<A, B>`] is `T_A_B`: it maps the coordinates of a point expressed
//! in frame `B` into frame `A` (`p_A = T_A_B * p_B`). Composition therefore
//! chains on the inner frame: `T_A_B * T_B_C = T_A_C`, checked by the compiler.
//!
//! The thesis writes the same object as `T_B^A` — **subscript = source frame,
//! superscript = destination frame** (e.g. "`T_{m_r}^{m_q}` is used to convert
//! the 3D points from the robot map frame (m_r) to the MR map frame (m_q)",
//! §4.3, and "`X^{m_r}` is computed from pre-multiplying `X^{c_rj}` by
//! `T_{c_rj}^{m_r}`", §5.2). So thesis `T_{c_q}^{m_q}` is
//! `Transform<MapQuery, CamQuery>` here. A *pose* of a camera `C` in a map `M`
//! is `Transform<M, C>` (camera-to-map).

use std::fmt;
use std::marker::PhantomData;
use std::ops::Mul;

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{FrameError, FrameMismatch};

/// Tolerance on `| |q| - 1 |` accepted by [`Transform::from_quat_translation`].
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;
/// Tolerance on `|R^T R - I|` (max abs entry) accepted by [`Transform::from_matrix4`].
pub const RIGIDITY_TOLERANCE: f64 = 1e-6;

/// A coordinate frame marker type. Implemented by types declared with [`crate::frame!`].
pub trait Frame {
    /// Stable frame name used when converting to a [`NamedTransform`].
    const NAME: &'static str;
}

/// Declares zero-sized frame marker types implementing [`Frame`].
///
/// ```
/// sim_geometry::frame!(
///     /// The world frame.
///     pub World = "world"
/// );
/// ```
#[macro_export]
macro_rules! frame {
    ($($(#[$m:meta])* $vis:vis $name:ident = $label:literal),+ $(,)?) => {
        $(
            $(#[$m])*
            #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
            $vis struct $name;
            impl $crate::frames::Frame for $name {
                const NAME: &'static str = $label;
            }
        )+
    };
}

frame!(
    /// Reference-device map frame `m_r` (robot / VR map, thesis §4.3, §5.2).
    pub MapRef = "m_r",
    /// Query-device map frame `m_q` (MR headset map or panoramic rig frame).
    pub MapQuery = "m_q",
    /// Reference camera frame `c_r`.
    pub CamRef = "c_r",
    /// Query camera frame `c_q` (or `c_qi` for the i-th query image in MSL).
    pub CamQuery = "c_q",
);

/// Rigid transform `T_A_B` mapping points expressed in frame `B` into frame `A`
/// (thesis notation `T_B^A`, see the module docs).
pub struct Transform<A, B> {
    iso: Isometry3<f64>,
    _frames: PhantomData<fn() -> (A, B)>,
}

impl<A, B> Clone for Transform<A, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A, B> Copy for Transform<A, B> {}
impl<A, B> PartialEq for Transform<A, B> {
    fn eq(&self, other: &Self) -> bool {
        self.iso == other.iso
    }
}
impl<A, B> fmt::Debug for Transform<A, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Transform")
            .field("to", &std::any::type_name::<A>())
            .field("from", &std::any::type_name::<B>())
            .field("iso", &self.iso)
            .finish()
    }
}
impl<A, B> Default for Transform<A, B> {
    fn default() -> Self {
        Self::identity()
    }
}

impl<A, B> Transform<A, B> {
    /// Wraps an isometry as `T_A_B` (no validation needed: `Isometry3` is rigid).
    pub fn from_isometry(iso: Isometry3<f64>) -> Self {
        Self { iso, _frames: PhantomData }
    }

    /// The identity transform (frames `A` and `B` coincide).
    pub fn identity() -> Self {
        Self::from_isometry(Isometry3::identity())
    }

    /// Builds `T_A_B` from a rotation and the translation of `B`'s origin in `A`.
    pub fn from_parts(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self::from_isometry(Isometry3::from_parts(Translation3::from(translation), rotation))
    }

    /// Builds `T_A_B` from a quaternion `(qw, qx, qy, qz)` (Hamilton, scalar first)
    /// and translation. Fails unless the quaternion has unit norm within
    /// [`UNIT_QUATERNION_TOLERANCE`]; an accepted quaternion is re-normalised.
    pub fn from_quat_translation(qw: f64, qx: f64, qy: f64, qz: f64, t: Vector3<f64>) -> Result<Self, FrameError> {
        let q = Quaternion::new(qw, qx, qy, qz);
        if !(q.coords.iter().all(|c| c.is_finite()) && t.iter().all(|c| c.is_finite())) {
            return Err(FrameError::NonFinite);
        }
        let norm = q.norm();
        if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
            return Err(FrameError::NotUnitQuaternion { norm });
        }
        Ok(Self::from_parts(Unit::new_normalize(q), t))
    }

    /// Returns `([qw, qx, qy, qz], t)` with `qw >= 0` (canonical hemisphere).
    pub fn to_quat_translation(&self) -> ([f64; 4], Vector3<f64>) {
        let q = self.iso.rotation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        ([s * q.w, s * q.i, s * q.j, s * q.k], self.iso.translation.vector)
    }

    /// Builds `T_A_B` from a homogeneous 4x4 matrix `[R t; 0 1]`, validating that
    /// `R` is orthonormal with `det = +1` (within [`RIGIDITY_TOLERANCE`]) and the
    /// last row is `[0 0 0 1]`. The rotation is re-orthonormalised.
    pub fn from_matrix4(m: &Matrix4<f64>) -> Result<Self, FrameError> {
        if !m.iter().all(|c| c.is_finite()) {
            return Err(FrameError::NonFinite);
        }
        let last = m.fixed_view::<1, 4>(3, 0);
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > RIGIDITY_TOLERANCE {
            return Err(FrameError::NotRigid { reason: "last row is not [0 0 0 1]" });
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > RIGIDITY_TOLERANCE {
            return Err(FrameError::NotRigid { reason: "rotation block is not orthonormal" });
        }
        if r.determinant() <= 0.0 {
            return Err(FrameError::NotRigid { reason: "rotation block has negative determinant" });
        }
        let rot = nalgebra::Rotation3::from_matrix(&r);
        let t = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        Ok(Self::from_parts(UnitQuaternion::from_rotation_matrix(&rot), t))
    }

    /// Homogeneous 4x4 matrix `[R t; 0 1]` of `T_A_B`.
    pub fn to_matrix4(&self) -> Matrix4<f64> {
        self.iso.to_homogeneous()
    }

    /// The underlying isometry.
    pub fn isometry(&self) -> &Isometry3<f64> {
        &self.iso
    }

    /// Rotation part `R_A_B`.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.iso.rotation
    }

    /// Translation part: origin of `B` expressed in `A`.
    pub fn translation(&self) -> Vector3<f64> {
        self.iso.translation.vector
    }

    /// `T_B_A = (T_A_B)^-1`.
    pub fn inverse(&self) -> Transform<B, A> {
        Transform::from_isometry(self.iso.inverse())
    }

    /// Maps a point from frame `B` to frame `A`: `p_A = R p_B + t`.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.iso.transform_point(p)
    }

    /// Maps a free vector (direction) from `B` to `A`: `v_A = R v_B`.
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.iso.transform_vector(v)
    }

    /// Interpolates between `self` (s = 0) and `other` (s = 1): slerp on the
    /// rotation, lerp on the translation. Antipodal rotations (ambiguous slerp)
    /// fall back to normalised linear quaternion interpolation.
    pub fn interpolate(&self, other: &Self, s: f64) -> Self {
        let t = self.iso.translation.vector.lerp(&other.iso.translation.vector, s);
        let r = self
            .iso
            .rotation
            .try_slerp(&other.iso.rotation, s, 1e-9)
            .unwrap_or_else(|| self.iso.rotation.nlerp(&other.iso.rotation, s));
        Self::from_parts(r, t)
    }

    /// Re-labels the transform with frame names for transport ([`NamedTransform`]).
    pub fn to_named(&self) -> NamedTransform
    where
        A: Frame,
        B: Frame,
    {
        NamedTransform { to_frame: A::NAME.to_owned(), from_frame: B::NAME.to_owned(), iso: self.iso }
    }

    /// Converts a [`NamedTransform`] back, checking that its frame names match `A`/`B`.
    pub fn from_named(n: &NamedTransform) -> Result<Self, FrameMismatch>
    where
        A: Frame,
        B: Frame,
    {
        if n.to_frame != A::NAME {
            return Err(FrameMismatch { expected: A::NAME.to_owned(), found: n.to_frame.clone() });
        }
        if n.from_frame != B::NAME {
            return Err(FrameMismatch { expected: B::NAME.to_owned(), found: n.from_frame.clone() });
        }
        Ok(Self::from_isometry(n.iso))
    }
}

/// `T_A_B * T_B_C = T_A_C`.
impl<A, B, C> Mul<Transform<B, C>> for Transform<A, B> {
    type Output = Transform<A, C>;
    fn mul(self, rhs: Transform<B, C>) -> Transform<A, C> {
        Transform::from_isometry(self.iso * rhs.iso)
    }
}

/// `T_A_B * p_B = p_A`.
impl<A, B> Mul<Point3<f64>> for Transform<A, B> {
    type Output = Point3<f64>;
    fn mul(self, rhs: Point3<f64>) -> Point3<f64> {
        self.iso * rhs
    }
}

/// A transform whose frames are only known at runtime (e.g. from gRPC):
/// maps points expressed in `from_frame` into `to_frame`.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTransform {
    /// Source frame of the points this transform is applied to.
    pub from_frame: String,
    /// Destination frame.
    pub to_frame: String,
    /// The rigid transform `T_to_from`.
    pub iso: Isometry3<f64>,
}

impl NamedTransform {
    /// `self * other`: `T_{to}_{from} * T_{other.to}_{other.from}`, valid only if
    /// `self.from_frame == other.to_frame`.
    pub fn compose(&self, other: &NamedTransform) -> Result<NamedTransform, FrameMismatch> {
        if self.from_frame != other.to_frame {
            return Err(FrameMismatch { expected: self.from_frame.clone(), found: other.to_frame.clone() });
        }
        Ok(NamedTransform {
            from_frame: other.from_frame.clone(),
            to_frame: self.to_frame.clone(),
            iso: self.iso * other.iso,
        })
    }

    /// The inverse transform with swapped frame names.
    pub fn inverse(&self) -> NamedTransform {
        NamedTransform { from_frame: self.to_frame.clone(), to_frame: self.from_frame.clone(), iso: self.iso.inverse() }
    }
}

/// Thesis Eq. 4.3 (SSL spatial alignment):
/// `T_{m_r}^{m_q} = T_{c_q}^{m_q} (T_{c_q}^{c_r})^-1 (T_{c_r}^{m_r})^-1`.
///
/// * `t_mq_cq` — thesis `T_{c_q}^{m_q}`: query camera pose in the query map (headset SLAM);
/// * `t_cr_cq` — thesis `T_{c_q}^{c_r}`: query camera relative to the reference camera (P3P RANSAC);
/// * `t_mr_cr` — thesis `T_{c_r}^{m_r}`: reference camera pose in the reference map (robot SLAM).
///
/// Returns `T_mq_mr` (thesis `T_{m_r}^{m_q}`), which maps reference-map points into the query map.
/// Computed as the inverse of [`alignment_from_query_pose`], the one
/// implementation of the equation.
pub fn alignment_from_ssl(
    t_mq_cq: Transform<MapQuery, CamQuery>,
    t_cr_cq: Transform<CamRef, CamQuery>,
    t_mr_cr: Transform<MapRef, CamRef>,
) -> Transform<MapQuery, MapRef> {
    alignment_from_query_pose(&(t_mr_cr * t_cr_cq), &t_mq_cq).inverse()
}

/// Thesis Eq. 4.3 in the direction a device map is placed in the reference
/// map, from the query camera's pose in both maps:
/// `T_{m_q}^{m_r} = (T_{m_r}^{m_q})^-1 = T_{c_r}^{m_r} T_{c_q}^{c_r} (T_{c_q}^{m_q})^-1
/// = T_{c_q}^{m_r} (T_{c_q}^{m_q})^-1`.
///
/// * `t_mr_cq` — thesis `T_{c_q}^{m_r}`: the query camera in the reference map,
///   `T_{c_r}^{m_r} T_{c_q}^{c_r}` for one anchor, or what a pose solver over
///   the points of several anchors (already lifted into `m_r`) returns;
/// * `t_mq_cq` — thesis `T_{c_q}^{m_q}`: the query camera in its own map (device tracking).
///
/// Returns `T_mr_mq`, which maps query-map (device) points into the reference map.
pub fn alignment_from_query_pose(
    t_mr_cq: &Transform<MapRef, CamQuery>,
    t_mq_cq: &Transform<MapQuery, CamQuery>,
) -> Transform<MapRef, MapQuery> {
    *t_mr_cq * t_mq_cq.inverse()
}

/// Thesis Eq. 5.2 (MSL re-projection), without the intrinsics:
/// `X^{c_qi} = T_{m_q}^{c_qi} T_{m_r}^{m_q} X^{m_r}`.
///
/// * `t_cqi_mq` — thesis `T_{m_q}^{c_qi}` (rig/cubemap extrinsic, map-query to camera i);
/// * `t_mq_mr` — thesis `T_{m_r}^{m_q}` (the spatial alignment being estimated).
///
/// Returns the point in the query camera frame; apply
/// [`crate::camera::PinholeCamera::project`] (the `K^{qi}` of Eq. 5.2) to get pixels.
pub fn msl_point_in_query_camera(
    t_cqi_mq: &Transform<CamQuery, MapQuery>,
    t_mq_mr: &Transform<MapQuery, MapRef>,
    x_mr: &Point3<f64>,
) -> Point3<f64> {
    (*t_cqi_mq * *t_mq_mr).transform_point(x_mr)
}

/// MSL initial alignment (thesis §5.2): from a P3P solution `T_{m_r}^{c_qi}`
/// (`t_cqi_mr`) and the rig extrinsic `T_{c_qi}^{m_q}` (`t_mq_cqi`), returns
/// `T_{m_r}^{m_q} = T_{c_qi}^{m_q} T_{m_r}^{c_qi}`.
pub fn alignment_from_msl_p3p(
    t_mq_cqi: &Transform<MapQuery, CamQuery>,
    t_cqi_mr: &Transform<CamQuery, MapRef>,
) -> Transform<MapQuery, MapRef> {
    *t_mq_cqi * *t_cqi_mr
}
