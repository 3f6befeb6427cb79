//! Frame conversion (thesis §5.4) with the one untyped transform,
//! [`NamedTransform`]: every spatial value a participant sends is in its local
//! frame m_i; the session holds it in the reference map frame m_r,
//! X^{m_r} = T_{m_i}^{m_r} X^{m_i}, and hands it to participant j in m_j,
//! X^{m_j} = (T_{m_j}^{m_r})^{-1} X^{m_r}.
//!
//! Transforms (poses, robot targets, panorama poses) are moved by
//! [`NamedTransform::compose`], which checks the frame names: a transform
//! applied in the wrong direction fails instead of placing a value wrongly.
//! Points carry no frame name; a boundary's or box's frame is renamed.
//!
//! Inputs here are already validated ([`crate::validate`]); values read back
//! from the map store are re-validated and skipped when malformed. The frames
//! of a session are only known at run time (they come from stored
//! alignments), so there is no compile-time `Transform<A, B>` here.

use nalgebra::{Isometry3, Point3, Vector3};
use sim_geometry::{FrameMismatch, NamedTransform};
use sim_kit::convert::{self, ConvertError};
use sim_proto::v1 as pb;

/// A participant's local frame m_i and, once aligned, T_{m_i}^{m_r} with its
/// inverse (computed once, not per value).
#[derive(Debug, Clone)]
pub(crate) struct Frame {
    local: String,
    aligned: Option<Aligned>,
}

#[derive(Debug, Clone)]
struct Aligned {
    /// T_{m_i}^{m_r}: from m_i into m_r.
    to_ref: NamedTransform,
    /// T_{m_r}^{m_i} = (T_{m_i}^{m_r})^{-1}.
    from_ref: NamedTransform,
}

/// Two frames are the same when their local frame and alignment are (the
/// inverse follows from them).
impl PartialEq for Frame {
    #[inline]
    fn eq(&self, other: &Self) -> bool {
        // `to_ref.from_frame` is `local`: compared once.
        self.local == other.local
            && match (self.local_to_ref(), other.local_to_ref()) {
                (Some(a), Some(b)) => a.iso == b.iso && a.to_frame == b.to_frame,
                (a, b) => a.is_none() && b.is_none(),
            }
    }
}

impl Frame {
    /// A participant whose place in m_r is not known yet.
    pub(crate) fn unaligned(local: &str) -> Self {
        Self { local: local.to_string(), aligned: None }
    }

    /// A participant aligned by `to_ref` = T_{m_i}^{m_r} (its `from_frame` is m_i).
    pub(crate) fn aligned(to_ref: NamedTransform) -> Self {
        let from_ref = to_ref.inverse();
        Self { local: to_ref.from_frame.clone(), aligned: Some(Aligned { to_ref, from_ref }) }
    }

    /// A participant working in the reference frame itself (a VR user, a
    /// robot in m_r): the identity.
    pub(crate) fn reference(frame: &str) -> Self {
        let identity =
            NamedTransform { from_frame: frame.to_string(), to_frame: frame.to_string(), iso: Isometry3::identity() };
        Self::aligned(identity)
    }

    /// The name of m_i.
    pub(crate) fn local(&self) -> &str {
        &self.local
    }

    pub(crate) fn is_aligned(&self) -> bool {
        self.aligned.is_some()
    }

    /// T_{m_i}^{m_r}, when aligned.
    pub(crate) fn local_to_ref(&self) -> Option<&NamedTransform> {
        self.aligned.as_ref().map(|a| &a.to_ref)
    }

    /// T_{m_r}^{m_i}, when aligned.
    pub(crate) fn ref_to_local(&self) -> Option<&NamedTransform> {
        self.aligned.as_ref().map(|a| &a.from_ref)
    }
}

/// The message form of a transform, moving its frame names (no copy).
pub(crate) fn into_pb(t: NamedTransform) -> pb::RigidTransform {
    let NamedTransform { from_frame, to_frame, iso } = t;
    pb::RigidTransform { from_frame, to_frame, ..convert::rigid_to_pb("", "", &iso) }
}

