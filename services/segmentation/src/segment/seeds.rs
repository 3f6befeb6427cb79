//! Seeds of a `Segment` request as backend pixels: pixel seeds are checked
//! against the image and the ROI; 3D seeds are moved into the camera's map
//! frame (`X^m = T_s^m X^s`, the HMCI session alignment of §4.4), then
//! projected with `x = K distort([R|t] X)` (Eq. 3.2), `[R|t] = (T_c^m)^-1`.
//! Every seed that cannot be used is reported, never silently dropped.

use nalgebra::{Isometry3, Point2, Point3};
use sim_geometry::camera::PinholeCamera;
use sim_kit::convert;
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;
use sim_segment::{Roi, Seed};

use crate::{Error, proto_conv};

/// The seeds a backend gets, plus what the response reports about them.
#[derive(Debug, Default)]
pub struct Resolved {
    /// Accepted seeds in request order.
    pub seeds: Vec<Seed>,
    /// The accepted seeds' pixels (as given to the backend).
    pub pixels: Vec<pb::Point2>,
    pub rejected: Vec<pb::RejectedSeed>,
}

fn invalid(msg: String) -> Error {
    InvalidRequest::Other(msg).into()
}

/// Moves seed points into the camera frame and projects them.
#[derive(Debug, Clone)]
pub struct Projector {
    camera: PinholeCamera,
    /// `T_s^m`: seed frame -> map frame (identity when the request has none).
    seed_to_map: Isometry3<f64>,
    /// `(T_c^m)^-1`: map frame -> camera frame.
    map_to_camera: Isometry3<f64>,
}

impl Projector {
    /// Validated from `projection`; the intrinsics must be for a `w` x `h` image and
    /// `seed_frame_to_map.to_frame` must be the camera pose's map frame.
    pub fn new(p: Option<&pb::SeedProjection>, w: u32, h: u32) -> Result<Self, Error> {
        let p = p.ok_or_else(|| invalid("projection: required for 3D seeds".into()))?;
        let k = convert::pinhole("projection.camera", p.camera.as_ref())?;
        if (k.width, k.height) != (w, h) {
            return Err(invalid(format!(
                "projection.camera: intrinsics are for {}x{}, the image is {w}x{h}",
                k.width, k.height
            )));
        }
        let pose = convert::rigid("projection.camera_pose", p.camera_pose.as_ref())?;
        let seed_to_map = match &p.seed_frame_to_map {
            Some(t) => {
                let t = convert::rigid("projection.seed_frame_to_map", Some(t))?;
                if t.to_frame != pose.to_frame {
                    return Err(invalid(format!(
                        "projection.seed_frame_to_map: to_frame {:?} is not the camera pose's map frame {:?}",
                        t.to_frame, pose.to_frame
                    )));
                }
                t.iso
            }
            None => Isometry3::identity(),
        };
        Ok(Self { camera: proto_conv::camera(&k), seed_to_map, map_to_camera: pose.iso.inverse() })
    }

    /// The pixel of a seed point, or None behind the camera.
    pub fn project(&self, x_s: &Point3<f64>) -> Option<Point2<f64>> {
        self.camera.project(&(self.map_to_camera * (self.seed_to_map * *x_s)))
    }
}

fn reject(out: &mut Resolved, index: usize, reason: pb::SeedRejection, px: Option<Point2<f64>>) {
    let pixel = px.map(|p| pb::Point2 { x: p.x, y: p.y });
    out.rejected.push(pb::RejectedSeed { index: index as i32, reason: reason as i32, pixel });
}

fn describe(r: &pb::RejectedSeed, w: u32, h: u32) -> String {
    let at = r.pixel.as_ref().map(|p| format!(" at ({:.1}, {:.1})", p.x, p.y)).unwrap_or_default();
    let why = match pb::SeedRejection::try_from(r.reason) {
        Ok(pb::SeedRejection::BehindCamera) => "behind the camera".to_string(),
        Ok(pb::SeedRejection::OutsideRegionOfInterest) => "outside the region of interest".to_string(),
        _ => format!("outside the {w}x{h} image"),
    };
    format!("seeds[{}] {why}{at}", r.index)
}

