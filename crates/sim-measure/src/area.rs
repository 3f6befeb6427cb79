//! Area of a defect boundary on the surface mesh (thesis §3.3.1, Algorithm 1,
//! Eq. 3.1-3.5).
//!
//! Pipeline of [`measure_area`]:
//! 1. every boundary pixel `x_s` (exterior and holes) is back-projected,
//!    `X(λ) = C + λ V`, `V = P⁺ x_s` (Eq. 3.3, lens distortion removed), and
//!    intersected with the surface mesh `M_s` through a BVH ([`crate::raycast`]);
//!    misses are dropped from the ring and counted;
//! 2. a best-fit reference plane is fitted to the 3D boundary `X_s` (total
//!    least squares), the points are mapped to plane coordinates
//!    `y_s = T (X_s − X̄_s)` (Eq. 3.4) and the area is the shoelace sum (Eq. 3.5),
//!    holes subtracted;
//! 3. if the boundary is not planar the mesh surface area inside it is
//!    reported instead (see [`PLANARITY_REL`]);
//! 4. working distance, ground sample distance and a one-sigma area
//!    uncertainty (see [`area_uncertainty`]) qualify the number.

use nalgebra::{Point2, Point3, Unit, Vector3};
use sim_geometry::area::{Plane, measure_polygon_with_holes, surface_area_inside};
use sim_geometry::bvh::Bvh;

use crate::MeasureError;
use crate::raycast::{self, PosedCamera};

/// One-sigma boundary localisation error of a segmentation contour, pixels
/// (pixel-accurate masks are good to about half to one pixel).
pub const BOUNDARY_SIGMA_PX: f64 = 0.7;

/// A boundary is treated as non-planar when the plane-fit rms residual exceeds
/// this fraction of the region's linear size `sqrt(A_planar)`; its area is then
/// the mesh surface area inside it (`surface_area_inside`). 5% keeps 1-2 cm
/// sensor noise on metre-sized regions planar while catching regions that
/// wrap around an edge or a column.
pub const PLANARITY_REL: f64 = 0.05;

/// Result of [`measure_area`]; all lengths in metres, points in the surface frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaMeasurement {
    /// 3D exterior ring `X_s` (hits only, in boundary order).
    pub exterior: Vec<Point3<f64>>,
    /// 3D hole rings (holes with fewer than 3 hits are dropped).
    pub holes: Vec<Vec<Point3<f64>>>,
    /// Best-fit reference plane, normal oriented towards the camera.
    pub plane: Plane,
    /// Planar area |Eq. 3.5| minus holes, m².
    pub planar_area_m2: f64,
    /// Mesh surface area inside the boundary; `Some` only for non-planar boundaries.
    pub surface_area_m2: Option<f64>,
    /// The reported area: `surface_area_m2` if set, else `planar_area_m2`.
    pub area_m2: f64,
    /// Projected perimeter, exterior plus holes, m.
    pub perimeter_m: f64,
    /// RMS point-to-plane distance of the 3D boundary, m.
    pub plane_rms_residual_m: f64,
    /// Mean camera-to-boundary distance `mean |X_s − C|`, m.
    pub working_distance_m: f64,
    /// Ground sample distance at the working distance, `d / f`, metres per pixel.
    pub gsd_m_per_px: f64,
    /// One-sigma area uncertainty, m² ([`area_uncertainty`]).
    pub area_uncertainty_m2: f64,
    /// Boundary rays cast (exterior + holes).
    pub rays_total: usize,
    /// Boundary rays that missed the mesh.
    pub rays_missed: usize,
}

/// One-sigma area uncertainty (m²):
///
/// `σ_A = sqrt( (P · g · σ_px)² + (P · r)² / N )`
///
/// with `P` the perimeter (m), `g` the ground sample distance (m/px), `σ_px`
/// = [`BOUNDARY_SIGMA_PX`], `r` the plane-fit rms residual (m) and `N` the
/// number of boundary hits. The first term is a boundary shifted along its
/// normal by the contour's localisation error (a systematic dilation/erosion,
/// hence proportional to `P`, not `P/√N`); the second treats each point's
/// departure from the plane (sensor noise) as an independent in-plane shift
/// of that vertex, whose area effect over `N` vertices is `P · r / √N`. Both are
/// one sigma and independent, so they add in quadrature. (Systematic curvature
/// is not noise: such boundaries are caught by [`PLANARITY_REL`] and measured
/// on the mesh surface instead.)
pub fn area_uncertainty(perimeter_m: f64, gsd_m_per_px: f64, rms_residual_m: f64, points: usize) -> f64 {
    let loc = perimeter_m * gsd_m_per_px * BOUNDARY_SIGMA_PX;
    let res = perimeter_m * rms_residual_m / (points.max(1) as f64).sqrt();
    loc.hypot(res)
}

/// Keeps the hits of a cast ring in order; returns `(points, misses)`.
fn hits_of(cast: Vec<raycast::CastPoint>) -> (Vec<Point3<f64>>, usize) {
    let n = cast.len();
    let pts: Vec<Point3<f64>> = cast.into_iter().flatten().collect();
    let missed = n - pts.len();
    (pts, missed)
}

