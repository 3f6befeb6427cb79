//! Triangulation tests.
mod common;
use common::*;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::Rng;
use sim_pose::{TriangulationError, TriangulationOptions, triangulate, triangulate_with};

/// Cameras on a baseline looking roughly at the origin region.
fn views_of(
    point: &Point3<f64>,
    centres: &[Vector3<f64>],
    r: &mut rand::rngs::StdRng,
) -> Vec<(Isometry3<f64>, Unit<Vector3<f64>>)> {
    centres
        .iter()
        .map(|c| {
            let rot = UnitQuaternion::from_scaled_axis(Vector3::new(
                r.random_range(-0.2..0.2),
                r.random_range(-0.2..0.2),
                r.random_range(-0.2..0.2),
            ));
            // camera_from_world = [R | -R c]
            let cw = Isometry3::from_parts(Translation3::from(-(rot * c)), rot);
            let b = Unit::new_normalize((cw * point).coords);
            (cw, b)
        })
        .collect()
}

#[test]
fn noiseless_two_and_many_views() {
    let mut r = rng(1);
    for n in [2usize, 3, 5, 10] {
        for _ in 0..50 {
            let p = Point3::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(4.0..8.0));
            let centres: Vec<_> = (0..n)
                .map(|_| Vector3::new(r.random_range(-1.0..1.0), r.random_range(-0.5..0.5), r.random_range(-0.5..0.5)))
                .collect();
            let views = views_of(&p, &centres, &mut r);
            match triangulate(&views) {
                Ok(t) => {
                    assert!((t.point - p).norm() < 1e-9, "err {}", (t.point - p).norm());
                    assert!(t.max_angular_error < 1e-10);
                    assert!(t.parallax_deg >= 1.0);
                }
                Err(TriangulationError::InsufficientParallax { .. }) => {}
                Err(e) => panic!("{e}"),
            }
        }
    }
}

#[test]
fn rejects_points_behind_cameras() {
    let mut r = rng(2);
    let p = Point3::new(0.2, 0.1, 5.0);
    let views = views_of(&p, &[Vector3::new(-1.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)], &mut r);
    let flipped: Vec<_> = views.iter().map(|(pose, b)| (*pose, -*b)).collect();
    assert_eq!(triangulate(&flipped), Err(TriangulationError::BehindCamera(0)));
    // Only one of the two rays flipped: the rays diverge / meet behind.
    let mixed = vec![views[0], (views[1].0, -views[1].1)];
    assert!(matches!(
        triangulate(&mixed),
        Err(TriangulationError::BehindCamera(_)) | Err(TriangulationError::LargeError { .. })
    ));
}

#[test]
fn rejects_zero_and_low_parallax() {
    let mut r = rng(3);
    let p = Point3::new(0.2, 0.1, 5.0);
    // Same centre: zero parallax.
    let views = views_of(&p, &[Vector3::zeros(), Vector3::zeros()], &mut r);
    assert!(matches!(triangulate(&views), Err(TriangulationError::InsufficientParallax { .. })));
    // Tiny baseline: ~0.01 deg.
    let views = views_of(&p, &[Vector3::zeros(), Vector3::new(1e-3, 0.0, 0.0)], &mut r);
    assert!(matches!(triangulate(&views), Err(TriangulationError::InsufficientParallax { .. })));
    // Accepted with a lower threshold.
    let t =
        triangulate_with(&views, &TriangulationOptions { min_parallax_deg: 0.001, ..Default::default() }).expect("ok");
    assert!((t.point - p).norm() < 1e-6);
}

#[test]
fn rejects_large_errors_and_bad_input() {
    let mut r = rng(4);
    let p = Point3::new(0.0, 0.0, 5.0);
    let mut views =
        views_of(&p, &[Vector3::new(-1.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0)], &mut r);
    views[2].1 = Unit::new_normalize(views[2].1.into_inner() + Vector3::new(0.1, 0.0, 0.0));
    assert!(matches!(triangulate(&views), Err(TriangulationError::LargeError { .. })));
    assert_eq!(triangulate(&views[..1]), Err(TriangulationError::TooFewViews(1)));
    let mut nan = views.clone();
    nan[1].0.translation.vector.x = f64::NAN;
    assert_eq!(triangulate(&nan), Err(TriangulationError::InvalidInput(1)));
}

#[test]
fn noisy_triangulation_is_refined() {
    let mut r = rng(5);
    let p = Point3::new(0.3, -0.2, 6.0);
    let centres: Vec<_> = (0..6).map(|i| Vector3::new(-1.0 + 0.4 * i as f64, 0.1 * i as f64, 0.0)).collect();
    let views: Vec<_> =
        views_of(&p, &centres, &mut r).into_iter().map(|(c, b)| (c, perturb_bearing(&mut r, &b, 1e-3))).collect();
    let t = triangulate(&views).expect("ok");
    assert!((t.point - p).norm() < 0.05, "err {}", (t.point - p).norm());
    assert!(t.max_angular_error < 5e-3);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn triangulation_proptest(seed in any::<u64>()) {
        let mut r = rng(seed);
        let p = Point3::new(r.random_range(-2.0..2.0), r.random_range(-2.0..2.0), r.random_range(3.0..10.0));
        let centres = [Vector3::new(-1.0, r.random_range(-0.3..0.3), 0.0), Vector3::new(1.0, r.random_range(-0.3..0.3), 0.2)];
        let views = views_of(&p, &centres, &mut r);
        let t = triangulate(&views).expect("well conditioned");
        prop_assert!((t.point - p).norm() < 1e-9);
    }
}