/// A transform of a message moved by `t`: X' = t X; `None` if it is
/// malformed or its `to_frame` is not `t.from_frame`.
pub(crate) fn rigid(x: &pb::RigidTransform, t: &NamedTransform) -> Option<pb::RigidTransform> {
    let x = convert::rigid("transform", Some(x)).ok()?;
    Some(into_pb(t.compose(&x).ok()?))
}

/// The parts of a pose sample in the order of [`pb::PoseSample`].
const PARTS: [&str; 4] = ["pose.head", "pose.left_hand", "pose.right_hand", "pose.base"];

/// A pose sample with validated parts T_{part}^{frame} (head, hands, base).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Pose {
    parts: [Option<NamedTransform>; 4],
    capture_time: Option<prost_types::Timestamp>,
}

impl Pose {
    /// Validates every part that is set (none set is an empty pose).
    pub(crate) fn parse(p: &pb::PoseSample) -> Result<Pose, ConvertError> {
        let mut parts: [Option<NamedTransform>; 4] = Default::default();
        for ((out, t), field) in parts.iter_mut().zip([&p.head, &p.left_hand, &p.right_hand, &p.base]).zip(PARTS) {
            if let Some(t) = t {
                *out = Some(convert::rigid(field, Some(t))?);
            }
        }
        Ok(Pose { parts, capture_time: p.capture_time })
    }

    /// The parts that are set, with their field names.
    pub(crate) fn parts(&self) -> impl Iterator<Item = (&'static str, &NamedTransform)> {
        PARTS.into_iter().zip(&self.parts).filter_map(|(f, t)| t.as_ref().map(|t| (f, t)))
    }

    /// Every part moved by `t` (T_{from}^{to}): T_{part}^{to} = T_{from}^{to} T_{part}^{from}.
    pub(crate) fn moved(&self, t: &NamedTransform) -> Result<Pose, FrameMismatch> {
        let mut parts: [Option<NamedTransform>; 4] = Default::default();
        for (out, part) in parts.iter_mut().zip(&self.parts) {
            if let Some(part) = part {
                *out = Some(t.compose(part)?);
            }
        }
        Ok(Pose { parts, capture_time: self.capture_time })
    }

