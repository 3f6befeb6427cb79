//! The seeds of a request as backend pixels (thesis §3.3.2, §4.4): pixel seeds
//! are checked against the image and the ROI; 3D seeds (ray cast onto the
//! spatial mesh by the headset, Algorithm 1) are moved into the camera's map
//! frame (`X^m = T_s^m X^s`, the HMCI session alignment of §4.4), then
//! projected with `x = K distort([R|t] X)` (Eq. 3.2), `[R|t] = (T_c^m)^-1`.
//! Every seed that cannot be used is reported, never silently dropped.
//!
//! Pixel convention (the one of `sim.v1.Point2`, for every pixel a request
//! sends or a response returns): continuous coordinates, origin at the top-left
//! corner of the image, x right, y down; pixel (column i, row j) covers
//! `[i, i + 1) x [j, j + 1)` and its centre is `(i + 0.5, j + 0.5)`. Camera models
//! (`sim-geometry`, OpenCV intrinsics) put integer coordinates at pixel centres,
//! so a projected point `u` is the SIM pixel position `u + 0.5`
//! ([`PIXEL_CENTRE`]). A seed at `(x, y)` uses pixel `(floor x, floor y)`.
//! Error messages name the `SegmentRequest` fields they are about.

use nalgebra::{Isometry3, Point2, Point3};
use sim_geometry::camera::PinholeCamera;

use crate::types::{Roi, Seed};

/// Offset from camera-model pixel coordinates (integer = pixel centre) to SIM
/// pixel positions (integer = pixel corner): `sim = camera + PIXEL_CENTRE`.
pub const PIXEL_CENTRE: f64 = 0.5;

/// The SIM pixel position of the centre of pixel (x, y).
pub fn pixel_centre(x: u32, y: u32) -> Point2<f64> {
    Point2::new(f64::from(x) + PIXEL_CENTRE, f64::from(y) + PIXEL_CENTRE)
}

/// Where a seed is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeedPosition {
    /// Image position in the SIM pixel convention (see the module docs).
    Pixel(Point2<f64>),
    /// 3D point in the seed frame (projected by a [`Projector`]).
    Point(Point3<f64>),
}

/// One seed of a request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedSpec {
    pub positive: bool,
    pub position: SeedPosition,
}

/// Why a seed was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    OutsideImage,
    BehindCamera,
    OutsideRegionOfInterest,
}

/// A seed that was not used: its index in the request, why, and its pixel if it has one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejectedSeed {
    pub index: usize,
    pub reason: Rejection,
    pub pixel: Option<Point2<f64>>,
}

/// The seeds a backend gets (request order) and those rejected.
#[derive(Debug, Default)]
pub struct Resolved {
    pub seeds: Vec<Seed>,
    pub rejected: Vec<RejectedSeed>,
}

/// Why the seeds cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeedError {
    #[error("projection: required for 3D seeds")]
    NoProjection,
    #[error("projection.camera: intrinsics are for {camera_width}x{camera_height}, the image is {width}x{height}")]
    CameraSize { camera_width: u32, camera_height: u32, width: u32, height: u32 },
    #[error("region_of_interest: {}x{} at ({}, {}) does not lie inside the {width}x{height} image", roi.width, roi.height, roi.x, roi.y)]
    RoiOutside { roi: Roi, width: u32, height: u32 },
    /// Every positive seed was rejected (the message lists the rejections).
    #[error("seeds: no positive seed is left after rejecting {0}")]
    NoPositiveLeft(String),
}

/// Moves seed points into the camera frame and projects them (Eq. 3.2).
#[derive(Debug, Clone)]
pub struct Projector {
    camera: PinholeCamera,
    /// `T_s^m`: seed frame -> map frame.
    seed_to_map: Isometry3<f64>,
    /// `(T_c^m)^-1`: map frame -> camera frame.
    map_to_camera: Isometry3<f64>,
}

impl Projector {
    /// `camera` posed by `T_c^m` (`camera_to_map`); seed points are in a frame
    /// mapped into the map by `T_s^m` (`seed_to_map`, identity when they are
    /// already in the map frame).
    pub fn new(camera: PinholeCamera, camera_to_map: &Isometry3<f64>, seed_to_map: Isometry3<f64>) -> Self {
        Self { camera, seed_to_map, map_to_camera: camera_to_map.inverse() }
    }

    /// The SIM pixel position (corner origin, see the module docs) of a seed
    /// point, or None behind the camera.
    pub fn project(&self, x_s: &Point3<f64>) -> Option<Point2<f64>> {
        let u = self.camera.project(&(self.map_to_camera * (self.seed_to_map * *x_s)))?;
        Some(Point2::new(u.x + PIXEL_CENTRE, u.y + PIXEL_CENTRE))
    }
}

fn describe(r: &RejectedSeed, w: u32, h: u32) -> String {
    let at = r.pixel.map(|p| format!(" at ({:.1}, {:.1})", p.x, p.y)).unwrap_or_default();
    let why = match r.reason {
        Rejection::BehindCamera => "behind the camera".to_string(),
        Rejection::OutsideRegionOfInterest => "outside the region of interest".to_string(),
        Rejection::OutsideImage => format!("outside the {w}x{h} image"),
    };
    format!("seeds[{}] {why}{at}", r.index)
}

/// `roi`, which must lie inside the `w` x `h` image.
pub fn check_roi(roi: Option<Roi>, w: u32, h: u32) -> Result<Option<Roi>, SeedError> {
    let Some(r) = roi else { return Ok(None) };
    if r.width == 0
        || r.height == 0
        || u64::from(r.x) + u64::from(r.width) > u64::from(w)
        || u64::from(r.y) + u64::from(r.height) > u64::from(h)
    {
        return Err(SeedError::RoiOutside { roi: r, width: w, height: h });
    }
    Ok(Some(r))
}

