//! The one place `sim.v1` messages meet the library types of `sim-measure`
//! and `sim-segment` (requests are validated first, in [`crate::validate`]).

use nalgebra::{Point2, Point3};
use sim_kit::convert::point3_to_pb;
use sim_kit::names::AssetName;
use sim_measure::{AreaMeasurement, AssetInfo, CrackMeasurement, Plausibility, plane_equation};
use sim_proto::v1 as pb;
use sim_segment::Mode;
use sim_segment::boundary::Region;
use sim_segment::codec::Encoding;
use sim_segment::seeds::{RejectedSeed, Rejection};

/// The declared encoding of a validated `EncodedImage` (PNG or JPEG).
pub(crate) fn encoding(e: i32) -> Encoding {
    if e == pb::ImageEncoding::Png as i32 { Encoding::Png } else { Encoding::Jpeg }
}

pub(crate) fn mode(m: pb::SegmentationMode) -> Mode {
    match m {
        pb::SegmentationMode::ThinStructure => Mode::ThinStructure,
        pb::SegmentationMode::Region | pb::SegmentationMode::Unspecified => Mode::Region,
    }
}

/// A pixel ring in the SIM convention (`Point2`) as camera-model coordinates
/// (integer = pixel centre), the ones rays are cast through.
pub(crate) fn ring2(p: &pb::Polygon2) -> Vec<Point2<f64>> {
    p.points.iter().map(camera_px).collect()
}

/// A SIM pixel position (`Point2`, corner origin) as camera-model coordinates.
pub(crate) fn camera_px(q: &pb::Point2) -> Point2<f64> {
    let c = sim_segment::seeds::PIXEL_CENTRE;
    Point2::new(q.x - c, q.y - c)
}

/// A map asset as `sim_measure::surface` sees it.
pub(crate) fn asset_info(a: &pb::MapAsset) -> AssetInfo {
    AssetInfo {
        name: a.name.clone(),
        id: AssetName::parse("asset", &a.name).map(|n| n.asset().to_string()).unwrap_or_default(),
        media_type: a.media_type.clone(),
        created: a.create_time.as_ref().map_or((0, 0), |t| (t.seconds, t.nanos)),
        sha256: a.sha256.clone(),
        size_bytes: u64::try_from(a.size_bytes).unwrap_or(u64::MAX),
    }
}

/// A boundary of mask pixels (through their centres, camera-model coordinates)
/// in the SIM pixel convention (`Point2`: the centre of pixel (i, j) is (i + 0.5, j + 0.5)).
fn polygon(points: &[(f64, f64)]) -> pb::Polygon2 {
    let c = sim_segment::seeds::PIXEL_CENTRE;
    pb::Polygon2 { points: points.iter().map(|&(x, y)| pb::Point2 { x: x + c, y: y + c }).collect() }
}

pub(crate) fn region(r: &Region) -> pb::Region {
    pb::Region {
        exterior: Some(polygon(&r.exterior)),
        holes: r.holes.iter().map(|h| polygon(h)).collect(),
        pixel_area: i64::try_from(r.pixel_area).unwrap_or(i64::MAX),
    }
}

pub(crate) fn rejected(r: &RejectedSeed) -> pb::RejectedSeed {
    let reason = match r.reason {
        Rejection::OutsideImage => pb::SeedRejection::OutsideImage,
        Rejection::BehindCamera => pb::SeedRejection::BehindCamera,
        Rejection::OutsideRegionOfInterest => pb::SeedRejection::OutsideRegionOfInterest,
    };
    let pixel = r.pixel.map(|p| pb::Point2 { x: p.x, y: p.y });
    pb::RejectedSeed { index: i32::try_from(r.index).unwrap_or(i32::MAX), reason: reason as i32, pixel }
}

fn ring3(points: &[Point3<f64>]) -> pb::Ring3 {
    pb::Ring3 { points: points.iter().map(point3_to_pb).collect() }
}

/// The 3D boundary as a `Polygon3` in `frame`.
pub(crate) fn polygon3(m: &AreaMeasurement, frame: &str) -> pb::Polygon3 {
    pb::Polygon3 {
        frame: frame.into(),
        exterior: Some(ring3(&m.exterior)),
        holes: m.holes.iter().map(|h| ring3(h)).collect(),
    }
}

/// Fills a `MeasureResponse` (rays of the crack pass are added to the totals).
pub(crate) fn response(m: &AreaMeasurement, crack: Option<&CrackMeasurement>, frame: &str) -> pb::MeasureResponse {
    let (n, offset) = plane_equation(&m.plane);
    let (extra_total, extra_missed) = crack.map_or((0, 0), |c| (c.rays_total, c.rays_missed));
    let clamp = |v: usize| i32::try_from(v).unwrap_or(i32::MAX);
    pb::MeasureResponse {
        boundary: Some(polygon3(m, frame)),
        plane: Some(pb::Plane { normal: Some(pb::Vector3 { x: n.x, y: n.y, z: n.z }), offset }),
        area_m2: m.area_m2,
        perimeter_m: m.perimeter_m,
        plane_rms_residual_m: m.plane_rms_residual_m,
        working_distance_m: m.working_distance_m,
        gsd_mm_per_px: m.gsd_m_per_px * 1e3,
        area_uncertainty_m2: m.area_uncertainty_m2,
        rays_total: clamp(m.rays_total + extra_total),
        rays_missed: clamp(m.rays_missed + extra_missed),
        crack: crack.map(|c| pb::CrackMeasure {
            length_m: c.length_m,
            max_width_mm: c.max_width_mm,
            mean_width_mm: c.mean_width_mm,
        }),
        annotation: None,
        surface_area_m2: m.surface_area_m2,
        flags: Vec::new(),
        flag_detail: String::new(),
        annotation_withheld: false,
    }
}

/// The plausibility flags of a measurement on its response.
pub(crate) fn flags(resp: &mut pb::MeasureResponse, p: &Plausibility) {
    let mut f = Vec::new();
    if p.not_one_surface {
        f.push(pb::MeasureFlag::NotOneSurface as i32);
    }
    if p.covers_visible_surface {
        f.push(pb::MeasureFlag::CoversVisibleSurface as i32);
    }
    if p.rays_missed {
        f.push(pb::MeasureFlag::RaysMissed as i32);
    }
    resp.flags = f;
    resp.flag_detail = p.detail.clone();
}

/// The annotation to store for a measurement: the request's fields plus the
/// measured geometry and sizes.
pub(crate) fn annotation(
    mut a: pb::Annotation,
    m: &AreaMeasurement,
    crack: Option<&CrackMeasurement>,
    frame: &str,
) -> pb::Annotation {
    a.geometry = Some(pb::annotation::Geometry::Boundary(polygon3(m, frame)));
    a.area_m2 = m.area_m2;
    if let Some(c) = crack {
        a.length_m = c.length_m;
        a.max_width_mm = c.max_width_mm;
    }
    a
}
