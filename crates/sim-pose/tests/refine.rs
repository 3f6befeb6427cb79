//! Levenberg–Marquardt refinement tests.
mod common;
use common::*;
use nalgebra::{Isometry3, Vector6};
use proptest::prelude::*;
use sim_pose::{Camera, RefineOptions, RobustLoss, refine_pose, se3};

fn perturbed(gt: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let d: Vector6<f64> = Vector6::new(0.05, -0.03, 0.04, 0.02, -0.01, 0.015) * s;
    se3::exp(&d) * gt
}

#[test]
fn refinement_converges_noiseless_pinhole_rig() {
    let mut r = rng(1);
    let scene = make_scene(&mut r, three_camera_rig(), &[0, 1, 2], 30, 0.0, 0.0);
    let init = perturbed(&scene.gt, 1.0);
    let res = refine_pose(&scene.cameras, &scene.observations, None, &init, &RefineOptions::default()).expect("refine");
    assert!(res.converged);
    assert!(rot_err_deg(&res.rig_from_world, &scene.gt) < 1e-9);
    assert!(trans_err(&res.rig_from_world, &scene.gt) < 1e-9);
    assert!(res.final_cost < 1e-18 && res.final_cost < res.initial_cost);
}

#[test]
fn refinement_converges_noiseless_spherical() {
    let mut r = rng(2);
    let scene = make_scene(&mut r, cubemap(nalgebra::Vector3::new(0.0, 0.1, 0.0)), &[0, 1, 2, 3, 4, 5], 10, 0.0, 0.0);
    let init = perturbed(&scene.gt, 1.0);
    let res = refine_pose(&scene.cameras, &scene.observations, None, &init, &RefineOptions::default()).expect("refine");
    assert!(rot_err_deg(&res.rig_from_world, &scene.gt) < 1e-9);
    assert!(trans_err(&res.rig_from_world, &scene.gt) < 1e-9);
}

#[test]
fn refinement_reduces_error_with_noise() {
    let mut r = rng(3);
    for _ in 0..10 {
        let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
        let scene = make_scene(&mut r, cams, &[0], 200, 0.0, 1.0);
        let init = perturbed(&scene.gt, 0.3);
        let res =
            refine_pose(&scene.cameras, &scene.observations, None, &init, &RefineOptions::default()).expect("refine");
        assert!(res.final_cost < res.initial_cost);
        assert!(rot_err_deg(&res.rig_from_world, &scene.gt) < rot_err_deg(&init, &scene.gt));
        assert!(trans_err(&res.rig_from_world, &scene.gt) < trans_err(&init, &scene.gt));
        assert!(rot_err_deg(&res.rig_from_world, &scene.gt) < 0.1);
        // RMS of 2D pixel error with unit-variance noise per axis is ≈ √2.
        assert!((res.rms_error - 2f64.sqrt()).abs() < 0.35, "rms {}", res.rms_error);
        let cov = res.covariance.expect("covariance");
        assert!(cov.cholesky().is_some(), "covariance must be positive definite");
    }
}

#[test]
fn covariance_matches_empirical_spread() {
    // The predicted rotational std must be within a factor 2 of the observed error spread.
    let mut r = rng(4);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let mut sq = 0.0;
    let mut pred = 0.0;
    let trials = 40;
    for _ in 0..trials {
        let scene = make_scene(&mut r, cams.clone(), &[0], 100, 0.0, 1.0);
        let res = refine_pose(&scene.cameras, &scene.observations, None, &scene.gt, &RefineOptions::default())
            .expect("refine");
        let d = res.rig_from_world.rotation * scene.gt.rotation.inverse();
        sq += d.scaled_axis().norm_squared();
        let c = res.covariance.expect("cov");
        pred += c[(3, 3)] + c[(4, 4)] + c[(5, 5)];
    }
    let ratio = (sq / pred).sqrt();
    assert!(ratio > 0.5 && ratio < 2.0, "empirical/predicted = {ratio}");
}

#[test]
fn robust_losses_resist_outliers() {
    let mut r = rng(5);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let scene = make_scene(&mut r, cams, &[0], 200, 0.0, 0.5);
    let mut obs = scene.observations.clone();
    // Corrupt 10% of the points by a moderate offset.
    for o in obs.iter_mut().step_by(10) {
        o.point += nalgebra::Vector3::new(0.3, -0.2, 0.1);
    }
    let init = perturbed(&scene.gt, 0.2);
    let run = |loss| {
        refine_pose(&scene.cameras, &obs, None, &init, &RefineOptions { loss, ..Default::default() }).expect("refine")
    };
    let plain = run(RobustLoss::Trivial);
    let huber = run(RobustLoss::Huber(2.0));
    let cauchy = run(RobustLoss::Cauchy(2.0));
    let e = |p: &Isometry3<f64>| rot_err_deg(p, &scene.gt) + trans_err(p, &scene.gt) * 10.0;
    assert!(e(&huber.rig_from_world) < e(&plain.rig_from_world));
    assert!(e(&cauchy.rig_from_world) < e(&huber.rig_from_world) * 1.5);
    assert!(e(&cauchy.rig_from_world) < 0.05, "cauchy error {}", e(&cauchy.rig_from_world));
}

#[test]
fn refinement_with_mask_and_too_few() {
    let mut r = rng(6);
    let cams = vec![Camera::pinhole(Isometry3::identity(), 500.0, 500.0)];
    let scene = make_scene(&mut r, cams, &[0], 20, 0.0, 0.0);
    let mut mask = vec![false; 20];
    mask[0] = true;
    mask[1] = true;
    let e = refine_pose(&scene.cameras, &scene.observations, Some(&mask), &scene.gt, &RefineOptions::default());
    assert!(matches!(e, Err(sim_pose::PoseError::TooFewCorrespondences { got: 2, need: 3 })));
    let e = refine_pose(&scene.cameras, &scene.observations, Some(&mask[..3]), &scene.gt, &RefineOptions::default());
    assert!(matches!(e, Err(sim_pose::PoseError::InvalidOptions(_))));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn refine_proptest(seed in any::<u64>(), s in 0.1f64..2.0) {
        let mut r = rng(seed);
        let scene = make_scene(&mut r, three_camera_rig(), &[0, 1], 25, 0.0, 0.0);
        let init = perturbed(&scene.gt, s);
        let res = refine_pose(&scene.cameras, &scene.observations, None, &init, &RefineOptions::default()).expect("refine");
        prop_assert!(rot_err_deg(&res.rig_from_world, &scene.gt) < 1e-7);
        prop_assert!(trans_err(&res.rig_from_world, &scene.gt) < 1e-8);
    }
}
