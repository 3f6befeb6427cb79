//! Mutual NN vs LighterGlue vs Auto for XFeat (issue 16 item 7), at library
//! level (the solver the service calls): TUM fr2_desk (posed-pair anchors from
//! even frames, odd frames as queries, as `tests/tum.rs`) and rendered
//! wide-baseline bridge queries (synthetic: RGB-D anchors every 40° on the
//! 5 m orbit, queries 20° from the nearest anchor). Recall = localized within
//! 5 cm / 5°; time = wall clock of the solve (matching + pose), per query.
//!
//! `cargo run --release -p sim-localize --example matcher_eval` (needs
//! SIM_MODELS_DIR with xfeat/ and xfeat_lighterglue/, ORT_DYLIB_PATH).
#![allow(clippy::unwrap_used, clippy::print_stdout)]

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Isometry3;
use sim_geometry::Transform;
use sim_localize::{
    CandidateAnchor, EncodedImage, Engine, Extractors, FeatureType, ImageFormat, Matcher, ModelPaths, PosedImage,
    QueryView, Retriever, SolveOptions, solve_matching,
};
use sim_scene::library::{BridgeConfig, bridge_abutment_with};
use sim_scene::{RenderOptions, SensorNoise, render_pinhole};

const FT: FeatureType = FeatureType::XFeat;

fn png(f: &sim_scene::Frame) -> EncodedImage {
    let path = std::env::temp_dir().join(format!("matcher-eval-{}.png", std::process::id()));
    sim_scene::write_rgb_png(&path, f).unwrap();
    EncodedImage { format: ImageFormat::Png, data: std::fs::read(&path).unwrap() }
}

fn run(name: &str, engine: &Engine, anchors: &[Arc<CandidateAnchor>], queries: &[(QueryView, Isometry3<f64>)]) {
    let retriever = Retriever::train(anchors).unwrap();
    let glue = engine.extractors.glue().unwrap();
    for m in [Matcher::MutualNn, Matcher::LighterGlue, Matcher::Auto] {
        let opts = SolveOptions { matcher: m, ..Default::default() };
        let (mut good, mut loc, mut ms, mut inl) = (0, 0, Vec::new(), 0usize);
        for (v, truth) in queries {
            let t = Instant::now();
            let sol = solve_matching(std::slice::from_ref(v), anchors, &retriever, &opts, Some(&glue)).unwrap();
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            if let (true, Some(p)) = (sol.localized(), sol.rig_from_map) {
                loc += 1;
                inl += sol.inliers;
                let e = p.inverse();
                let dt = (e.isometry().translation.vector - truth.translation.vector).norm() * 100.0;
                let dr = (e.isometry().rotation.inverse() * truth.rotation).angle().to_degrees();
                good += usize::from(dt < 5.0 && dr < 5.0);
            }
        }
        ms.sort_by(f64::total_cmp);
        println!(
            "{name} {m:?}: localized {loc}/{n}, recall(5 cm, 5°) {good}/{n}, mean inliers {:.0}, median solve {:.0} ms, max {:.0} ms",
            inl as f64 / loc.max(1) as f64,
            ms[ms.len() / 2],
            ms[ms.len() - 1],
            n = queries.len()
        );
    }
}

fn main() {
    let models = std::env::var_os(sim_env::MODELS_DIR).map_or_else(|| "../shared/models".into(), Into::into);
    let ort = std::env::var_os(sim_env::ORT_DYLIB_PATH).map(Into::into);
    let engine = Engine::new(Extractors::new(ModelPaths { models_dir: models, ort_dylib: ort }), 40_000_000);

    if let Some(dir) = sim_data::find("tum_fr2_desk", "groundtruth.txt").unwrap() {
        let seq = sim_data::tum::load(&dir).unwrap();
        let k = seq.camera;
        let frames: Vec<(String, Isometry3<f64>)> = seq.frames.into_iter().map(|f| (f.name, f.pose)).collect();
        let img = |i: usize| EncodedImage {
            format: ImageFormat::Png,
            data: std::fs::read(dir.join("rgb").join(format!("{}.png", frames[i].0))).unwrap(),
        };
        let refs: Vec<usize> = (0..frames.len()).step_by(2).collect();
        let anchors: Vec<_> = refs
            .windows(2)
            .filter_map(|w| {
                let posed =
                    |i: usize| PosedImage { image: img(i), camera: k, pose: Transform::from_isometry(frames[i].1) };
                let built = engine.posed_anchor(FT, "posed", &[posed(w[0]), posed(w[1])]).ok()?;
                Some(CandidateAnchor::from_built(
                    &format!("a{}", w[0]),
                    built,
                    Transform::from_isometry(frames[w[0]].1),
                ))
            })
            .collect();
        let queries: Vec<_> = (1..frames.len())
            .step_by(2)
            .map(|q| (engine.pinhole_view(FT, "query", &img(q), &k, Transform::identity()).unwrap(), frames[q].1))
            .collect();
        run("TUM fr2_desk", &engine, &anchors, &queries);
    } else {
        println!("TUM: skipped: no data");
    }

    let bridge = bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() }).unwrap();
    let cam = sim_geometry::PinholeCamera::from_hfov(640, 480, 60.0);
    let orbit = bridge.trajectory(18); // 20° apart
    let render = |p: &Isometry3<f64>, d: f64, seed: u64| {
        let noise = Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: d, seed });
        render_pinhole(&bridge.scene, &cam, p, &RenderOptions { noise, ..Default::default() })
    };
    let anchors: Vec<_> = (0..18)
        .step_by(2)
        .map(|i| {
            let f = render(&orbit[i], 0.015, i as u64);
            let view = sim_localize::RgbdView {
                image: png(&f),
                depth: sim_localize::DepthImage {
                    encoding: sim_localize::DepthEncoding::RawF32Le,
                    data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
                    width: f.width,
                    height: f.height,
                    units_per_metre: 0.0,
                },
                camera: cam,
            };
            let built = engine.rgbd_anchor(FT, "rgbd", &view).unwrap();
            CandidateAnchor::from_built(&format!("b{i}"), built, Transform::from_isometry(orbit[i]))
        })
        .collect();
    let queries: Vec<_> = (1..18)
        .step_by(2)
        .map(|i| {
            let v = engine.pinhole_view(
                FT,
                "query",
                &png(&render(&orbit[i], 0.0, 100 + i as u64)),
                &cam,
                Transform::identity(),
            );
            (v.unwrap(), orbit[i])
        })
        .collect();
    run("rendered wide baseline (20°)", &engine, &anchors, &queries);
}
