//! Validated conversion between `sim.v1` messages and nalgebra types. Every
//! spatial value entering a service passes through here, so NaNs, non-unit
//! quaternions and nonsense intrinsics are rejected in one place.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_proto::v1 as pb;

/// Tolerance on |q| - 1 for an incoming rotation.
pub use sim_geometry::frames::UNIT_QUATERNION_TOLERANCE;

/// Why an incoming spatial value is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    #[error("{field}: missing")]
    Missing { field: String },
    #[error("{field}: value is not finite")]
    NotFinite { field: String },
    #[error("{field}: rotation is not a unit quaternion (norm {norm})")]
    NotUnit { field: String, norm: f64 },
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
}

fn finite(field: &str, v: &[f64]) -> Result<(), ConvertError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(ConvertError::NotFinite { field: field.into() }) }
}

/// A finite vector.
pub fn vector3(field: &str, v: Option<&pb::Vector3>) -> Result<Vector3<f64>, ConvertError> {
    let v = v.ok_or_else(|| ConvertError::Missing { field: field.into() })?;
    finite(field, &[v.x, v.y, v.z])?;
    Ok(Vector3::new(v.x, v.y, v.z))
}

/// A finite point.
pub fn point3(field: &str, v: Option<&pb::Vector3>) -> Result<Point3<f64>, ConvertError> {
    vector3(field, v).map(Point3::from)
}

/// The message form of a point.
pub fn point3_to_pb(p: &Point3<f64>) -> pb::Vector3 {
    pb::Vector3 { x: p.x, y: p.y, z: p.z }
}

/// A validated rigid transform with its frame names: the one untyped
/// transform type of the workspace (typed frames: `sim_geometry::Transform`).
pub use sim_geometry::NamedTransform;

/// Validates a `RigidTransform`: present, finite, unit quaternion, frames named.
pub fn rigid(field: &str, t: Option<&pb::RigidTransform>) -> Result<NamedTransform, ConvertError> {
    let t = t.ok_or_else(|| ConvertError::Missing { field: field.into() })?;
    if t.from_frame.is_empty() || t.to_frame.is_empty() {
        return Err(ConvertError::Invalid {
            field: field.into(),
            message: "from_frame and to_frame must be named".into(),
        });
    }
    let q = t.rotation.as_ref().ok_or_else(|| ConvertError::Missing { field: format!("{field}.rotation") })?;
    finite(&format!("{field}.rotation"), &[q.w, q.x, q.y, q.z])?;
    let quat = Quaternion::new(q.w, q.x, q.y, q.z);
    let norm = quat.norm();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(ConvertError::NotUnit { field: format!("{field}.rotation"), norm });
    }
    let tr = vector3(&format!("{field}.translation"), t.translation.as_ref())?;
    Ok(NamedTransform {
        from_frame: t.from_frame.clone(),
        to_frame: t.to_frame.clone(),
        iso: Isometry3::from_parts(Translation3::from(tr), UnitQuaternion::from_quaternion(quat)),
    })
}

/// The message form of a transform.
pub fn rigid_to_pb(from_frame: &str, to_frame: &str, iso: &Isometry3<f64>) -> pb::RigidTransform {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    pb::RigidTransform {
        from_frame: from_frame.into(),
        to_frame: to_frame.into(),
        rotation: Some(pb::Quaternion { w: q.w, x: q.i, y: q.j, z: q.k }),
        translation: Some(pb::Vector3 { x: t.x, y: t.y, z: t.z }),
    }
}

/// The message form of a named transform.
pub fn named_to_pb(t: &NamedTransform) -> pb::RigidTransform {
    rigid_to_pb(&t.from_frame, &t.to_frame, &t.iso)
}

/// Validated intrinsics (see [`pinhole`]) as the camera model: the one
/// conversion from the wire's intrinsics to `sim_geometry`.
pub fn camera(field: &str, k: Option<&pb::PinholeIntrinsics>) -> Result<PinholeCamera, ConvertError> {
    pinhole(field, k).map(|k| camera_of(&k))
}

/// Already-validated intrinsics as the camera model.
pub fn camera_of(k: &pb::PinholeIntrinsics) -> PinholeCamera {
    let distortion = k.distortion.as_ref().map_or(Distortion::NONE, |d| Distortion {
        k1: d.k1,
        k2: d.k2,
        p1: d.p1,
        p2: d.p2,
        k3: d.k3,
    });
    PinholeCamera { fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy, width: k.width, height: k.height, distortion }
}

/// The message form of a camera model.
pub fn camera_to_pb(c: &PinholeCamera) -> pb::PinholeIntrinsics {
    let d = c.distortion;
    pb::PinholeIntrinsics {
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        width: c.width,
        height: c.height,
        distortion: Some(pb::Distortion { k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2, k3: d.k3 }),
    }
}

