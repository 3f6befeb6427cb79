//! The `sim-bench localization --focal-error` sets at library level (the
//! solver the service calls, without the gRPC stack): rendered bridge
//! queries (synthetic, exact truth) sent with the focal length off by a
//! factor. `orbit`: RGB-D anchors every 20° on the 5 m orbit around the pier,
//! queries in between; `wall`: anchors 3.5 m from the abutment wall, headset
//! queries 2 m from it, turned a little (mostly planar).
//!
//! `cargo run --release -p sim-localize --example focal_sweep`
#![allow(clippy::unwrap_used, clippy::print_stdout)]

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use sim_geometry::{PinholeCamera, Transform};
use sim_localize::{
    CandidateAnchor, DepthEncoding, DepthImage, EncodedImage, Engine, Extractors, Failure, FeatureType, ImageFormat,
    ModelPaths, RgbdView, SolveOptions, solve,
};
use sim_scene::library::{BridgeConfig, bridge_abutment_with};
use sim_scene::{RenderOptions, SensorNoise, look_at, render_pinhole};

/// A named set: anchor poses and query poses.
type Set = (&'static str, Vec<Isometry3<f64>>, Vec<Isometry3<f64>>);

fn png(f: &sim_scene::Frame) -> EncodedImage {
    let path = std::env::temp_dir().join(format!("focal-sweep-{}.png", std::process::id()));
    sim_scene::write_rgb_png(&path, f).unwrap();
    EncodedImage { format: ImageFormat::Png, data: std::fs::read(&path).unwrap() }
}

fn main() {
    let engine =
        Engine::new(Extractors::new(ModelPaths { models_dir: "/nonexistent".into(), ort_dylib: None }), 40_000_000);
    let bridge = bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() }).unwrap();
    let cam = PinholeCamera::from_hfov(640, 480, 60.0);
    let render = |p: &Isometry3<f64>, d: f64, seed: u64| {
        let noise = Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: d, seed });
        render_pinhole(&bridge.scene, &cam, p, &RenderOptions { noise, ..Default::default() })
    };
    let at = |e: [f64; 3], t: [f64; 3]| look_at(&Point3::from(e), &Point3::from(t), &Vector3::z()).unwrap();
    let orbit = bridge.trajectory(36);
    let sets: Vec<Set> = vec![
        ("orbit", orbit.iter().step_by(2).copied().collect(), orbit.iter().skip(1).step_by(2).copied().collect()),
        (
            "wall",
            (-2..=2).map(|i| at([3.5, 2.0 * f64::from(i), 1.6], [0.0, 2.0 * f64::from(i), 1.6])).collect(),
            (0..8)
                .map(|i| {
                    let y = -3.0 + f64::from(i) * 0.85;
                    let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (f64::from(i % 3) - 1.0) * 0.15);
                    at([2.0, y, 1.5], [0.0, y, 1.5]) * Isometry3::from_parts(Default::default(), turn)
                })
                .collect(),
        ),
    ];
    for ft in [FeatureType::Orb, FeatureType::Sift] {
        for (name, anchor_poses, query_poses) in &sets {
            let anchors: Vec<Arc<CandidateAnchor>> = anchor_poses
                .iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    let f = render(p, 0.015, i as u64);
                    let depth = DepthImage {
                        encoding: DepthEncoding::RawF32Le,
                        data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
                        width: f.width,
                        height: f.height,
                        units_per_metre: 0.0,
                    };
                    let built =
                        engine.rgbd_anchor(ft, "rgbd", &RgbdView { image: png(&f), depth, camera: cam }).ok()?;
                    Some(CandidateAnchor::from_built(&format!("a{i}"), built, Transform::from_isometry(*p)))
                })
                .collect();
            let images: Vec<EncodedImage> =
                query_poses.iter().enumerate().map(|(i, p)| png(&render(p, 0.0, 100 + i as u64))).collect();
            for k in [1.0, 0.8, 1.2, 0.5, 1.5, 2.0] {
                let given = PinholeCamera { fx: cam.fx * k, fy: cam.fy * k, ..cam };
                let (mut loc, mut far, mut mismatch, mut unchecked, mut errs) = (0, 0, 0, 0, Vec::new());
                // Before the check, a mismatch was LOCALIZED with the same pose.
                let mut before_far = 0;
                let mut ms = Vec::new();
                for (img, truth) in images.iter().zip(query_poses) {
                    let v = engine.pinhole_view(ft, "query", img, &given, Transform::identity()).unwrap();
                    let t = std::time::Instant::now();
                    let sol = solve(&[v], &anchors, &SolveOptions::default()).unwrap();
                    ms.push(t.elapsed().as_secs_f64() * 1e3);
                    if k == 1.0 {
                        // The same solve without the focal check, for its cost.
                        let v = engine.pinhole_view(ft, "query", img, &given, Transform::identity()).unwrap();
                        let t = std::time::Instant::now();
                        let opts = SolveOptions { check_intrinsics: false, ..Default::default() };
                        let _ = solve(&[v], &anchors, &opts).unwrap();
                        ms.push(-t.elapsed().as_secs_f64() * 1e3);
                    }
                    let off = |s: &sim_localize::Solution| {
                        let e = s.rig_from_map.unwrap().inverse();
                        (e.isometry().translation.vector - truth.translation.vector).norm() * 100.0
                    };
                    if sol.failure == Some(Failure::IntrinsicsMismatch) {
                        mismatch += 1;
                        before_far += usize::from(off(&sol) > 50.0);
                    }
                    if !sol.localized() {
                        continue;
                    }
                    loc += 1;
                    unchecked += usize::from(sol.confidence < 1.0);
                    let dt = off(&sol);
                    far += usize::from(dt > 50.0);
                    before_far += usize::from(dt > 50.0);
                    errs.push(dt);
                }
                errs.sort_by(f64::total_cmp);
                let (mut with, mut without): (Vec<f64>, Vec<f64>) = ms.iter().partition(|v| **v >= 0.0);
                with.sort_by(f64::total_cmp);
                without.sort_by(f64::total_cmp);
                if !without.is_empty() {
                    println!(
                        "{ft:?} {name}: median solve {:.1} ms with the focal check, {:.1} ms without",
                        with[with.len() / 2],
                        -without[without.len() / 2]
                    );
                }
                let med = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
                println!(
                    "{ft:?} {name} fx x{k}: {n} queries, LOCALIZED {loc} ({far} > 50 cm, {unchecked} unchecked), \
                     INTRINSICS_MISMATCH {mismatch}, median {med:.1} cm; before the check: LOCALIZED {}, {before_far} > 50 cm",
                    loc + mismatch,
                    n = images.len()
                );
            }
        }
    }
}
