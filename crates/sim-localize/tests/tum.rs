//! Real data: TUM RGB-D fr2_desk (posed-image anchors from even frames, odd
//! frames as queries). Skipped without data unless CI=true.
#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use nalgebra::Isometry3;
use sim_geometry::Transform;
use sim_localize::{
    CandidateAnchor, EncodedImage, Engine, Extractors, FeatureType, ImageFormat, ModelPaths, PosedImage, SolveOptions,
    solve,
};

#[test]
fn tum_fr2_desk_orb_localizes_odd_frames() {
    // Under CI=true a missing data set is an error, never a skip.
    let Some(dir) = sim_data::find("tum_fr2_desk", "groundtruth.txt").unwrap() else {
        println!("skipped: no data");
        return;
    };
    let seq = sim_data::tum::load(&dir).unwrap();
    let k = seq.camera;
    let frames: Vec<(String, Isometry3<f64>)> = seq.frames.into_iter().map(|f| (f.name, f.pose)).collect();
    let img = |i: usize| EncodedImage {
        format: ImageFormat::Png,
        data: std::fs::read(dir.join("rgb").join(format!("{}.png", frames[i].0))).unwrap(),
    };
    let engine =
        Engine::new(Extractors::new(ModelPaths { models_dir: "/nonexistent".into(), ort_dylib: None }), 40_000_000);
    let ft = FeatureType::Orb;
    let refs: Vec<usize> = (0..frames.len()).step_by(2).collect();
    let anchors: Vec<Arc<CandidateAnchor>> = refs
        .windows(2)
        .map(|w| {
            let posed = |i: usize| PosedImage { image: img(i), camera: k, pose: Transform::from_isometry(frames[i].1) };
            CandidateAnchor::from_built(
                &format!("a{}", w[0]),
                engine.posed_anchor(ft, "posed_images.images", &[posed(w[0]), posed(w[1])]).unwrap(),
                Transform::from_isometry(frames[w[0]].1),
            )
        })
        .collect();
    let (mut ok, mut errs) = (0, Vec::new());
    for q in (1..frames.len()).step_by(2) {
        let v = engine.pinhole_view(ft, "query", &img(q), &k, Transform::identity()).unwrap();
        let sol = solve(&[v], &anchors, &SolveOptions::default()).unwrap();
        if !sol.localized() {
            println!("query {q}: {}", sol.message);
            continue;
        }
        let est = *sol.rig_from_map.unwrap().inverse().isometry();
        let dt = (est.translation.vector - frames[q].1.translation.vector).norm() * 100.0;
        println!("query {q}: {} inliers, {dt:.2} cm", sol.inliers);
        ok += 1;
        errs.push(dt);
    }
    errs.sort_by(f64::total_cmp);
    let median = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
    println!("TUM ORB: localized {ok}/{}, median {median:.2} cm", frames.len() / 2);
    assert!(ok >= 8, "{ok} localized");
    assert!(median < 5.0, "median {median} cm");
}
