//! LO-RANSAC pose estimation tests (central pinhole, cubemap, non-central rig, degeneracies).
mod common;
use common::*;
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use proptest::prelude::*;
use sim_pose::{Camera, Degeneracy, Observation, PoseError, RansacOptions, estimate_pose};

fn opts(threshold: f64, seed: u64) -> RansacOptions {
    RansacOptions { threshold, confidence: 0.999, max_iterations: 5000, min_inliers: 12, seed, refine: true }
}

fn check(scene: &Scene, est: &sim_pose::PoseEstimate, rot_deg: f64, rel_t: f64) {
    let re = rot_err_deg(&est.rig_from_world, &scene.gt);
    let te = rel_trans_err(&est.rig_from_world, &scene.gt);
    assert!(re < rot_deg, "rotation error {re} deg");
    assert!(te < rel_t, "relative translation error {te}");
    let true_in = scene.is_inlier.iter().filter(|v| **v).count();
    let hit = scene.is_inlier.iter().zip(&est.inliers).filter(|(a, b)| **a && **b).count();
    assert!(hit as f64 >= 0.95 * true_in as f64, "found {hit} of {true_in} inliers");
    assert!(!est.degenerate);
}

#[test]
fn central_pinhole_50pct_outliers() {
    let mut r = rng(100);
    for k in 0..10 {
        let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
        let scene = make_scene(&mut r, cams, &[0], 200, 0.5, 0.0);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-3);
        assert!(est.rms_error < 1e-6);
    }
}

#[test]
fn central_pinhole_noisy() {
    let mut r = rng(101);
    for k in 0..10 {
        let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
        let scene = make_scene(&mut r, cams, &[0], 300, 0.5, 0.5);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-2);
        assert!(est.rms_error < 1.5, "rms {}", est.rms_error);
    }
}

#[test]
fn cubemap_spherical_50pct_outliers() {
    let mut r = rng(200);
    for k in 0..10 {
        let cams = cubemap(Vector3::new(0.1, -0.05, 0.02));
        let scene = make_scene(&mut r, cams, &[0, 1, 2, 3, 4, 5], 40, 0.5, 0.0);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(0.004, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-3);
    }
}

#[test]
fn cubemap_spherical_noisy() {
    let mut r = rng(201);
    for k in 0..5 {
        let cams = cubemap(Vector3::zeros());
        let scene = make_scene(&mut r, cams, &[0, 1, 2, 3, 4, 5], 50, 0.5, 0.001);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(0.004, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-2);
    }
}

#[test]
fn non_central_rig_partial_visibility() {
    let mut r = rng(300);
    for k in 0..10 {
        let scene = make_scene(&mut r, three_camera_rig(), &[0, 1], 100, 0.5, 0.0);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-3);
    }
}

#[test]
fn non_central_rig_all_cameras_noisy() {
    let mut r = rng(301);
    for k in 0..5 {
        let scene = make_scene(&mut r, three_camera_rig(), &[0, 1, 2], 100, 0.5, 0.5);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, k)).expect("pose");
        check(&scene, &est, 0.1, 1e-2);
    }
}

#[test]
fn deterministic_with_seed() {
    let mut r = rng(400);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let scene = make_scene(&mut r, cams, &[0], 200, 0.5, 0.5);
    let a = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, 9)).expect("pose");
    let b = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, 9)).expect("pose");
    assert_eq!(a, b);
}

fn obs_from(points: &[Point3<f64>], gt: &Isometry3<f64>) -> Vec<Observation> {
    points.iter().map(|p| Observation { camera: 0, bearing: Unit::new_normalize((gt * p).coords), point: *p }).collect()
}

#[test]
fn too_few_correspondences() {
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let pts = [Point3::new(0.0, 0.0, 5.0), Point3::new(1.0, 0.0, 5.0), Point3::new(0.0, 1.0, 5.0)];
    let obs = obs_from(&pts, &Isometry3::identity());
    for n in 0..=3 {
        let e = estimate_pose(&cams, &obs[..n], &RansacOptions { min_inliers: 0, ..opts(2.0, 0) });
        assert!(matches!(e, Err(PoseError::TooFewCorrespondences { got, need: 4 }) if got == n), "{e:?}");
    }
}

#[test]
fn collinear_points_are_degenerate() {
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let pts: Vec<_> = (0..30).map(|i| Point3::new(-1.0 + 0.07 * i as f64, 0.2, 5.0 + 0.03 * i as f64)).collect();
    let obs = obs_from(&pts, &Isometry3::identity());
    let e = estimate_pose(&cams, &obs, &opts(2.0, 0));
    assert_eq!(e, Err(PoseError::Degenerate(Degeneracy::CollinearPoints)));
}

