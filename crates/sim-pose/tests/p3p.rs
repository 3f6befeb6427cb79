//! Lambda Twist P3P tests.
mod common;
use common::*;
use nalgebra::{Point3, Unit, Vector3};
use proptest::prelude::*;
use sim_pose::p3p;

#[test]
fn p3p_recovers_random_poses() {
    let mut r = rng(1);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        let gt = random_pose(&mut r);
        let mut b = [Unit::new_normalize(Vector3::z()); 3];
        let mut x = [Point3::origin(); 3];
        for i in 0..3 {
            let (p, bb) = point_in_view(&mut r, &gt, 0.8);
            x[i] = p;
            b[i] = bb;
        }
        let sols = p3p(b, x);
        assert!(!sols.is_empty() && sols.len() <= 4);
        worst = worst.max(best_err(&sols, &gt));
    }
    assert!(worst < 1e-9, "worst error {worst}");
}

#[test]
fn p3p_collinear_points_give_no_solution() {
    let x = [Point3::new(0.0, 0.0, 5.0), Point3::new(1.0, 0.0, 5.0), Point3::new(2.0, 0.0, 5.0)];
    let b = x.map(|p| Unit::new_normalize(p.coords));
    assert!(p3p(b, x).is_empty());
    let dup = [x[0], x[0], x[1]];
    assert!(p3p(dup.map(|p| Unit::new_normalize(p.coords)), dup).is_empty());
}

#[test]
fn p3p_solutions_reproject_exactly() {
    let mut r = rng(7);
    for _ in 0..200 {
        let gt = random_pose(&mut r);
        let pts: Vec<_> = (0..3).map(|_| point_in_view(&mut r, &gt, 0.6)).collect();
        let sols = p3p([pts[0].1, pts[1].1, pts[2].1], [pts[0].0, pts[1].0, pts[2].0]);
        for s in &sols {
            for (p, b) in &pts {
                let pc = s * p;
                assert!(pc.coords.normalize().dot(b) > 1.0 - 1e-9);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn p3p_proptest(seed in any::<u64>()) {
        let mut r = rng(seed);
        let gt = random_pose(&mut r);
        let pts: Vec<_> = (0..3).map(|_| point_in_view(&mut r, &gt, 0.8)).collect();
        let sols = p3p([pts[0].1, pts[1].1, pts[2].1], [pts[0].0, pts[1].0, pts[2].0]);
        prop_assert!(best_err(&sols, &gt) < 1e-9);
    }
}
