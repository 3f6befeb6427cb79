//! Area of damage regions (thesis §3.3.2): best-fit plane, projection to 2D
//! plane coordinates (Eq. 3.4) and the shoelace formula (Eq. 3.5), plus a
//! mesh-based surface area for non-planar boundaries.

use nalgebra::{Matrix3, Point2, Point3, Unit, Vector3};

use crate::error::GeometryError;

/// A least-squares plane through a point set with an in-plane orthonormal basis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Centroid `X̄_s` of the fitted points (origin of the 2D plane coordinates).
    pub centroid: Point3<f64>,
    /// Unit normal `N_s` (direction of least variance). Sign is arbitrary.
    pub normal: Unit<Vector3<f64>>,
    /// First in-plane axis `n_u` (direction of largest variance).
    pub u_axis: Unit<Vector3<f64>>,
    /// Second in-plane axis `n_v = N_s × n_u`.
    pub v_axis: Unit<Vector3<f64>>,
    /// Root-mean-square point-to-plane distance of the fitted points (m).
    pub rms_residual: f64,
    /// Largest absolute point-to-plane distance of the fitted points (m).
    pub max_residual: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane along `normal`.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        (p - self.centroid).dot(&self.normal)
    }

    /// Thesis Eq. 3.4: `y = T (X - X̄)` with `T = [n_u n_v]^T` (orthogonal
    /// projection onto the plane, expressed in plane coordinates).
    pub fn project(&self, p: &Point3<f64>) -> Point2<f64> {
        let d = p - self.centroid;
        Point2::new(d.dot(&self.u_axis), d.dot(&self.v_axis))
    }

    /// Inverse of [`Plane::project`] for points on the plane: `X̄ + u n_u + v n_v`.
    pub fn lift(&self, q: &Point2<f64>) -> Point3<f64> {
        self.centroid + self.u_axis.into_inner() * q.x + self.v_axis.into_inner() * q.y
    }
}

/// Fits a plane to `points` by the SVD/eigen-decomposition of the 3x3 scatter
/// matrix about the centroid (total least squares, the "best-fit reference
/// plane" of §3.3.2). Errors on fewer than 3 points, non-finite input, or
/// (nearly) coincident / collinear points.
pub fn fit_plane(points: &[Point3<f64>]) -> Result<Plane, GeometryError> {
    if points.len() < 3 {
        return Err(GeometryError::TooFewPoints { needed: 3, got: points.len() });
    }
    if !points.iter().all(|p| p.iter().all(|c| c.is_finite())) {
        return Err(GeometryError::NonFinite);
    }
    let n = points.len() as f64;
    let centroid = Point3::from(points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let mut scatter = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        scatter += d * d.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (l_mid, l_max) = (eig.eigenvalues[idx[1]], eig.eigenvalues[idx[2]]);
    let scale = points.iter().map(|p| (p - centroid).norm_squared()).fold(0.0, f64::max);
    let tiny = 1e-24 * scale.max(1e-300);
    if l_max.is_nan() || l_max <= tiny || l_mid <= 1e-12 * l_max {
        return Err(GeometryError::Degenerate);
    }
    let normal = Unit::new_normalize(eig.eigenvectors.column(idx[0]).into_owned());
    let u_raw = eig.eigenvectors.column(idx[2]).into_owned();
    let u_axis = Unit::new_normalize(u_raw - normal.into_inner() * u_raw.dot(&normal));
    let v_axis = Unit::new_normalize(normal.cross(&u_axis));
    let mut plane = Plane { centroid, normal, u_axis, v_axis, rms_residual: 0.0, max_residual: 0.0 };
    let (mut ss, mut mx) = (0.0f64, 0.0f64);
    for p in points {
        let d = plane.signed_distance(p);
        ss += d * d;
        mx = mx.max(d.abs());
    }
    plane.rms_residual = (ss / n).sqrt();
    plane.max_residual = mx;
    Ok(plane)
}

/// Thesis Eq. 3.4 for a whole boundary: plane coordinates `y_s` of every point.
pub fn project_to_plane(plane: &Plane, points: &[Point3<f64>]) -> Vec<Point2<f64>> {
    points.iter().map(|p| plane.project(p)).collect()
}

/// Thesis Eq. 3.5 (shoelace): signed area `½ Σ (u_i v_{i+1} - u_{i+1} v_i)` of
/// the closed polygon (positive if counter-clockwise). The closing edge is implicit.
/// The one shoelace of the workspace (measured areas, scene ground truth,
/// pixel polygons); take `.abs()` for an unsigned area.
pub fn shoelace_area(poly: &[Point2<f64>]) -> f64 {
    let k = poly.len();
    if k < 3 {
        return 0.0;
    }
    let o = poly[0];
    let mut s = 0.0;
    for i in 0..k {
        // Relative to the first vertex for numerical stability (same value).
        let a = poly[i] - o;
        let b = poly[(i + 1) % k] - o;
        s += a.x * b.y - b.x * a.y;
    }
    0.5 * s
}

/// Length of the closed 2D polygon (closing edge included).
pub fn perimeter(poly: &[Point2<f64>]) -> f64 {
    let k = poly.len();
    if k < 2 {
        return 0.0;
    }
    (0..k).map(|i| (poly[(i + 1) % k] - poly[i]).norm()).sum()
}

/// Area and perimeter of a 3D boundary on its best-fit plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolygonMeasure {
    /// Planar area `|A_s|` (Eq. 3.5) minus any holes, m².
    pub area_m2: f64,
    /// Length of the projected boundary (outer + holes), m.
    pub perimeter_m: f64,
    /// The best-fit reference plane.
    pub plane: Plane,
    /// RMS distance of the boundary points from the plane, m (planarity check).
    pub rms_residual_m: f64,
    /// Max distance of the boundary points from the plane, m.
    pub max_residual_m: f64,
}

/// §3.3.2 pipeline: fit plane → Eq. 3.4 → |Eq. 3.5| for a closed 3D boundary.
pub fn measure_polygon(boundary: &[Point3<f64>]) -> Result<PolygonMeasure, GeometryError> {
    measure_polygon_with_holes(boundary, &[])
}

/// Like [`measure_polygon`] for a polygon with holes: one plane is fitted to all
/// points, area = |outer| − Σ |hole| (holes assumed inside the outer ring and
/// mutually disjoint), perimeter = outer + hole lengths.
pub fn measure_polygon_with_holes(
    outer: &[Point3<f64>],
    holes: &[Vec<Point3<f64>>],
) -> Result<PolygonMeasure, GeometryError> {
    if outer.len() < 3 {
        return Err(GeometryError::TooFewPoints { needed: 3, got: outer.len() });
    }
    let all: Vec<Point3<f64>> = outer.iter().chain(holes.iter().flatten()).copied().collect();
    let plane = fit_plane(&all)?;
    let o2 = project_to_plane(&plane, outer);
    let mut area = shoelace_area(&o2).abs();
    let mut per = perimeter(&o2);
    for h in holes {
        let h2 = project_to_plane(&plane, h);
        area -= shoelace_area(&h2).abs();
        per += perimeter(&h2);
    }
    Ok(PolygonMeasure {
        area_m2: area.max(0.0),
        perimeter_m: per,
        plane,
        rms_residual_m: plane.rms_residual,
        max_residual_m: plane.max_residual,
    })
}

pub use crate::area_mesh::{SurfaceArea, surface_area_inside, triangulate_polygon};
