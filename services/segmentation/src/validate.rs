//! Request validation: everything checkable before any pixel is decoded.

use sim_kit::convert::{self};
use sim_kit::names;
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;

use crate::Error;

fn invalid(msg: String) -> Error {
    InvalidRequest::Other(msg).into()
}

fn finite2(field: &str, p: &pb::Point2) -> Result<(), Error> {
    if p.x.is_finite() && p.y.is_finite() { Ok(()) } else { Err(invalid(format!("{field}: value is not finite"))) }
}

pub fn segment(r: &pb::SegmentRequest, max_bytes: usize) -> Result<(), Error> {
    convert::encoded_image("image", r.image.as_ref(), max_bytes)?;
    if r.seeds.is_empty() {
        return Err(invalid("seeds: at least one positive seed is required".into()));
    }
    let mut positives = 0;
    let mut needs_projection = false;
    for (i, s) in r.seeds.iter().enumerate() {
        let label = convert::enum_value::<pb::SeedLabel>(&format!("seeds[{i}].label"), s.label, false)?;
        positives += usize::from(label == pb::SeedLabel::Positive);
        match &s.position {
            Some(pb::seed::Position::Pixel(p)) => finite2(&format!("seeds[{i}].pixel"), p)?,
            Some(pb::seed::Position::Point(p)) => {
                convert::vector3(&format!("seeds[{i}].point"), Some(p))?;
                needs_projection = true;
            }
            None => return Err(invalid(format!("seeds[{i}]: give a pixel or a 3D point"))),
        }
    }
    if positives == 0 {
        return Err(invalid("seeds: at least one positive seed is required".into()));
    }
    if needs_projection {
        let p = r.projection.as_ref().ok_or_else(|| invalid("projection: required for 3D seeds".into()))?;
        convert::pinhole("projection.camera", p.camera.as_ref())?;
        convert::rigid("projection.camera_pose", p.camera_pose.as_ref())?;
        if p.seed_frame_to_map.is_some() {
            convert::rigid("projection.seed_frame_to_map", p.seed_frame_to_map.as_ref())?;
        }
    }
    if r.previous_mask.is_some() {
        convert::encoded_image("previous_mask", r.previous_mask.as_ref(), max_bytes)?;
    }
    convert::enum_value::<pb::SegmentationMode>("mode", r.mode, true)?;
    if !(r.simplify_tolerance_px.is_finite() && r.simplify_tolerance_px >= 0.0) {
        return Err(invalid("simplify_tolerance_px: must be a non-negative number".into()));
    }
    if let Some(roi) = &r.region_of_interest {
        if roi.width == 0 || roi.height == 0 {
            return Err(invalid("region_of_interest: width and height must be positive".into()));
        }
    }
    Ok(())
}

/// Returns the site of the surface map or annotation parent, if any.
pub fn measure(r: &pb::MeasureRequest) -> Result<Option<String>, Error> {
    let b = r.boundary.as_ref().ok_or_else(|| invalid("boundary: required".into()))?;
    if b.points.len() < 3 {
        return Err(invalid(format!("boundary: a boundary needs at least 3 points, got {}", b.points.len())));
    }
    for (i, p) in b.points.iter().enumerate() {
        finite2(&format!("boundary.points[{i}]"), p)?;
    }
    if collinear(&b.points) {
        return Err(invalid("boundary: the points are collinear (zero area)".into()));
    }
    convert::pinhole("camera", r.camera.as_ref())?;
    convert::rigid("camera_pose", r.camera_pose.as_ref())?;
    convert::enum_value::<pb::MeasureKind>("kind", r.kind, true)?;
    let mut site = None;
    match &r.surface {
        Some(pb::measure_request::Surface::Mesh(m)) => {
            if m.vertices.len() % 3 != 0 || m.indices.len() % 3 != 0 || m.indices.is_empty() {
                return Err(invalid("mesh: vertices and indices must be non-empty multiples of 3".into()));
            }
            if m.vertices.iter().any(|v| !v.is_finite()) {
                return Err(invalid("mesh.vertices: value is not finite".into()));
            }
            let n = (m.vertices.len() / 3) as u64;
            if m.indices.iter().any(|&i| u64::from(i) >= n) {
                return Err(invalid(format!("mesh.indices: index out of range (mesh has {n} vertices)")));
            }
        }
        Some(pb::measure_request::Surface::Map(name)) => {
            site = Some(names::parse("map", name, &["sites", "maps"], false)?[0].to_string());
        }
        None => return Err(invalid("surface: give a mesh or a map".into())),
    }
    if !r.annotation_parent.is_empty() {
        let s =
            names::parse("annotation_parent", &r.annotation_parent, &["sites", "inspections"], false)?[0].to_string();
        if site.as_ref().is_some_and(|x| *x != s) {
            return Err(invalid("annotation_parent: must be in the same site as map".into()));
        }
        site = Some(s);
    }
    Ok(site)
}

fn collinear(pts: &[pb::Point2]) -> bool {
    let a = &pts[0];
    let mut twice_area = 0.0;
    for w in pts.windows(2) {
        twice_area += (w[0].x - a.x) * (w[1].y - a.y) - (w[1].x - a.x) * (w[0].y - a.y);
    }
    twice_area.abs() < 1e-9
}