/// Resolves every seed against a `w` x `h` image and the optional ROI; 3D
/// seeds need `projector`, whose camera must be for this image. Fails when no
/// positive seed is left.
pub fn resolve(
    specs: &[SeedSpec],
    projector: Option<&Projector>,
    w: u32,
    h: u32,
    roi: Option<Roi>,
) -> Result<Resolved, SeedError> {
    if specs.iter().any(|s| matches!(s.position, SeedPosition::Point(_))) {
        let p = projector.ok_or(SeedError::NoProjection)?;
        if (p.camera.width, p.camera.height) != (w, h) {
            return Err(SeedError::CameraSize {
                camera_width: p.camera.width,
                camera_height: p.camera.height,
                width: w,
                height: h,
            });
        }
    }
    let mut out = Resolved::default();
    let mut reject = |index, reason, pixel| out.rejected.push(RejectedSeed { index, reason, pixel });
    let mut seeds = Vec::with_capacity(specs.len());
    for (i, s) in specs.iter().enumerate() {
        let px = match (s.position, projector) {
            (SeedPosition::Pixel(p), _) => p,
            (SeedPosition::Point(x), Some(proj)) => match proj.project(&x) {
                Some(px) => px,
                None => {
                    reject(i, Rejection::BehindCamera, None);
                    continue;
                }
            },
            (SeedPosition::Point(_), None) => return Err(SeedError::NoProjection),
        };
        // Pixel (x, y) covers [x, x + 1) x [y, y + 1).
        let (x, y) = (px.x.floor(), px.y.floor());
        if !(x >= 0.0 && y >= 0.0 && x < f64::from(w) && y < f64::from(h)) {
            reject(i, Rejection::OutsideImage, Some(px));
            continue;
        }
        let (x, y) = (x as u32, y as u32);
        if roi.is_some_and(|r| !r.contains(x, y)) {
            reject(i, Rejection::OutsideRegionOfInterest, Some(px));
            continue;
        }
        seeds.push(if s.positive { Seed::pos(x, y) } else { Seed::neg(x, y) });
    }
    out.seeds = seeds;
    if !out.seeds.iter().any(Seed::is_positive) {
        let list: Vec<String> = out.rejected.iter().map(|r| describe(r, w, h)).collect();
        return Err(SeedError::NoPositiveLeft(list.join(", ")));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_geometry::camera::Distortion;

    #[test]
    fn projection_matches_the_camera_with_distortion() {
        let mut k = PinholeCamera::new(400.0, 400.0, 160.0, 120.0, 320, 240);
        k.distortion = Distortion { k1: -0.2, k2: 0.05, p1: 0.001, p2: -0.001, k3: 0.0 };
        let pose = Isometry3::translation(1.0, 0.0, 0.0);
        let align = Isometry3::translation(0.0, 0.5, 0.0);
        let proj = Projector::new(k, &pose, align);
        let x_s = Point3::new(1.3, -0.2, 2.0);
        let want = k.project(&(pose.inverse() * (align * x_s))).expect("in front");
        let got = proj.project(&x_s).expect("in front");
        assert!((got - want - nalgebra::Vector2::new(0.5, 0.5)).norm() < 1e-12);
        assert!(proj.project(&Point3::new(1.0, 0.0, -1.0)).is_none());
        let spec = [SeedSpec { positive: true, position: SeedPosition::Point(x_s) }];
        assert!(matches!(resolve(&spec, Some(&proj), 640, 480, None), Err(SeedError::CameraSize { .. })));
        assert_eq!(resolve(&spec, None, 320, 240, None).err(), Some(SeedError::NoProjection));
        let r = resolve(&spec, Some(&proj), 320, 240, None).expect("resolves");
        assert_eq!(r.seeds, vec![Seed::pos(want.x.round() as u32, want.y.round() as u32)]);
    }

    #[test]
    fn sub_pixel_seeds_use_the_pixel_they_fall_in() {
        let px = |x, y| SeedSpec { positive: true, position: SeedPosition::Pixel(Point2::new(x, y)) };
        let r = resolve(&[px(455.5, 160.5), px(455.99, 160.0), px(455.0, 160.99), px(0.0, 0.0)], None, 640, 480, None)
            .expect("resolves");
        assert_eq!(r.seeds, vec![Seed::pos(455, 160), Seed::pos(455, 160), Seed::pos(455, 160), Seed::pos(0, 0)]);
        assert_eq!(pixel_centre(455, 160), Point2::new(455.5, 160.5));
        let e =
            resolve(&[px(640.0, 10.0), px(-0.01, 10.0), px(639.99, 479.99)], None, 640, 480, None).expect("one left");
        assert_eq!(e.rejected.len(), 2);
        assert_eq!(e.seeds, vec![Seed::pos(639, 479)]);
    }

    #[test]
    fn rejections_are_reported() {
        let px = |positive, x, y| SeedSpec { positive, position: SeedPosition::Pixel(Point2::new(x, y)) };
        let roi = Some(Roi { x: 0, y: 0, width: 10, height: 10 });
        let e = resolve(&[px(true, 50.0, 5.0), px(true, 15.0, 15.0), px(false, 1.0, 1.0)], None, 20, 20, roi);
        assert_eq!(
            e.err(),
            Some(SeedError::NoPositiveLeft(
                "seeds[0] outside the 20x20 image at (50.0, 5.0), seeds[1] outside the region of interest at (15.0, 15.0)"
                    .into()
            ))
        );
        assert!(check_roi(Some(Roi { x: 15, y: 0, width: 10, height: 5 }), 20, 20).is_err());
    }
}
