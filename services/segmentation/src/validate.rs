//! Request validation: everything checkable before any pixel is decoded,
//! returned as the typed request the handler runs (parse, don't validate).

use nalgebra::{Isometry3, Point2, Point3};
use sim_geometry::NamedTransform;
use sim_geometry::area::shoelace_area;
use sim_geometry::camera::PinholeCamera;
use sim_geometry::mesh::TriMesh;
use sim_kit::convert;
use sim_kit::names::{InSite, InspectionName, MapName};
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;
use sim_segment::codec::Encoding;
use sim_segment::seeds::{Projector, SeedPosition, SeedSpec};
use sim_segment::{Mode, Roi};

use crate::{Error, proto_conv};

fn invalid(msg: impl Into<String>) -> Error {
    InvalidRequest::Other(msg.into()).into()
}

fn finite2(field: &str, p: &pb::Point2) -> Result<Point2<f64>, Error> {
    if p.x.is_finite() && p.y.is_finite() {
        Ok(Point2::new(p.x, p.y))
    } else {
        Err(invalid(format!("{field}: value is not finite")))
    }
}

/// Encoded bytes with their declared encoding.
#[derive(Debug)]
pub(crate) struct Encoded {
    pub(crate) encoding: Encoding,
    pub(crate) data: Vec<u8>,
}

fn encoded(field: &str, img: Option<pb::EncodedImage>, max_bytes: usize) -> Result<Encoded, Error> {
    convert::encoded_image(field, img.as_ref(), max_bytes)?;
    let img = img.unwrap_or_default();
    Ok(Encoded { encoding: proto_conv::encoding(img.encoding), data: img.data })
}

/// A validated `SegmentRequest`.
#[derive(Debug)]
pub(crate) struct Segment {
    pub(crate) image: Encoded,
    pub(crate) seeds: Vec<SeedSpec>,
    /// Set when a seed is a 3D point.
    pub(crate) projector: Option<Projector>,
    pub(crate) previous_mask: Option<Encoded>,
    pub(crate) mode: Mode,
    pub(crate) simplify_tolerance_px: f64,
    pub(crate) roi: Option<Roi>,
    pub(crate) backend: String,
}

pub(crate) fn segment(r: pb::SegmentRequest, max_bytes: usize) -> Result<Segment, Error> {
    let image = encoded("image", r.image, max_bytes)?;
    if r.seeds.is_empty() {
        return Err(invalid("seeds: at least one positive seed is required"));
    }
    let mut seeds = Vec::with_capacity(r.seeds.len());
    for (i, s) in r.seeds.iter().enumerate() {
        let label = convert::enum_value::<pb::SeedLabel>(&format!("seeds[{i}].label"), s.label, false)?;
        let position = match &s.position {
            Some(pb::seed::Position::Pixel(p)) => SeedPosition::Pixel(finite2(&format!("seeds[{i}].pixel"), p)?),
            Some(pb::seed::Position::Point(p)) => {
                SeedPosition::Point(convert::point3(&format!("seeds[{i}].point"), Some(p))?)
            }
            None => return Err(invalid(format!("seeds[{i}]: give a pixel or a 3D point"))),
        };
        seeds.push(SeedSpec { positive: label == pb::SeedLabel::Positive, position });
    }
    if !seeds.iter().any(|s| s.positive) {
        return Err(invalid("seeds: at least one positive seed is required"));
    }
    let projector = if seeds.iter().any(|s| matches!(s.position, SeedPosition::Point(_))) {
        let p = r.projection.as_ref().ok_or_else(|| invalid("projection: required for 3D seeds"))?;
        Some(projector(p)?)
    } else {
        None
    };
    let previous_mask = r.previous_mask.map(|m| encoded("previous_mask", Some(m), max_bytes)).transpose()?;
    let mode = proto_conv::mode(convert::enum_value("mode", r.mode, true)?);
    if !(r.simplify_tolerance_px.is_finite() && r.simplify_tolerance_px >= 0.0) {
        return Err(invalid("simplify_tolerance_px: must be a non-negative number"));
    }
    let roi = match r.region_of_interest {
        Some(roi) if roi.width == 0 || roi.height == 0 => {
            return Err(invalid("region_of_interest: width and height must be positive"));
        }
        Some(r) => Some(Roi { x: r.x, y: r.y, width: r.width, height: r.height }),
        None => None,
    };
    Ok(Segment {
        image,
        seeds,
        projector,
        previous_mask,
        mode,
        simplify_tolerance_px: r.simplify_tolerance_px,
        roi,
        backend: r.backend,
    })
}

/// The projection of 3D seeds; `seed_frame_to_map.to_frame` must be the camera pose's map frame.
fn projector(p: &pb::SeedProjection) -> Result<Projector, Error> {
    let camera = convert::camera("projection.camera", p.camera.as_ref())?;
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
    Ok(Projector::new(camera, &pose.iso, seed_to_map))
}

