//! Frame conversion (thesis §5.4): every spatial value a participant sends is
//! in its local frame m_i; the session holds it in the reference map frame m_r
//! (X^{m_r} = T_{m_i}^{m_r} X^{m_i}) and hands it to participant j in m_j
//! (X^{m_j} = (T_{m_j}^{m_r})^{-1} X^{m_r}).
//!
//! Inputs here are already validated ([`crate::validate`]); values read back
//! from the map store are re-validated and skipped when malformed.

use nalgebra::{Isometry3, Point3, Vector3};
use sim_kit::convert::{self, ConvertError};
use sim_proto::v1 as pb;

/// A participant's local frame and, once aligned, T_{m_i}^{m_r}.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Name of m_i.
    pub local: String,
    /// T_{m_i}^{m_r}: local frame -> reference frame; `None` while unaligned.
    pub to_ref: Option<Isometry3<f64>>,
}

impl Frame {
    pub fn aligned(&self) -> bool {
        self.to_ref.is_some()
    }

    /// T_{m_r}^{m_i}, when aligned.
    pub fn from_ref(&self) -> Option<Isometry3<f64>> {
        self.to_ref.map(|t| t.inverse())
    }
}

/// Applies `iso` to a transform whose target frame it maps out of, renaming the
/// target frame to `to_frame` (the source frame, e.g. "head", is kept).
pub fn rigid(t: &pb::RigidTransform, iso: &Isometry3<f64>, to_frame: &str) -> Result<pb::RigidTransform, ConvertError> {
    let r = convert::rigid("pose", Some(t))?;
    Ok(convert::rigid_to_pb(&r.from_frame, to_frame, &(iso * r.iso)))
}

/// Converts every part of a pose sample.
pub fn pose(p: &pb::PoseSample, iso: &Isometry3<f64>, to_frame: &str) -> Result<pb::PoseSample, ConvertError> {
    let map = |t: &Option<pb::RigidTransform>| t.as_ref().map(|t| rigid(t, iso, to_frame)).transpose();
    Ok(pb::PoseSample {
        head: map(&p.head)?,
        left_hand: map(&p.left_hand)?,
        right_hand: map(&p.right_hand)?,
        base: map(&p.base)?,
        capture_time: p.capture_time,
    })
}

fn point(v: &pb::Vector3, iso: &Isometry3<f64>) -> pb::Vector3 {
    convert::point3_to_pb(&(iso * Point3::new(v.x, v.y, v.z)))
}

fn ring(r: &pb::Ring3, iso: &Isometry3<f64>) -> pb::Ring3 {
    pb::Ring3 { points: r.points.iter().map(|p| point(p, iso)).collect() }
}

/// An axis-aligned box stays axis-aligned only under axis permutations, so a
/// box is converted to the axis-aligned box enclosing its 8 transformed corners
/// (exact for translations and yaw by multiples of 90°, conservative otherwise).
fn aabb(b: &pb::Box3, iso: &Isometry3<f64>, frame: &str) -> pb::Box3 {
    let (lo, hi) = (b.min.unwrap_or_default(), b.max.unwrap_or_default());
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    for i in 0..8 {
        let c = Point3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let p = iso * c;
        min = min.inf(&p.coords);
        max = max.sup(&p.coords);
    }
    pb::Box3 {
        frame: frame.to_string(),
        min: Some(pb::Vector3 { x: min.x, y: min.y, z: min.z }),
        max: Some(pb::Vector3 { x: max.x, y: max.y, z: max.z }),
    }
}

/// Converts an annotation's geometry (boundary points, point, box corners) and
/// names `frame` as its frame. Non-spatial fields are kept.
pub fn annotation(a: &pb::Annotation, iso: &Isometry3<f64>, frame: &str) -> pb::Annotation {
    use pb::annotation::Geometry;
    let geometry = a.geometry.as_ref().map(|g| match g {
        Geometry::Boundary(poly) => Geometry::Boundary(pb::Polygon3 {
            frame: frame.to_string(),
            exterior: poly.exterior.as_ref().map(|r| ring(r, iso)),
            holes: poly.holes.iter().map(|r| ring(r, iso)).collect(),
        }),
        Geometry::Point(p) => Geometry::Point(point(p, iso)),
        Geometry::Box(b) => Geometry::Box(aabb(b, iso, frame)),
    });
    pb::Annotation { geometry, ..a.clone() }
}

/// Converts a panorama's pose T_pano^{m_r} into another frame.
pub fn panorama(p: &pb::Panorama, iso: &Isometry3<f64>, frame: &str) -> Option<pb::Panorama> {
    let pose = match &p.pose {
        Some(t) => Some(rigid(t, iso, frame).ok()?),
        None => None,
    };
    Some(pb::Panorama { pose, ..p.clone() })
}

/// Projects a target pose onto the ground plane of m_r for a 3-DOF ground
/// robot. **Assumption: z is up in m_r** (ROS REP 103, as robot SLAM maps are):
/// the result keeps x and y, sets z = 0 and keeps only the yaw about z, taken
/// from the direction of the body x axis.
pub fn planar(iso: &Isometry3<f64>) -> Isometry3<f64> {
    let r = iso.rotation.to_rotation_matrix();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let t = iso.translation.vector;
    Isometry3::new(Vector3::new(t.x, t.y, 0.0), Vector3::z() * yaw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn round_trip_through_reference_frame() {
        let a = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.1, 0.2, 1.3));
        let p = pb::Vector3 { x: 0.3, y: 0.4, z: 0.5 };
        let back = point(&point(&p, &a), &a.inverse());
        assert!((back.x - p.x).abs() < 1e-12 && (back.y - p.y).abs() < 1e-12 && (back.z - p.z).abs() < 1e-12);
    }

    #[test]
    fn planar_keeps_xy_and_yaw() {
        let rot = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7);
        let iso = Isometry3::from_parts(Vector3::new(1.0, 2.0, 3.0).into(), rot);
        let p = planar(&iso);
        assert_eq!(p.translation.vector, Vector3::new(1.0, 2.0, 0.0));
        let (roll, pitch, _) = p.rotation.euler_angles();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        let x_axis = iso.rotation * Vector3::x();
        let px = p.rotation * Vector3::x();
        assert!((px.y.atan2(px.x) - x_axis.y.atan2(x_axis.x)).abs() < 1e-12);
    }

    #[test]
    fn box_encloses_rotated_corners() {
        let iso = Isometry3::new(Vector3::zeros(), Vector3::z() * std::f64::consts::FRAC_PI_2);
        let b = pb::Box3 {
            frame: "m_i".into(),
            min: Some(pb::Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
            max: Some(pb::Vector3 { x: 2.0, y: 1.0, z: 1.0 }),
        };
        let out = aabb(&b, &iso, "m_r");
        let (min, max) = (out.min.unwrap_or_default(), out.max.unwrap_or_default());
        assert!((min.x + 1.0).abs() < 1e-12 && (max.y - 2.0).abs() < 1e-12 && out.frame == "m_r");
    }
}
