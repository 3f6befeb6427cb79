//! The focal length from the correspondences: recovered when the given one
//! is wrong, unobservable (not a verdict) for a flat scene seen head-on.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use rand::Rng;
use sim_pose::{Camera, FocalOptions, Observation, RansacOptions, estimate_focal, estimate_pose};

/// Observations of points in front of `cam_from_world` (depth `depth`, spread
/// `spread` in depth), seen by a camera of focal `f_true` but described with
/// bearings computed from `f_given`, with 0.5 px noise and 20 % outliers.
fn observations(
    rng: &mut rand::rngs::StdRng,
    cam_from_world: &Isometry3<f64>,
    f_true: f64,
    f_given: f64,
    depth_spread: f64,
) -> Vec<Observation> {
    (0..300)
        .map(|_| {
            let (u, v) = (rng.random_range(-300.0..300.0), rng.random_range(-220.0..220.0));
            let z = 4.0 + rng.random_range(-depth_spread..=depth_spread);
            let pc = Point3::new(u / f_true * z, v / f_true * z, z);
            let mut pw = cam_from_world.inverse() * pc;
            if rng.random_range(0.0..1.0) < 0.2 {
                pw += Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
            }
            let (un, vn) = (u + 0.5 * gauss(rng), v + 0.5 * gauss(rng));
            Observation {
                camera: 0,
                bearing: Unit::new_normalize(Vector3::new(un / f_given, vn / f_given, 1.0)),
                point: pw,
            }
        })
        .collect()
}

/// The focal estimate, its position error and the inliers of the pose with the given focal length.
fn fit(f_true: f64, f_given: f64, depth_spread: f64, seed: u64) -> (sim_pose::FocalEstimate, f64, usize) {
    let mut rng = rng(seed);
    let gt = random_pose(&mut rng);
    let obs = observations(&mut rng, &gt, f_true, f_given, depth_spread);
    let cams = [Camera::pinhole(Isometry3::identity(), f_given, f_given)];
    let est = estimate_pose(&cams, &obs, &RansacOptions::default()).unwrap();
    let fe = estimate_focal(&cams, &obs, &est.rig_from_world, &est.inliers, &FocalOptions::default()).unwrap();
    let dt = trans_err(&fe.rig_from_world, &gt);
    (fe, dt, est.num_inliers)
}

#[test]
fn a_wrong_focal_length_is_recovered_from_a_3d_scene() {
    for (k, scale) in [1.0, 0.5, 0.8, 1.2, 1.5, 2.0].into_iter().enumerate() {
        // The request says `f_given`; the camera has `scale * f_given`.
        let (fe, dt, given_inliers) = fit(500.0 * scale, 500.0, 2.0, 10 + k as u64);
        println!(
            "true/given {scale}: {given_inliers} inliers with the given focal; scale {:.4} ± {:.4}, {} inliers, \
             rms {:.2} px, position {:.1} cm",
            fe.scale,
            fe.log_sd,
            fe.num_inliers,
            fe.rms_error,
            dt * 100.0
        );
        if given_inliers < 20 {
            // Too far off for this deep a scene: no pose fits, nothing to check.
            assert!(scale >= 1.5, "{scale}: {given_inliers} inliers");
            continue;
        }
        assert!((fe.scale / scale - 1.0).abs() < 0.02, "{scale}: {}", fe.scale);
        assert!(fe.observable(0.2), "{}", fe.log_sd);
        assert_eq!(fe.mismatch(0.08), scale != 1.0);
        assert!(dt < 0.05, "{dt} m");
    }
}

#[test]
fn a_flat_wall_seen_head_on_cannot_tell_the_focal_length() {
    let (fe, _, _) = fit(1000.0, 500.0, 0.0, 3);
    println!("flat wall: scale {:.3} ± {:.3}", fe.scale, fe.log_sd);
    assert!(!fe.observable(0.2), "{}", fe.log_sd);
    assert!(!fe.mismatch(0.08));
}