#[test]
fn duplicate_points_are_degenerate() {
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let same = vec![Point3::new(0.3, 0.1, 4.0); 20];
    let e = estimate_pose(&cams, &obs_from(&same, &Isometry3::identity()), &opts(2.0, 0));
    assert_eq!(e, Err(PoseError::Degenerate(Degeneracy::CoincidentPoints)));
    // Only two distinct points, repeated: collinear.
    let two: Vec<_> =
        (0..20).map(|i| if i % 2 == 0 { Point3::new(0.3, 0.1, 4.0) } else { Point3::new(-0.5, 0.2, 6.0) }).collect();
    let e = estimate_pose(&cams, &obs_from(&two, &Isometry3::identity()), &opts(2.0, 0));
    assert_eq!(e, Err(PoseError::Degenerate(Degeneracy::CollinearPoints)));
}

#[test]
fn collinear_inliers_among_outliers_are_degenerate() {
    // The only consistent structure is a line of points: never a confident pose.
    let mut r = rng(500);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let gt = Isometry3::identity();
    let mut obs: Vec<_> = (0..40)
        .map(|i| Point3::new(-1.0 + 0.05 * i as f64, 0.1, 5.0))
        .map(|p| Observation { camera: 0, bearing: Unit::new_normalize((gt * p).coords), point: p })
        .collect();
    for _ in 0..10 {
        let (p, _) = point_in_view(&mut r, &gt, 0.5);
        let (_, b) = point_in_view(&mut r, &gt, 0.5);
        obs.push(Observation { camera: 0, bearing: b, point: p });
    }
    let e = estimate_pose(&cams, &obs, &opts(2.0, 0));
    assert!(matches!(e, Err(PoseError::Degenerate(_)) | Err(PoseError::TooFewInliers { .. })), "{e:?}");
}

#[test]
fn pure_outliers_give_too_few_inliers() {
    let mut r = rng(600);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let gt = Isometry3::identity();
    let obs: Vec<_> = (0..100)
        .map(|_| {
            let (p, _) = point_in_view(&mut r, &gt, 0.5);
            let (_, b) = point_in_view(&mut r, &gt, 0.5);
            Observation { camera: 0, bearing: b, point: p }
        })
        .collect();
    let e = estimate_pose(&cams, &obs, &RansacOptions { min_inliers: 20, ..opts(1.0, 0) });
    assert!(matches!(e, Err(PoseError::TooFewInliers { .. })), "{e:?}");
}

#[test]
fn invalid_inputs() {
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let mut r = rng(700);
    let obs: Vec<_> = (0..20)
        .map(|_| {
            let (p, b) = point_in_view(&mut r, &Isometry3::identity(), 0.5);
            Observation { camera: 0, bearing: b, point: p }
        })
        .collect();
    let mut bad = obs.clone();
    bad[3].camera = 4;
    assert!(matches!(estimate_pose(&cams, &bad, &opts(2.0, 0)), Err(PoseError::InvalidCamera { index: 3, .. })));
    let mut behind = obs.clone();
    behind[5].bearing = Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0));
    assert!(matches!(
        estimate_pose(&cams, &behind, &opts(2.0, 0)),
        Err(PoseError::InvalidObservation { index: 5, .. })
    ));
    assert!(matches!(estimate_pose(&cams, &obs, &opts(-1.0, 0)), Err(PoseError::InvalidOptions(_))));
    assert!(matches!(
        estimate_pose(&cams, &obs, &RansacOptions { confidence: 1.0, ..opts(1.0, 0) }),
        Err(PoseError::InvalidOptions(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn ransac_proptest_central(seed in any::<u64>(), outliers in 0.0f64..0.6) {
        let mut r = rng(seed);
        let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
        let scene = make_scene(&mut r, cams, &[0], 120, outliers, 0.0);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, seed)).expect("pose");
        prop_assert!(rot_err_deg(&est.rig_from_world, &scene.gt) < 0.1);
        prop_assert!(rel_trans_err(&est.rig_from_world, &scene.gt) < 1e-3);
    }

    #[test]
    fn ransac_proptest_rig(seed in any::<u64>()) {
        let mut r = rng(seed);
        let scene = make_scene(&mut r, three_camera_rig(), &[0, 2], 60, 0.5, 0.0);
        let est = estimate_pose(&scene.cameras, &scene.observations, &opts(2.0, seed)).expect("pose");
        prop_assert!(rot_err_deg(&est.rig_from_world, &scene.gt) < 0.1);
        prop_assert!(rel_trans_err(&est.rig_from_world, &scene.gt) < 1e-3);
    }
}