/// What a measurement is cast onto.
#[derive(Debug)]
pub(crate) enum Surface {
    /// The request's mesh, in the camera pose's `to_frame`.
    Mesh(TriMesh),
    /// A site map's mesh asset.
    Map(MapName),
}

/// Where to store the measurement as an annotation.
#[derive(Debug)]
pub(crate) struct AnnotationTarget {
    pub(crate) parent: InspectionName,
    pub(crate) annotation: pb::Annotation,
    pub(crate) request_id: String,
    /// Store even a flagged measurement.
    pub(crate) store_flagged: bool,
}

/// A validated `MeasureRequest`.
#[derive(Debug)]
pub(crate) struct Measure {
    pub(crate) exterior: Vec<Point2<f64>>,
    pub(crate) holes: Vec<Vec<Point2<f64>>>,
    pub(crate) camera: PinholeCamera,
    /// `T_c^m`: camera frame -> surface frame (`to_frame`).
    pub(crate) pose: NamedTransform,
    /// The crack mask (PNG) of a `CRACK` measurement.
    pub(crate) crack_mask: Option<Vec<u8>>,
    pub(crate) surface: Surface,
    pub(crate) annotation: Option<AnnotationTarget>,
}

impl Measure {
    /// The site the call touches (surface map or annotation parent), if any.
    pub(crate) fn site(&self) -> Option<&str> {
        match (&self.surface, &self.annotation) {
            (Surface::Map(m), _) => Some(m.site_id()),
            (_, Some(a)) => Some(a.parent.site_id()),
            _ => None,
        }
    }
}

pub(crate) fn measure(r: pb::MeasureRequest, max_bytes: usize) -> Result<Measure, Error> {
    let b = r.boundary.as_ref().ok_or_else(|| invalid("boundary: required"))?;
    if b.points.len() < 3 {
        return Err(invalid(format!("boundary: a boundary needs at least 3 points, got {}", b.points.len())));
    }
    let exterior = b
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| finite2(&format!("boundary.points[{i}]"), p).map(|_| proto_conv::camera_px(p)))
        .collect::<Result<Vec<_>, _>>()?;
    if (2.0 * shoelace_area(&exterior)).abs() < 1e-9 {
        return Err(invalid("boundary: the points are collinear (zero area)"));
    }
    let camera = convert::camera("camera", r.camera.as_ref())?;
    let pose = convert::rigid("camera_pose", r.camera_pose.as_ref())?;
    let kind = convert::enum_value::<pb::MeasureKind>("kind", r.kind, true)?;
    let surface = match r.surface {
        Some(pb::measure_request::Surface::Mesh(m)) => Surface::Mesh(mesh(m, &pose.to_frame)?),
        Some(pb::measure_request::Surface::Map(name)) => Surface::Map(MapName::parse("map", &name)?),
        None => return Err(invalid("surface: give a mesh or a map")),
    };
    let annotation = if r.annotation_parent.is_empty() {
        None
    } else {
        let parent = InspectionName::parse("annotation_parent", &r.annotation_parent)?;
        if let Surface::Map(m) = &surface
            && m.site_id() != parent.site_id()
        {
            return Err(invalid("annotation_parent: must be in the same site as map"));
        }
        Some(AnnotationTarget {
            parent,
            annotation: r.annotation.unwrap_or_default(),
            request_id: r.request_id,
            store_flagged: r.store_flagged,
        })
    };
    let crack_mask = if kind == pb::MeasureKind::Crack {
        let img = encoded("mask", r.mask, max_bytes)?;
        if img.encoding != Encoding::Png {
            return Err(invalid("mask.encoding: crack masks must be PNG"));
        }
        Some(img.data)
    } else {
        None
    };
    Ok(Measure {
        exterior,
        holes: r.holes.iter().map(proto_conv::ring2).collect(),
        camera,
        pose,
        crack_mask,
        surface,
        annotation,
    })
}

/// The request's mesh; a named mesh frame must be the camera pose's
/// `to_frame` (the frame the rays are cast in).
fn mesh(m: pb::Mesh, surface_frame: &str) -> Result<TriMesh, Error> {
    if !m.vertices.len().is_multiple_of(3) || !m.indices.len().is_multiple_of(3) || m.indices.is_empty() {
        return Err(invalid("mesh: vertices and indices must be non-empty multiples of 3"));
    }
    if m.vertices.iter().any(|v| !v.is_finite()) {
        return Err(invalid("mesh.vertices: value is not finite"));
    }
    let n = (m.vertices.len() / 3) as u64;
    if m.indices.iter().any(|&i| u64::from(i) >= n) {
        return Err(invalid(format!("mesh.indices: index out of range (mesh has {n} vertices)")));
    }
    if !m.frame.is_empty() && m.frame != surface_frame {
        return Err(invalid(format!("mesh.frame: {:?} is not the camera pose's to_frame {surface_frame:?}", m.frame)));
    }
    let vertices = m.vertices.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect();
    let triangles = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    TriMesh::new(vertices, triangles).map_err(|e| invalid(format!("mesh: {e}")))
}
