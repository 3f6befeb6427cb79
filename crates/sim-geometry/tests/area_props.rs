//! Plane fit, Eq. 3.4 projection and Eq. 3.5 shoelace area; mesh surface area.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{Point2, Point3, Rotation3, Vector3};
use proptest::prelude::*;
use sim_geometry::GeometryError;
use sim_geometry::area::{
    fit_plane, measure_polygon, measure_polygon_with_holes, perimeter, shoelace_area, surface_area_inside,
    triangulate_polygon,
};
use sim_geometry::mesh::{TriMesh, grid_terrain};

fn place(pts2: &[Point2<f64>], rot: &Rotation3<f64>, t: Vector3<f64>) -> Vec<Point3<f64>> {
    pts2.iter().map(|p| rot * Point3::new(p.x, p.y, 0.0) + t).collect()
}

fn arb_rot() -> impl Strategy<Value = Rotation3<f64>> {
    (-3.2f64..3.2, -1.5f64..1.5, -3.2f64..3.2).prop_map(|(r, p, y)| Rotation3::from_euler_angles(r, p, y))
}

proptest! {
    #[test]
    fn regular_ngon_area_any_orientation(n in 3usize..40, r in 0.05f64..20.0, rot in arb_rot(),
                                         t in prop::array::uniform3(-100.0f64..100.0)) {
        let pts2: Vec<Point2<f64>> = (0..n).map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Point2::new(r * a.cos(), r * a.sin())
        }).collect();
        let m = measure_polygon(&place(&pts2, &rot, Vector3::from(t))).unwrap();
        let area = 0.5 * n as f64 * r * r * (2.0 * std::f64::consts::PI / n as f64).sin();
        let per = 2.0 * n as f64 * r * (std::f64::consts::PI / n as f64).sin();
        prop_assert!((m.area_m2 - area).abs() <= 1e-9 * area.max(1.0), "{} vs {}", m.area_m2, area);
        prop_assert!((m.perimeter_m - per).abs() <= 1e-9 * per.max(1.0));
        prop_assert!(m.rms_residual_m < 1e-9 && m.max_residual_m < 1e-9);
        prop_assert!((m.plane.normal.dot(&(rot * Vector3::z())).abs() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rectangle_with_hole(w in 0.5f64..10.0, h in 0.5f64..10.0, rot in arb_rot()) {
        let outer = [Point2::new(0.0, 0.0), Point2::new(w, 0.0), Point2::new(w, h), Point2::new(0.0, h)];
        let hole = [Point2::new(0.1 * w, 0.1 * h), Point2::new(0.1 * w, 0.5 * h), Point2::new(0.6 * w, 0.5 * h), Point2::new(0.6 * w, 0.1 * h)];
        let o = place(&outer, &rot, Vector3::new(1.0, 2.0, 3.0));
        let hl = place(&hole, &rot, Vector3::new(1.0, 2.0, 3.0));
        let m = measure_polygon_with_holes(&o, &[hl]).unwrap();
        prop_assert!((m.area_m2 - w * h * (1.0 - 0.2)).abs() < 1e-9 * w * h);
    }
}

#[test]
fn shoelace_sign_and_perimeter() {
    let sq = [Point2::new(0.0, 0.0), Point2::new(2.0, 0.0), Point2::new(2.0, 2.0), Point2::new(0.0, 2.0)];
    assert_relative_eq!(shoelace_area(&sq), 4.0);
    let mut rev = sq.to_vec();
    rev.reverse();
    assert_relative_eq!(shoelace_area(&rev), -4.0);
    assert_relative_eq!(perimeter(&sq), 8.0);
    // Non-convex L shape: ear clipping covers exactly the shoelace area.
    let l = [
        Point2::new(0.0, 0.0),
        Point2::new(3.0, 0.0),
        Point2::new(3.0, 1.0),
        Point2::new(1.0, 1.0),
        Point2::new(1.0, 3.0),
        Point2::new(0.0, 3.0),
    ];
    let tris = triangulate_polygon(&l);
    assert_eq!(tris.len(), 4);
    let s: f64 = tris.iter().map(|t| shoelace_area(t)).sum();
    assert_relative_eq!(s, 5.0, epsilon = 1e-12);
}

#[test]
fn plane_fit_errors_and_residuals() {
    assert_eq!(fit_plane(&[Point3::origin(); 2]).unwrap_err(), GeometryError::TooFewPoints { needed: 3, got: 2 });
    assert_eq!(fit_plane(&[Point3::origin(); 5]).unwrap_err(), GeometryError::Degenerate);
    let line: Vec<_> = (0..5).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.5 * i as f64)).collect();
    assert_eq!(fit_plane(&line).unwrap_err(), GeometryError::Degenerate);
    let nan = [Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)];
    assert_eq!(fit_plane(&nan).unwrap_err(), GeometryError::NonFinite);
    // Square with corners alternately at z = ±0.01: rms = max = 0.01.
    let pts = [
        Point3::new(0.0, 0.0, 0.01),
        Point3::new(1.0, 0.0, -0.01),
        Point3::new(1.0, 1.0, 0.01),
        Point3::new(0.0, 1.0, -0.01),
    ];
    let p = fit_plane(&pts).unwrap();
    assert_relative_eq!(p.rms_residual, 0.01, epsilon = 1e-12);
    assert_relative_eq!(p.max_residual, 0.01, epsilon = 1e-12);
    assert_relative_eq!(p.normal.z.abs(), 1.0, epsilon = 1e-12);
}

