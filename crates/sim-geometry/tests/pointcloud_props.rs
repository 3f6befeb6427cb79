//! Point-cloud ray picking vs brute force (thesis §5.4).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use sim_geometry::bvh::Ray;
use sim_geometry::pointcloud::{PointIndex, closest_point_to_ray_brute_force};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn index_matches_brute_force(
        pts in prop::collection::vec(prop::array::uniform3(-10.0f64..10.0), 0..600),
        o in prop::array::uniform3(-12.0f64..12.0),
        d in prop::array::uniform3(-1.0f64..1.0),
        tol in 0.0f64..1.5,
    ) {
        let pts: Vec<Point3<f64>> = pts.into_iter().map(Point3::from).collect();
        let idx = PointIndex::build(&pts);
        let ray = Ray::new(Point3::from(o), Vector3::from(d));
        let a = idx.closest_point_to_ray(&ray, tol);
        let b = closest_point_to_ray_brute_force(&pts, &ray, tol);
        prop_assert_eq!(a, b);
    }
}

#[test]
fn picks_nearest_along_ray_within_tolerance() {
    let pts = vec![
        Point3::new(0.0, 0.05, 5.0),
        Point3::new(0.0, 0.5, 2.0), // closer but outside tolerance
        Point3::new(0.01, 0.0, 8.0),
        Point3::new(0.0, 0.0, -1.0), // behind
        Point3::new(f64::NAN, 0.0, 1.0),
    ];
    let idx = PointIndex::build(&pts);
    assert_eq!(idx.len(), 4);
    let ray = Ray::new(Point3::origin(), Vector3::new(0.0, 0.0, 2.0));
    let (i, along, perp) = idx.closest_point_to_ray(&ray, 0.1).unwrap();
    assert_eq!(i, 0);
    assert!((along - 5.0).abs() < 1e-12 && (perp - 0.05).abs() < 1e-12);
    assert!(idx.closest_point_to_ray(&ray, 0.001).is_none());
    assert!(idx.closest_point_to_ray(&Ray::new(Point3::origin(), Vector3::zeros()), 1.0).is_none());
}
