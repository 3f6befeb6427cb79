//! Planar frames and 2D polygon helpers used for decals (spalling regions,
//! fiducials) and their exact ground truth (areas: the workspace's one
//! shoelace, `sim_geometry::area::shoelace_area`).

use nalgebra::{Point2, Point3, Unit, Vector3};

use crate::error::SceneError;

/// An orthonormal frame on a plane: world point `origin + s * axis_u + t * axis_v`
/// has plane coordinates `(s, t)` in metres. The plane normal is `axis_u x axis_v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFrame {
    /// World position of plane coordinate `(0, 0)`.
    pub origin: Point3<f64>,
    /// First in-plane axis (unit).
    pub axis_u: Unit<Vector3<f64>>,
    /// Second in-plane axis (unit, orthogonal to `axis_u`).
    pub axis_v: Unit<Vector3<f64>>,
}

impl PlaneFrame {
    /// Frame from an origin and two in-plane directions; `dir_v` is
    /// Gram-Schmidt orthogonalised against `dir_u`. Fails on degenerate or
    /// non-finite input.
    pub fn new(origin: Point3<f64>, dir_u: Vector3<f64>, dir_v: Vector3<f64>) -> Result<Self, SceneError> {
        let finite = origin.iter().chain(dir_u.iter()).chain(dir_v.iter()).all(|c| c.is_finite());
        if !finite {
            return Err(SceneError::invalid("non-finite plane frame"));
        }
        let axis_u = Unit::try_new(dir_u, 1e-12).ok_or_else(|| SceneError::invalid("zero plane axis u"))?;
        let v_perp = dir_v - axis_u.into_inner() * axis_u.dot(&dir_v);
        let axis_v = Unit::try_new(v_perp, 1e-12).ok_or_else(|| SceneError::invalid("plane axes are parallel"))?;
        Ok(Self { origin, axis_u, axis_v })
    }

    /// Unit normal `axis_u x axis_v`.
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        Unit::new_normalize(self.axis_u.cross(&self.axis_v))
    }

    /// World point of plane coordinates `p`.
    pub fn to_world(&self, p: &Point2<f64>) -> Point3<f64> {
        self.origin + self.axis_u.into_inner() * p.x + self.axis_v.into_inner() * p.y
    }

    /// Plane coordinates of the orthogonal projection of `p`, and its signed
    /// distance from the plane (along [`PlaneFrame::normal`]).
    pub fn to_local(&self, p: &Point3<f64>) -> (Point2<f64>, f64) {
        let d = p - self.origin;
        (Point2::new(d.dot(&self.axis_u), d.dot(&self.axis_v)), d.dot(&self.normal()))
    }
}

/// Even-odd point-in-polygon test (points exactly on an edge may go either way).
pub fn point_in_polygon(poly: &[Point2<f64>], p: &Point2<f64>) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Axis-aligned bounds `(min, max)` of a polygon, `None` if empty.
pub fn polygon_bounds(poly: &[Point2<f64>]) -> Option<(Point2<f64>, Point2<f64>)> {
    let first = *poly.first()?;
    Some(poly.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn point_in_polygon_and_bounds() {
        let l = [
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 1.0),
            Point2::new(1.0, 1.0),
            Point2::new(1.0, 3.0),
            Point2::new(0.0, 3.0),
        ];
        assert!(point_in_polygon(&l, &Point2::new(0.5, 2.5)));
        assert!(point_in_polygon(&l, &Point2::new(1.5, 0.5)));
        assert!(!point_in_polygon(&l, &Point2::new(1.5, 2.0)));
        assert_eq!(polygon_bounds(&l), Some((Point2::new(0.0, 0.0), Point2::new(2.0, 3.0))));
    }

    #[test]
    fn frame_round_trip_and_validation() {
        let f = PlaneFrame::new(Point3::new(1.0, 2.0, 3.0), Vector3::new(0.0, 2.0, 0.0), Vector3::new(0.0, 1.0, -1.0))
            .expect("frame");
        assert_relative_eq!(f.axis_u.dot(&f.axis_v), 0.0, epsilon = 1e-15);
        let p = f.to_world(&Point2::new(0.3, -0.7)) + f.normal().into_inner() * 0.25;
        let (q, h) = f.to_local(&p);
        assert_relative_eq!(q, Point2::new(0.3, -0.7), epsilon = 1e-12);
        assert_relative_eq!(h, 0.25, epsilon = 1e-12);
        assert!(PlaneFrame::new(Point3::origin(), Vector3::x(), Vector3::x() * 2.0).is_err());
        assert!(PlaneFrame::new(Point3::origin(), Vector3::zeros(), Vector3::y()).is_err());
        assert!(PlaneFrame::new(Point3::new(f64::NAN, 0.0, 0.0), Vector3::x(), Vector3::y()).is_err());
    }
}