#[test]
fn surface_area_on_flat_and_tilted_mesh() {
    // Flat 10x10 grid at z = 0; boundary = square [2,7]x[3,5] → 10 m².
    let flat = {
        let mut m = grid_terrain(10);
        for v in &mut m.vertices {
            v.z = 0.0;
        }
        m
    };
    let sq = [
        Point3::new(2.0, 3.0, 0.0),
        Point3::new(7.0, 3.0, 0.0),
        Point3::new(7.0, 5.0, 0.0),
        Point3::new(2.0, 5.0, 0.0),
    ];
    let s = surface_area_inside(&flat, &sq, 1.0).unwrap();
    assert_relative_eq!(s.area_m2, 10.0, epsilon = 1e-9);
    // Non-convex boundary (L) with a boundary cutting through triangles.
    let l = [
        Point3::new(0.5, 0.5, 0.0),
        Point3::new(3.5, 0.5, 0.0),
        Point3::new(3.5, 1.5, 0.0),
        Point3::new(1.5, 1.5, 0.0),
        Point3::new(1.5, 3.5, 0.0),
        Point3::new(0.5, 3.5, 0.0),
    ];
    assert_relative_eq!(surface_area_inside(&flat, &l, 1.0).unwrap().area_m2, 5.0, epsilon = 1e-9);
    // Corrugated roof z = 0.5 * (x mod 2 ridge) : boundary on the plane z≈0.25.
    let mut roof = TriMesh { vertices: vec![], triangles: vec![] };
    for i in 0..=8 {
        let z = if i % 2 == 0 { 0.0 } else { 0.5 };
        roof.vertices.push(Point3::new(i as f64, 0.0, z));
        roof.vertices.push(Point3::new(i as f64, 4.0, z));
    }
    for i in 0..8u32 {
        let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
        roof.triangles.push([a, c, d]);
        roof.triangles.push([a, d, b]);
    }
    let bnd = [
        Point3::new(0.0, 0.0, 0.25),
        Point3::new(8.0, 0.0, 0.25),
        Point3::new(8.0, 4.0, 0.25),
        Point3::new(0.0, 4.0, 0.25),
    ];
    let s = surface_area_inside(&roof, &bnd, 1.0).unwrap();
    let slope_len = (1.0f64 + 0.25).sqrt();
    assert_relative_eq!(s.area_m2, 8.0 * slope_len * 4.0, epsilon = 1e-9);
    assert_relative_eq!(s.projected_area_m2, 32.0, epsilon = 1e-9);
}
