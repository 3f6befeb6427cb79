//! Conversion between `sim.v1` measurement messages and the [`crate::measure`] types.

use nalgebra::{Point2, Point3};
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_geometry::mesh::TriMesh;
use sim_kit::convert::point3_to_pb;
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;

use crate::Error;
use crate::measure::{AreaMeasurement, crack::CrackMeasurement, plane_equation};

/// Intrinsics (already validated by `convert::pinhole`) as a camera model.
pub fn camera(k: &pb::PinholeIntrinsics) -> PinholeCamera {
    let d = k.distortion.as_ref().map_or(Distortion::NONE, |d| Distortion {
        k1: d.k1,
        k2: d.k2,
        p1: d.p1,
        p2: d.p2,
        k3: d.k3,
    });
    PinholeCamera { fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy, width: k.width, height: k.height, distortion: d }
}

/// Pixel ring.
pub fn ring2(p: &pb::Polygon2) -> Vec<Point2<f64>> {
    p.points.iter().map(|q| Point2::new(q.x, q.y)).collect()
}

/// The request's mesh as a validated `TriMesh`. A named mesh frame must be the
/// camera pose's `to_frame` (the frame the rays are cast in).
pub fn mesh(m: &pb::Mesh, surface_frame: &str) -> Result<TriMesh, Error> {
    if !m.frame.is_empty() && m.frame != surface_frame {
        return Err(InvalidRequest::Other(format!(
            "mesh.frame: {:?} is not the camera pose's to_frame {surface_frame:?}",
            m.frame
        ))
        .into());
    }
    let vertices = m.vertices.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect();
    let triangles = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    TriMesh::new(vertices, triangles).map_err(|e| InvalidRequest::Other(format!("mesh: {e}")).into())
}

fn ring3(points: &[Point3<f64>]) -> pb::Ring3 {
    pb::Ring3 { points: points.iter().map(point3_to_pb).collect() }
}

/// The 3D boundary as a `Polygon3` in `frame`.
pub fn polygon3(m: &AreaMeasurement, frame: &str) -> pb::Polygon3 {
    pb::Polygon3 {
        frame: frame.into(),
        exterior: Some(ring3(&m.exterior)),
        holes: m.holes.iter().map(|h| ring3(h)).collect(),
    }
}

/// Fills a `MeasureResponse` (rays of the crack pass are added to the totals).
pub fn response(m: &AreaMeasurement, crack: Option<&CrackMeasurement>, frame: &str) -> pb::MeasureResponse {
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
    }
}