/// Measures a boundary (exterior + holes, pixels) seen by `cam` on the mesh of
/// `bvh` (see the module docs for the pipeline and formulas).
pub fn measure_area(
    bvh: &Bvh,
    cam: &PosedCamera,
    exterior_px: &[Point2<f64>],
    holes_px: &[Vec<Point2<f64>>],
) -> Result<AreaMeasurement, MeasureError> {
    let total = exterior_px.len() + holes_px.iter().map(Vec::len).sum::<usize>();
    let (exterior, mut missed, holes) = {
        let _span = tracing::debug_span!("segmentation.measure.raycast", rays = total).entered();
        let (ext, mut missed) = hits_of(raycast::cast_pixels(bvh, cam, exterior_px));
        let mut holes = Vec::with_capacity(holes_px.len());
        for h in holes_px {
            let (pts, m) = hits_of(raycast::cast_pixels(bvh, cam, h));
            missed += m;
            holes.push(pts);
        }
        (ext, missed, holes)
    };
    if exterior.len() < 3 {
        return Err(MeasureError::SurfaceNotCovered { hits: exterior.len(), total: exterior_px.len() });
    }
    let holes: Vec<Vec<Point3<f64>>> = holes
        .into_iter()
        .filter(|h| {
            let keep = h.len() >= 3;
            if !keep {
                missed += h.len(); // a hole that cannot be measured does not count as measured
            }
            keep
        })
        .collect();

    let pm = {
        let _span = tracing::debug_span!("segmentation.measure.plane_fit", points = exterior.len()).entered();
        measure_polygon_with_holes(&exterior, &holes).map_err(|_| MeasureError::Degenerate)?
    };
    let center = cam.center();
    let mut plane = pm.plane;
    if plane.signed_distance(&center) < 0.0 {
        plane.normal = Unit::new_unchecked(-plane.normal.into_inner());
        plane.v_axis = Unit::new_unchecked(-plane.v_axis.into_inner());
    }
    let all = exterior.iter().chain(holes.iter().flatten());
    let n_hits = exterior.len() + holes.iter().map(Vec::len).sum::<usize>();
    let working_distance_m = all.map(|p| (p - center).norm()).sum::<f64>() / n_hits as f64;
    let gsd_m_per_px = working_distance_m / cam.focal_px();

    let non_planar = pm.rms_residual_m > PLANARITY_REL * pm.area_m2.sqrt();
    let surface_area_m2 = if non_planar {
        let _span = tracing::debug_span!("segmentation.measure.surface_area").entered();
        let max_offset = 2.0 * pm.max_residual_m + 4.0 * gsd_m_per_px;
        surface_area_inside(bvh.mesh(), &exterior, max_offset).ok().map(|s| {
            // Holes are taken off at their planar size (the surface inside a
            // hole of a non-planar region is not separated out).
            let holes_planar = pm_holes_area(&plane, &holes);
            (s.area_m2 - holes_planar).max(0.0)
        })
    } else {
        None
    };
    let area_m2 = surface_area_m2.unwrap_or(pm.area_m2);
    Ok(AreaMeasurement {
        exterior,
        holes,
        plane,
        planar_area_m2: pm.area_m2,
        surface_area_m2,
        area_m2,
        perimeter_m: pm.perimeter_m,
        plane_rms_residual_m: pm.rms_residual_m,
        working_distance_m,
        gsd_m_per_px,
        area_uncertainty_m2: area_uncertainty(pm.perimeter_m, gsd_m_per_px, pm.rms_residual_m, n_hits),
        rays_total: total,
        rays_missed: missed,
    })
}

fn pm_holes_area(plane: &Plane, holes: &[Vec<Point3<f64>>]) -> f64 {
    holes.iter().map(|h| sim_geometry::area::shoelace_area(&sim_geometry::area::project_to_plane(plane, h)).abs()).sum()
}

