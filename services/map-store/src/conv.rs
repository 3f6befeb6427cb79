//! Conversions between `sim.v1` messages and store rows, with validation via
//! `sim_kit::convert`.

use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_store::Pose;
use sim_store::anchors::Pinhole;
use sim_store::wkb::P3;

use crate::error::{Error, invalid};

/// Longest frame name.
const MAX_FRAME: usize = 128;

fn frame(field: &str, f: &str) -> Result<(), Error> {
    if f.len() > MAX_FRAME {
        return invalid(format!("{field}: frame name longer than {MAX_FRAME} characters"));
    }
    Ok(())
}

/// A validated rigid transform as a stored pose (quaternion as sent, known unit).
pub fn pose(field: &str, t: Option<&pb::RigidTransform>) -> Result<Pose, Error> {
    let r = convert::rigid(field, t)?;
    frame(field, &r.from_frame)?;
    frame(field, &r.to_frame)?;
    let q = r.iso.rotation.quaternion();
    let v = r.iso.translation.vector;
    Ok(Pose {
        from_frame: r.from_frame,
        to_frame: r.to_frame,
        rotation: [q.w, q.i, q.j, q.k],
        translation: [v.x, v.y, v.z],
    })
}

/// The message form of a stored pose.
pub fn pose_pb(p: &Pose) -> pb::RigidTransform {
    pb::RigidTransform {
        from_frame: p.from_frame.clone(),
        to_frame: p.to_frame.clone(),
        rotation: Some(pb::Quaternion { w: p.rotation[0], x: p.rotation[1], y: p.rotation[2], z: p.rotation[3] }),
        translation: Some(vec3_pb(p.translation)),
    }
}

/// A finite point.
pub fn p3(field: &str, v: Option<&pb::Vector3>) -> Result<P3, Error> {
    let p = convert::point3(field, v)?;
    Ok([p.x, p.y, p.z])
}

/// The message form of a point.
pub fn vec3_pb(p: P3) -> pb::Vector3 {
    pb::Vector3 { x: p[0], y: p[1], z: p[2] }
}

/// A box with finite corners and `min <= max`; returns `(frame, min, max)`.
pub fn box3(field: &str, b: &pb::Box3) -> Result<(String, P3, P3), Error> {
    frame(field, &b.frame)?;
    let min = p3(&format!("{field}.min"), b.min.as_ref())?;
    let max = p3(&format!("{field}.max"), b.max.as_ref())?;
    if (0..3).any(|i| min[i] > max[i]) {
        return invalid(format!("{field}: min must not exceed max"));
    }
    Ok((b.frame.clone(), min, max))
}

/// The message form of a box.
pub fn box3_pb(frame: &str, min: P3, max: P3) -> pb::Box3 {
    pb::Box3 { frame: frame.to_string(), min: Some(vec3_pb(min)), max: Some(vec3_pb(max)) }
}

/// Validated pinhole intrinsics.
pub fn pinhole(field: &str, k: Option<&pb::PinholeIntrinsics>) -> Result<Pinhole, Error> {
    let k = convert::pinhole(field, k)?;
    let dim = |v: u32, f: &str| i32::try_from(v).map_err(|_| Error::Invalid(format!("{field}.{f}: too large")));
    Ok(Pinhole {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        width: dim(k.width, "width")?,
        height: dim(k.height, "height")?,
        distortion: k.distortion.map(|d| [d.k1, d.k2, d.p1, d.p2, d.k3]),
    })
}

/// The message form of stored intrinsics.
pub fn pinhole_pb(k: &Pinhole) -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        width: u32::try_from(k.width).unwrap_or(0),
        height: u32::try_from(k.height).unwrap_or(0),
        distortion: k.distortion.map(|d| pb::Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] }),
    }
}
