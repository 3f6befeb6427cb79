//! Surface area of a mesh inside a (possibly non-planar) boundary.
//!
//! Approximation: the boundary is projected onto its best-fit plane (Eq. 3.4),
//! ear-clipped into triangles, and every mesh triangle whose centroid lies within
//! `max_offset_m` of the plane is projected too and clipped (Sutherland–Hodgman)
//! against those triangles. The clipped projected area of each triangle is scaled
//! by `area_3d / area_projected` of that triangle, which is exact for a surface
//! that is a height field over the plane. Parts facing exactly edge-on to the plane
//! (walls perpendicular to it) and overhangs are not counted correctly.

use nalgebra::{Point2, Point3};

use crate::area::{fit_plane, project_to_plane, shoelace_area};
use crate::error::GeometryError;
use crate::mesh::TriMesh;

/// Result of [`surface_area_inside`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceArea {
    /// Mesh surface area whose projection lies inside the boundary, m².
    pub area_m2: f64,
    /// The same region's area projected on the best-fit plane, m².
    pub projected_area_m2: f64,
    /// Number of mesh triangles that contributed.
    pub triangles_used: usize,
}

/// Surface area of `mesh` inside `boundary` (see the module docs for the
/// approximation). `max_offset_m` rejects geometry far in front of/behind the plane.
pub fn surface_area_inside(
    mesh: &TriMesh,
    boundary: &[Point3<f64>],
    max_offset_m: f64,
) -> Result<SurfaceArea, GeometryError> {
    let plane = fit_plane(boundary)?;
    let mut poly = project_to_plane(&plane, boundary);
    if shoelace_area(&poly) < 0.0 {
        poly.reverse();
    }
    let ears = triangulate_polygon(&poly);
    let (lo, hi) = poly.iter().fold(
        (Point2::new(f64::INFINITY, f64::INFINITY), Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let mut out = SurfaceArea { area_m2: 0.0, projected_area_m2: 0.0, triangles_used: 0 };
    for i in 0..mesh.triangles.len() {
        let Some(tri) = mesh.triangle(i) else { continue };
        let c = Point3::from((tri[0].coords + tri[1].coords + tri[2].coords) / 3.0);
        let off = plane.signed_distance(&c).abs();
        if off.is_nan() || max_offset_m.is_nan() || off > max_offset_m {
            continue;
        }
        let mut t2: Vec<Point2<f64>> = tri.iter().map(|p| plane.project(p)).collect();
        let (tlo, thi) = (t2[0].inf(&t2[1]).inf(&t2[2]), t2[0].sup(&t2[1]).sup(&t2[2]));
        if thi.x < lo.x || thi.y < lo.y || tlo.x > hi.x || tlo.y > hi.y {
            continue;
        }
        let a2 = shoelace_area(&t2);
        if a2.abs() < 1e-15 {
            continue;
        }
        if a2 < 0.0 {
            t2.reverse();
        }
        let a3 = 0.5 * (tri[1] - tri[0]).cross(&(tri[2] - tri[0])).norm();
        let clipped: f64 = ears.iter().map(|e| shoelace_area(&clip_convex(&t2, e)).abs()).sum();
        if clipped > 0.0 {
            out.projected_area_m2 += clipped;
            out.area_m2 += clipped * a3 / a2.abs();
            out.triangles_used += 1;
        }
    }
    Ok(out)
}

fn cross(o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Sutherland–Hodgman: clips `subject` by the convex counter-clockwise `clip` polygon.
fn clip_convex(subject: &[Point2<f64>], clip: &[Point2<f64>; 3]) -> Vec<Point2<f64>> {
    let mut out: Vec<Point2<f64>> = subject.to_vec();
    for k in 0..3 {
        let (a, b) = (clip[k], clip[(k + 1) % 3]);
        let input = std::mem::take(&mut out);
        let n = input.len();
        for i in 0..n {
            let (p, q) = (input[i], input[(i + 1) % n]);
            let (dp, dq) = (cross(&a, &b, &p), cross(&a, &b, &q));
            if dp >= 0.0 {
                out.push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let s = dp / (dp - dq);
                out.push(p + (q - p) * s);
            }
        }
        if out.is_empty() {
            break;
        }
    }
    out
}

/// Ear-clipping triangulation of a simple polygon (either winding); returns
/// counter-clockwise triangles. Falls back to a fan if no ear is found
/// (degenerate input). O(n²)–O(n³), intended for boundaries of ≲ 10⁴ points.
pub fn triangulate_polygon(poly: &[Point2<f64>]) -> Vec<[Point2<f64>; 3]> {
    let mut pts: Vec<Point2<f64>> = Vec::with_capacity(poly.len());
    for p in poly {
        if pts.last().is_none_or(|l: &Point2<f64>| (l - p).norm() > 0.0) {
            pts.push(*p);
        }
    }
    while pts.len() > 1 && pts.first() == pts.last() {
        pts.pop();
    }
    if shoelace_area(&pts) < 0.0 {
        pts.reverse();
    }
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    let mut tris = Vec::with_capacity(pts.len().saturating_sub(2));
    while idx.len() > 3 {
        let n = idx.len();
        let ear = (0..n).find(|&i| {
            let (a, b, c) = (pts[idx[(i + n - 1) % n]], pts[idx[i]], pts[idx[(i + 1) % n]]);
            if cross(&a, &b, &c) <= 0.0 {
                return false;
            }
            !idx.iter().any(|&j| {
                let p = pts[j];
                p != a
                    && p != b
                    && p != c
                    && cross(&a, &b, &p) >= 0.0
                    && cross(&b, &c, &p) >= 0.0
                    && cross(&c, &a, &p) >= 0.0
            })
        });
        match ear {
            Some(i) => {
                tris.push([pts[idx[(i + n - 1) % n]], pts[idx[i]], pts[idx[(i + 1) % n]]]);
                idx.remove(i);
            }
            None => {
                for k in 1..n - 1 {
                    let t = [pts[idx[0]], pts[idx[k]], pts[idx[k + 1]]];
                    if cross(&t[0], &t[1], &t[2]) > 0.0 {
                        tris.push(t);
                    }
                }
                return tris;
            }
        }
    }
    if idx.len() == 3 {
        let t = [pts[idx[0]], pts[idx[1]], pts[idx[2]]];
        if cross(&t[0], &t[1], &t[2]) > 0.0 {
            tris.push(t);
        }
    }
    tris
}
