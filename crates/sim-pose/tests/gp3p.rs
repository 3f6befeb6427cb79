//! Generalized P3P tests.
mod common;
use common::*;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::Rng;
use sim_pose::gp3p;

type RigProblem = (Isometry3<f64>, [Point3<f64>; 3], [Unit<Vector3<f64>>; 3], [Point3<f64>; 3]);

/// Three rays from three different camera centres of a rig (well conditioned).
fn random_rig_problem(r: &mut rand::rngs::StdRng) -> RigProblem {
    let gt = random_pose(r);
    let mut o = [Point3::origin(); 3];
    let mut d = [Unit::new_normalize(Vector3::z()); 3];
    let mut x = [Point3::origin(); 3];
    for i in 0..3 {
        let c = Point3::new(r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), r.random_range(-0.5..0.5));
        let rig_from_cam = Isometry3::from_parts(Translation3::from(c.coords), random_rotation(r));
        let cam_from_world = rig_from_cam.inverse() * gt;
        let (pw, b) = point_in_view(r, &cam_from_world, 0.7);
        o[i] = c;
        d[i] = rig_from_cam.rotation * b;
        x[i] = pw;
    }
    (gt, o, d, x)
}

#[test]
fn gp3p_recovers_random_rig_poses() {
    let mut r = rng(11);
    let mut errs = Vec::new();
    for _ in 0..2000 {
        let (gt, o, d, x) = random_rig_problem(&mut r);
        let sols = gp3p(o, d, x);
        assert!(sols.len() <= 8);
        errs.push(best_err(&sols, &gt));
    }
    errs.sort_by(f64::total_cmp);
    let median = errs[errs.len() / 2];
    let p99 = errs[errs.len() * 99 / 100];
    assert!(median < 1e-11, "median {median}");
    assert!(p99 < 1e-9, "p99 {p99}");
}

#[test]
fn gp3p_handles_central_configuration() {
    let mut r = rng(5);
    for _ in 0..200 {
        let gt = random_pose(&mut r);
        let pts: Vec<_> = (0..3).map(|_| point_in_view(&mut r, &gt, 0.8)).collect();
        let sols = gp3p([Point3::origin(); 3], [pts[0].1, pts[1].1, pts[2].1], [pts[0].0, pts[1].0, pts[2].0]);
        assert!(best_err(&sols, &gt) < 1e-9);
    }
}

#[test]
fn gp3p_solutions_satisfy_constraints() {
    let mut r = rng(3);
    for _ in 0..200 {
        let (_, o, d, x) = random_rig_problem(&mut r);
        for s in gp3p(o, d, x) {
            for i in 0..3 {
                let p = s * x[i] - o[i];
                assert!(p.normalize().dot(&d[i]) > 1.0 - 1e-9);
            }
        }
    }
}

#[test]
fn gp3p_degenerate_points() {
    let x = [Point3::new(0.0, 0.0, 5.0), Point3::new(1.0, 0.0, 5.0), Point3::new(2.0, 0.0, 5.0)];
    let d = x.map(|p| Unit::new_normalize(p.coords));
    assert!(gp3p([Point3::origin(); 3], d, x).is_empty());
    let _ = UnitQuaternion::<f64>::identity();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn gp3p_proptest(seed in any::<u64>()) {
        let mut r = rng(seed);
        let (gt, o, d, x) = random_rig_problem(&mut r);
        let sols = gp3p(o, d, x);
        prop_assert!(best_err(&sols, &gt) < 1e-8);
    }
}