    /// The message form.
    pub(crate) fn into_pb(self) -> pb::PoseSample {
        let [head, left_hand, right_hand, base] = self.parts.map(|t| t.map(into_pb));
        pb::PoseSample { head, left_hand, right_hand, base, capture_time: self.capture_time }
    }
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

/// An annotation's geometry (boundary points, point, box corners) moved by
/// `t`, its frame named `t.to_frame`. Non-spatial fields are kept.
pub(crate) fn annotation(a: &pb::Annotation, t: &NamedTransform) -> pb::Annotation {
    use pb::annotation::Geometry;
    let (iso, frame) = (&t.iso, t.to_frame.as_str());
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

/// A panorama's pose T_pano^{m_r} moved by `t` (from m_r); `None` if it is
/// malformed or not in `t`'s source frame.
pub(crate) fn panorama(p: &pb::Panorama, t: &NamedTransform) -> Option<pb::Panorama> {
    let pose = match &p.pose {
        Some(x) => Some(rigid(x, t)?),
        None => None,
    };
    Some(pb::Panorama { pose, ..p.clone() })
}

/// Projects a target pose onto the ground plane of m_r for a 3-DOF ground
/// robot. **Assumption: z is up in m_r** (ROS REP 103, as robot SLAM maps are):
/// the result keeps x and y, sets z = 0 and keeps only the yaw about z, taken
/// from the direction of the body x axis.
pub(crate) fn planar(iso: &Isometry3<f64>) -> Isometry3<f64> {
    let r = iso.rotation.to_rotation_matrix();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let t = iso.translation.vector;
    Isometry3::new(Vector3::new(t.x, t.y, 0.0), Vector3::z() * yaw)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use nalgebra::UnitQuaternion;

    use super::*;

    fn named(from: &str, to: &str, iso: Isometry3<f64>) -> NamedTransform {
        NamedTransform { from_frame: from.into(), to_frame: to.into(), iso }
    }

    /// T_{m_i}^{m_r}: 90° about z, then +1 m in x. T_{m_j}^{m_r}: 90° about x,
    /// then +2 m in y. The rotations do not commute and the translations are
    /// not along the axes, so any transform applied in the wrong direction or
    /// order gives another value than the hand-computed one.
    fn alignments() -> (Frame, Frame) {
        let i = Isometry3::from_parts(
            Vector3::new(1.0, 0.0, 0.0).into(),
            UnitQuaternion::from_scaled_axis(Vector3::z() * FRAC_PI_2),
        );
        let j = Isometry3::from_parts(
            Vector3::new(0.0, 2.0, 0.0).into(),
            UnitQuaternion::from_scaled_axis(Vector3::x() * FRAC_PI_2),
        );
        (Frame::aligned(named("m_i", "m_r", i)), Frame::aligned(named("m_j", "m_r", j)))
    }

    fn close(a: &pb::Vector3, b: [f64; 3]) -> bool {
        (a.x - b[0]).abs() < 1e-12 && (a.y - b[1]).abs() < 1e-12 && (a.z - b[2]).abs() < 1e-12
    }

    #[test]
    fn a_point_from_m_i_reaches_m_j_where_the_hand_computation_puts_it() {
        let (fi, fj) = alignments();
        // X^{m_i} = (1, 2, 3). Rz(90°) (x, y, z) = (-y, x, z): (-2, 1, 3); + (1, 0, 0):
        // X^{m_r} = (-1, 1, 3). X^{m_j} = Rx(90°)^T (X^{m_r} - (0, 2, 0)) with
        // Rx(90°)^T (x, y, z) = (x, z, -y): (-1, -1, 3) -> (-1, 3, 1).
        let a = pb::Annotation {
            geometry: Some(pb::annotation::Geometry::Point(pb::Vector3 { x: 1.0, y: 2.0, z: 3.0 })),
            ..Default::default()
        };
        let in_ref = annotation(&a, fi.local_to_ref().expect("aligned"));
        let in_j = annotation(&in_ref, fj.ref_to_local().expect("aligned"));
        let p = |a: &pb::Annotation| match &a.geometry {
            Some(pb::annotation::Geometry::Point(p)) => *p,
            other => panic!("not a point: {other:?}"),
        };
        assert!(close(&p(&in_ref), [-1.0, 1.0, 3.0]), "{:?}", p(&in_ref));
        assert!(close(&p(&in_j), [-1.0, 3.0, 1.0]), "{:?}", p(&in_j));
    }

    #[test]
    fn a_pose_from_m_i_reaches_m_j_where_the_hand_computation_puts_it() {
        let (fi, fj) = alignments();
        let head = pb::PoseSample {
            head: Some(convert::rigid_to_pb("head", "m_i", &Isometry3::translation(1.0, 2.0, 3.0))),
            ..Default::default()
        };
        let pose = Pose::parse(&head).expect("valid");
        let in_ref = pose.moved(fi.local_to_ref().expect("aligned")).expect("m_i -> m_r");
        let in_j = in_ref.moved(fj.ref_to_local().expect("aligned")).expect("m_r -> m_j").into_pb();
        let h = in_j.head.expect("head");
        assert_eq!((h.from_frame.as_str(), h.to_frame.as_str()), ("head", "m_j"));
        // The head's origin goes where the point above goes; its x axis turns
        // to +y in m_r (Rz) and to -z in m_j (Rx^T); its y axis to -x in m_r
        // and stays -x in m_j.
        assert!(close(h.translation.as_ref().expect("t"), [-1.0, 3.0, 1.0]), "{h:?}");
        let iso = convert::rigid("h", Some(&h)).expect("valid").iso;
        let x = iso.rotation * Vector3::x();
        let y = iso.rotation * Vector3::y();
        assert!((x - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "{x:?}");
        assert!((y - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12, "{y:?}");
        // Applying a transform the wrong way round is a frame error, not a value.
        assert!(pose.moved(fi.ref_to_local().expect("aligned")).is_err());
        assert!(in_ref.moved(fj.local_to_ref().expect("aligned")).is_err());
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
        let iso = Isometry3::new(Vector3::zeros(), Vector3::z() * FRAC_PI_2);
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