/// Resolves every seed of `r` (already validated) against a `w` x `h` image and
/// the optional ROI. Fails with INVALID_ARGUMENT when no positive seed is left.
pub fn resolve(r: &pb::SegmentRequest, w: u32, h: u32, roi: Option<Roi>) -> Result<Resolved, Error> {
    let needs_projection = r.seeds.iter().any(|s| matches!(s.position, Some(pb::seed::Position::Point(_))));
    let projector = if needs_projection { Some(Projector::new(r.projection.as_ref(), w, h)?) } else { None };
    let mut out = Resolved::default();
    for (i, s) in r.seeds.iter().enumerate() {
        let positive = convert::enum_value::<pb::SeedLabel>(&format!("seeds[{i}].label"), s.label, false)?
            == pb::SeedLabel::Positive;
        let px = match (&s.position, &projector) {
            (Some(pb::seed::Position::Pixel(p)), _) => Point2::new(p.x, p.y),
            (Some(pb::seed::Position::Point(p)), Some(proj)) => {
                let x = convert::point3(&format!("seeds[{i}].point"), Some(p))?;
                match proj.project(&x) {
                    Some(px) => px,
                    None => {
                        reject(&mut out, i, pb::SeedRejection::BehindCamera, None);
                        continue;
                    }
                }
            }
            _ => return Err(invalid(format!("seeds[{i}]: give a pixel or a 3D point"))),
        };
        // Pixel (x, y) covers [x - 1/2, x + 1/2) x [y - 1/2, y + 1/2).
        let (x, y) = (px.x.round(), px.y.round());
        if !(x >= 0.0 && y >= 0.0 && x < f64::from(w) && y < f64::from(h)) {
            reject(&mut out, i, pb::SeedRejection::OutsideImage, Some(px));
            continue;
        }
        let (x, y) = (x as u32, y as u32);
        if roi.is_some_and(|r| !r.contains(x, y)) {
            reject(&mut out, i, pb::SeedRejection::OutsideRegionOfInterest, Some(px));
            continue;
        }
        out.seeds.push(if positive { Seed::pos(x, y) } else { Seed::neg(x, y) });
        out.pixels.push(pb::Point2 { x: f64::from(x), y: f64::from(y) });
    }
    if !out.seeds.iter().any(Seed::is_positive) {
        let list: Vec<String> = out.rejected.iter().map(|r| describe(r, w, h)).collect();
        return Err(invalid(format!("seeds: no positive seed is left after rejecting {}", list.join(", "))));
    }
    Ok(out)
}

/// The request's ROI, which must lie inside the `w` x `h` image.
pub fn roi(r: Option<&pb::PixelRect>, w: u32, h: u32) -> Result<Option<Roi>, Error> {
    let Some(r) = r else { return Ok(None) };
    if r.width == 0
        || r.height == 0
        || u64::from(r.x) + u64::from(r.width) > u64::from(w)
        || u64::from(r.y) + u64::from(r.height) > u64::from(h)
    {
        return Err(invalid(format!(
            "region_of_interest: {}x{} at ({}, {}) does not lie inside the {w}x{h} image",
            r.width, r.height, r.x, r.y
        )));
    }
    Ok(Some(Roi { x: r.x, y: r.y, width: r.width, height: r.height }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_matches_the_camera_with_distortion() {
        let k = pb::PinholeIntrinsics {
            fx: 400.0,
            fy: 400.0,
            cx: 160.0,
            cy: 120.0,
            width: 320,
            height: 240,
            distortion: Some(pb::Distortion { k1: -0.2, k2: 0.05, p1: 0.001, p2: -0.001, k3: 0.0 }),
        };
        let pose = Isometry3::translation(1.0, 0.0, 0.0);
        let align = Isometry3::translation(0.0, 0.5, 0.0);
        let p = pb::SeedProjection {
            camera: Some(k.clone()),
            camera_pose: Some(convert::rigid_to_pb("c_r", "m_r", &pose)),
            seed_frame_to_map: Some(convert::rigid_to_pb("m_q", "m_r", &align)),
        };
        let proj = Projector::new(Some(&p), 320, 240).expect("projector");
        let x_s = Point3::new(1.3, -0.2, 2.0);
        let want = proto_conv::camera(&k).project(&(pose.inverse() * (align * x_s))).expect("in front");
        let got = proj.project(&x_s).expect("in front");
        assert!((got - want).norm() < 1e-12);
        assert!(proj.project(&Point3::new(1.0, 0.0, -1.0)).is_none());
        assert!(Projector::new(Some(&p), 640, 480).is_err());
    }
}
