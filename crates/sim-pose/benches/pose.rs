//! Criterion benchmarks: P3P, gP3P, and LO-RANSAC + refinement on 1,000
//! correspondences with 50 % outliers (pinhole, 1 px noise).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_pose::{Camera, Observation, RansacOptions, estimate_pose, gp3p_into, p3p_into};
use std::hint::black_box;

fn random_pose(r: &mut StdRng) -> Isometry3<f64> {
    let axis = Vector3::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
    let t = Vector3::new(r.random_range(-2.0..2.0), r.random_range(-2.0..2.0), r.random_range(-2.0..2.0));
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(axis * 1.5))
}

fn point_in_view(r: &mut StdRng, cw: &Isometry3<f64>) -> (Point3<f64>, Unit<Vector3<f64>>) {
    let dir = Vector3::new(r.random_range(-0.6..0.6), r.random_range(-0.6..0.6), 1.0);
    let pc = Point3::from(dir.normalize() * r.random_range(2.0..10.0));
    (cw.inverse() * pc, Unit::new_normalize(pc.coords))
}

fn gauss(r: &mut StdRng) -> f64 {
    (0..12).map(|_| r.random_range(0.0..1.0)).sum::<f64>() - 6.0
}

fn bench_p3p(c: &mut Criterion) {
    let mut r = StdRng::seed_from_u64(1);
    let problems: Vec<_> = (0..1000)
        .map(|_| {
            let gt = random_pose(&mut r);
            let v: Vec<_> = (0..3).map(|_| point_in_view(&mut r, &gt)).collect();
            ([v[0].1, v[1].1, v[2].1], [v[0].0, v[1].0, v[2].0])
        })
        .collect();
    let mut out = Vec::with_capacity(4);
    let mut k = 0;
    c.bench_function("p3p_lambda_twist", |b| {
        b.iter(|| {
            let (bb, xx) = &problems[k % problems.len()];
            k += 1;
            p3p_into(black_box(bb), black_box(xx), &mut out);
            black_box(out.len())
        })
    });
}

fn bench_gp3p(c: &mut Criterion) {
    let mut r = StdRng::seed_from_u64(2);
    let problems: Vec<_> = (0..1000)
        .map(|_| {
            let gt = random_pose(&mut r);
            let mut o = [Point3::origin(); 3];
            let mut d = [Unit::new_normalize(Vector3::z()); 3];
            let mut x = [Point3::origin(); 3];
            for i in 0..3 {
                let cpos =
                    Vector3::new(r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), r.random_range(-0.5..0.5));
                let rc = Isometry3::from_parts(
                    Translation3::from(cpos),
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.0, r.random_range(-1.0..1.0), 0.0)),
                );
                let (p, b) = point_in_view(&mut r, &(rc.inverse() * gt));
                o[i] = Point3::from(cpos);
                d[i] = rc.rotation * b;
                x[i] = p;
            }
            (o, d, x)
        })
        .collect();
    let mut out = Vec::with_capacity(8);
    let mut k = 0;
    c.bench_function("gp3p_octic", |b| {
        b.iter(|| {
            let (o, d, x) = &problems[k % problems.len()];
            k += 1;
            gp3p_into(black_box(o), black_box(d), black_box(x), &mut out);
            black_box(out.len())
        })
    });
}

fn scene(r: &mut StdRng, cameras: &[Camera], n: usize, f: f64) -> Vec<Observation> {
    let gt = random_pose(r);
    (0..n)
        .map(|i| {
            let camera = i % cameras.len();
            let cw = cameras[camera].rig_from_camera.inverse() * gt;
            let (mut p, b) = point_in_view(r, &cw);
            let b = Unit::new_normalize(Vector3::new(b.x / b.z + gauss(r) / f, b.y / b.z + gauss(r) / f, 1.0));
            if i % 2 == 1 {
                p += Vector3::new(r.random_range(-3.0..3.0), r.random_range(-3.0..3.0), r.random_range(-3.0..3.0));
            }
            Observation { camera, bearing: b, point: p }
        })
        .collect()
}

fn bench_ransac(c: &mut Criterion) {
    let mut r = StdRng::seed_from_u64(3);
    let opts = RansacOptions {
        threshold: 3.0,
        confidence: 0.999,
        max_iterations: 10_000,
        min_inliers: 50,
        seed: 7,
        refine: true,
    };
    let central = [Camera::pinhole(Isometry3::identity(), 600.0, 600.0)];
    let obs = scene(&mut r, &central, 1000, 600.0);
    if let Ok(e) = estimate_pose(&central, &obs, &opts) {
        eprintln!("central: inliers {} rms {:.3} px, {} iterations", e.num_inliers, e.rms_error, e.iterations);
    }
    c.bench_function("lo_ransac_refine_1000_50pct_pinhole", |b| {
        b.iter(|| black_box(estimate_pose(black_box(&central), black_box(&obs), &opts).map(|e| e.num_inliers)))
    });

    let rig: Vec<Camera> = (0..3)
        .map(|i| {
            let a = i as f64 * 2.0;
            Camera::pinhole(
                Isometry3::from_parts(
                    Translation3::new(0.3 * a.cos(), 0.0, 0.3 * a.sin()),
                    UnitQuaternion::from_scaled_axis(Vector3::y() * a),
                ),
                600.0,
                600.0,
            )
        })
        .collect();
    let obs = scene(&mut r, &rig, 1000, 600.0);
    if let Ok(e) = estimate_pose(&rig, &obs, &opts) {
        eprintln!("rig: inliers {} rms {:.3} px, {} iterations", e.num_inliers, e.rms_error, e.iterations);
    }
    c.bench_function("lo_ransac_refine_1000_50pct_rig3_gp3p", |b| {
        b.iter(|| black_box(estimate_pose(black_box(&rig), black_box(&obs), &opts).map(|e| e.num_inliers)))
    });
}

criterion_group!(benches, bench_p3p, bench_gp3p, bench_ransac);
criterion_main!(benches);