/// Validates pinhole intrinsics: positive finite focal lengths, a principal
/// point inside a non-empty image, finite distortion.
pub fn pinhole(field: &str, k: Option<&pb::PinholeIntrinsics>) -> Result<pb::PinholeIntrinsics, ConvertError> {
    let k = k.ok_or_else(|| ConvertError::Missing { field: field.into() })?;
    finite(field, &[k.fx, k.fy, k.cx, k.cy])?;
    if let Some(d) = &k.distortion {
        finite(&format!("{field}.distortion"), &[d.k1, d.k2, d.p1, d.p2, d.k3])?;
    }
    let bad = |m: &str| Err(ConvertError::Invalid { field: field.into(), message: m.into() });
    if k.fx <= 0.0 || k.fy <= 0.0 {
        return bad("focal lengths must be positive");
    }
    if k.width == 0 || k.height == 0 {
        return bad("width and height must be positive");
    }
    if k.cx < 0.0 || k.cy < 0.0 || k.cx > f64::from(k.width) || k.cy > f64::from(k.height) {
        return bad("principal point lies outside the image");
    }
    Ok(*k)
}

/// Validates a polygon ring: at least 3 finite points.
pub fn ring3(field: &str, r: Option<&pb::Ring3>) -> Result<Vec<Point3<f64>>, ConvertError> {
    let r = r.ok_or_else(|| ConvertError::Missing { field: field.into() })?;
    if r.points.len() < 3 {
        return Err(ConvertError::Invalid {
            field: field.into(),
            message: format!("a ring needs at least 3 points, got {}", r.points.len()),
        });
    }
    r.points.iter().enumerate().map(|(i, p)| point3(&format!("{field}.points[{i}]"), Some(p))).collect()
}

/// Validates an encoded image: known encoding, non-empty, at most `max_bytes`.
/// (Decoding and the pixel budget are the decoding service's job.)
pub fn encoded_image<'a>(
    field: &str,
    img: Option<&'a pb::EncodedImage>,
    max_bytes: usize,
) -> Result<&'a pb::EncodedImage, ConvertError> {
    let img = img.ok_or_else(|| ConvertError::Missing { field: field.into() })?;
    match pb::ImageEncoding::try_from(img.encoding) {
        Ok(pb::ImageEncoding::Jpeg | pb::ImageEncoding::Png) => {}
        Ok(pb::ImageEncoding::Unspecified) => {
            return Err(ConvertError::Invalid { field: format!("{field}.encoding"), message: "required".into() });
        }
        Err(_) => {
            return Err(ConvertError::Invalid {
                field: format!("{field}.encoding"),
                message: format!("unknown value {}", img.encoding),
            });
        }
    }
    if img.data.is_empty() {
        return Err(ConvertError::Invalid { field: format!("{field}.data"), message: "empty image".into() });
    }
    if img.data.len() > max_bytes {
        return Err(ConvertError::Invalid {
            field: format!("{field}.data"),
            message: format!("{} bytes exceeds the limit of {max_bytes}", img.data.len()),
        });
    }
    Ok(img)
}

/// Validates a proto enum value: known and not UNSPECIFIED (unless allowed).
pub fn enum_value<E: TryFrom<i32>>(field: &str, v: i32, allow_unspecified: bool) -> Result<E, ConvertError> {
    if v == 0 && !allow_unspecified {
        return Err(ConvertError::Invalid { field: field.into(), message: "required".into() });
    }
    E::try_from(v)
        .map_err(|_| ConvertError::Invalid { field: field.into(), message: format!("unknown enum value {v}") })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(w: f64) -> pb::RigidTransform {
        pb::RigidTransform {
            from_frame: "c".into(),
            to_frame: "m".into(),
            rotation: Some(pb::Quaternion { w, x: 0.0, y: 0.0, z: 0.0 }),
            translation: Some(pb::Vector3 { x: 1.0, y: 2.0, z: 3.0 }),
        }
    }

    #[test]
    fn rejects_non_unit_and_nan() {
        assert!(rigid("pose", Some(&t(1.0))).is_ok());
        assert!(matches!(rigid("pose", Some(&t(1.1))), Err(ConvertError::NotUnit { .. })));
        assert!(matches!(rigid("pose", Some(&t(f64::NAN))), Err(ConvertError::NotFinite { .. })));
        let iso = rigid("pose", Some(&t(1.0))).expect("valid").iso;
        let back = rigid("pose", Some(&rigid_to_pb("c", "m", &iso))).expect("valid").iso;
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
    }
}