/// The plane as `n · x = offset` (unit normal towards the camera).
pub fn plane_equation(plane: &Plane) -> (Vector3<f64>, f64) {
    let n = plane.normal.into_inner();
    (n, n.dot(&plane.centroid.coords))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use sim_geometry::camera::PinholeCamera;
    use sim_geometry::mesh::TriMesh;

    fn wall(z: f64) -> Bvh {
        let v = vec![
            Point3::new(-5.0, -5.0, z),
            Point3::new(5.0, -5.0, z),
            Point3::new(5.0, 5.0, z),
            Point3::new(-5.0, 5.0, z),
        ];
        Bvh::build(&TriMesh { vertices: v, triangles: vec![[0, 1, 2], [0, 2, 3]] })
    }

    fn cam() -> PosedCamera {
        PosedCamera::new(PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480), Isometry3::identity())
    }

    fn square(c: f64, h: f64) -> Vec<Point2<f64>> {
        vec![Point2::new(c - h, c - h), Point2::new(c + h, c - h), Point2::new(c + h, c + h), Point2::new(c - h, c + h)]
    }

    #[test]
    fn fronto_parallel_square_with_hole() {
        // 100 px at 2 m with f = 500 is 0.4 m; hole 50 px = 0.2 m.
        let ext = vec![
            Point2::new(270.0, 190.0),
            Point2::new(370.0, 190.0),
            Point2::new(370.0, 290.0),
            Point2::new(270.0, 290.0),
        ];
        let hole = vec![
            Point2::new(295.0, 215.0),
            Point2::new(345.0, 215.0),
            Point2::new(345.0, 265.0),
            Point2::new(295.0, 265.0),
        ];
        let m = measure_area(&wall(2.0), &cam(), &ext, &[hole]).expect("measures");
        assert!((m.area_m2 - (0.16 - 0.04)).abs() < 1e-9, "{}", m.area_m2);
        assert!((m.perimeter_m - 2.4).abs() < 1e-9);
        assert!(m.surface_area_m2.is_none());
        assert!(m.plane.normal.z < 0.0, "normal faces the camera");
        assert!((m.gsd_m_per_px - m.working_distance_m / 500.0).abs() < 1e-12);
        let (n, off) = plane_equation(&m.plane);
        assert!((n.dot(&Vector3::new(0.0, 0.0, 2.0)) - off).abs() < 1e-9);
        assert_eq!((m.rays_total, m.rays_missed), (8, 0));
    }

    #[test]
    fn misses_are_counted_and_all_miss_is_an_error() {
        let tilted = PosedCamera::new(
            PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480),
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0)),
        );
        let mut ring = square(240.0, 50.0);
        ring.push(Point2::new(-4000.0, 240.0)); // far outside: misses the 10 m wall
        let m = measure_area(&wall(2.0), &tilted, &ring, &[]).expect("measures");
        assert_eq!((m.rays_total, m.rays_missed), (5, 1));
        let behind = measure_area(&wall(-2.0), &tilted, &square(240.0, 50.0), &[]);
        assert_eq!(behind, Err(MeasureError::SurfaceNotCovered { hits: 0, total: 4 }));
    }

    #[test]
    fn collinear_hits_are_degenerate() {
        // A 2 nm wide strip along x at y = 0, z = 2: only rays with v = cy hit it.
        let v = vec![
            Point3::new(-5.0, -1e-9, 2.0),
            Point3::new(5.0, -1e-9, 2.0),
            Point3::new(5.0, 1e-9, 2.0),
            Point3::new(-5.0, 1e-9, 2.0),
        ];
        let strip = Bvh::build(&TriMesh { vertices: v, triangles: vec![[0, 1, 2], [0, 2, 3]] });
        let ring = [(300.0, 240.0), (320.0, 240.0), (340.0, 240.0), (320.0, 300.0)].map(|(x, y)| Point2::new(x, y));
        assert_eq!(measure_area(&strip, &cam(), &ring, &[]), Err(MeasureError::Degenerate));
    }

    #[test]
    fn non_planar_boundary_reports_surface_area() {
        // A roof ridge: two planes at 45° meeting along x = 0, apex towards the camera.
        let v = vec![
            Point3::new(-1.0, -1.0, 3.0),
            Point3::new(0.0, -1.0, 2.0),
            Point3::new(0.0, 1.0, 2.0),
            Point3::new(-1.0, 1.0, 3.0),
            Point3::new(1.0, -1.0, 3.0),
            Point3::new(1.0, 1.0, 3.0),
        ];
        let ridge = Bvh::build(&TriMesh { vertices: v, triangles: vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]] });
        // Square boundary of x in [-0.5, 0.5], y in [-0.5, 0.5] on the ridge, densely sampled.
        let mut ring = Vec::new();
        let side = |t: f64| -0.5 + t;
        for k in 0..40 {
            ring.push((side(f64::from(k) / 40.0), -0.5));
        }
        for k in 0..40 {
            ring.push((0.5, side(f64::from(k) / 40.0)));
        }
        for k in 0..40 {
            ring.push((-side(f64::from(k) / 40.0), 0.5));
        }
        for k in 0..40 {
            ring.push((-0.5, -side(f64::from(k) / 40.0)));
        }
        let px: Vec<Point2<f64>> = ring
            .iter()
            .map(|&(x, y): &(f64, f64)| {
                let z = 2.0 + x.abs();
                Point2::new(320.0 + 500.0 * x / z, 240.0 + 500.0 * y / z)
            })
            .collect();
        let m = measure_area(&ridge, &cam(), &px, &[]).expect("measures");
        let truth = 2.0f64.sqrt(); // 1 m x 1 m footprint on 45° faces
        let s = m.surface_area_m2.expect("non-planar: surface area reported");
        assert!((s - truth).abs() / truth < 0.01, "surface {s} vs {truth}");
        assert_eq!(m.area_m2, s);
        assert!(m.planar_area_m2 < 1.2, "the plane fit under-reads: {}", m.planar_area_m2);
    }

    #[test]
    fn uncertainty_formula() {
        assert!((area_uncertainty(2.0, 0.002, 0.0, 10) - 2.0 * 0.002 * BOUNDARY_SIGMA_PX).abs() < 1e-15);
        assert!((area_uncertainty(1.0, 0.0, 0.003, 9) - 0.001).abs() < 1e-15);
    }
}
