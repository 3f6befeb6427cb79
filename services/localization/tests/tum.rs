//! Real data: TUM RGB-D fr2_desk (posed-image anchors from even frames, odd
//! frames as queries), through the engine. Skipped without data unless CI=true.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use sim_kit::convert::rigid_to_pb;
use sim_localization::engine::Engine;
use sim_localization::extract::{Extractors, ModelPaths};
use sim_localization::solve::{CandidateAnchor, SolveOptions, solve};
use sim_proto::v1 as pb;

fn data_dir() -> PathBuf {
    std::env::var_os("SIM_DATA_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")))
}

#[test]
fn tum_fr2_desk_orb_localizes_odd_frames() {
    let dir = data_dir().join("tum_fr2_desk");
    if !dir.join("groundtruth.txt").is_file() {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true but no data at {}", dir.display());
        println!("skipped: no data");
        return;
    }
    let mut kv = std::collections::HashMap::new();
    for line in std::fs::read_to_string(dir.join("camera.txt")).unwrap().lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() >= 2 && !t[0].starts_with('#') {
            kv.insert(t[0].to_string(), t[1..].iter().filter_map(|s| s.parse::<f64>().ok()).collect::<Vec<_>>());
        }
    }
    let d = &kv["dist"];
    let k = pb::PinholeIntrinsics {
        fx: kv["fx"][0], fy: kv["fy"][0], cx: kv["cx"][0], cy: kv["cy"][0], width: 640, height: 480,
        distortion: Some(pb::Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] }),
    };
    let mut frames: Vec<(String, Isometry3<f64>)> = std::fs::read_to_string(dir.join("groundtruth.txt"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let v: Vec<f64> = l.split_whitespace().skip(1).filter_map(|s| s.parse().ok()).collect();
            (v.len() == 7).then(|| {
                let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
                (l.split_whitespace().next().unwrap().to_string(), Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), q))
            })
        })
        .collect();
    frames.sort_by(|a, b| a.0.cmp(&b.0));
    let img = |i: usize| Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: std::fs::read(dir.join("rgb").join(format!("{}.png", frames[i].0))).unwrap() });
    let engine = Engine::new(Extractors::new(ModelPaths::new("/nonexistent")), 40_000_000);
    let ft = pb::FeatureType::Orb;
    let refs: Vec<usize> = (0..frames.len()).step_by(2).collect();
    let anchors: Vec<Arc<CandidateAnchor>> = refs
        .windows(2)
        .map(|w| {
            let posed = |i: usize| pb::PosedImage { image: img(i), camera: Some(k.clone()), pose: Some(rigid_to_pb("c_r", "m_r", &frames[i].1)) };
            CandidateAnchor::from_built(&format!("a{}", w[0]), engine.posed_anchor(ft, &[posed(w[0]), posed(w[1])]).unwrap(), frames[w[0]].1)
        })
        .collect();
    let (mut ok, mut errs) = (0, Vec::new());
    for q in (1..frames.len()).step_by(2) {
        let v = engine.pinhole_view(ft, "query", img(q).as_ref(), Some(&k), Isometry3::identity()).unwrap();
        let sol = solve(&[v], &anchors, &SolveOptions::default()).unwrap();
        if !sol.localized() {
            println!("query {q}: {}", sol.message);
            continue;
        }
        let est = sol.rig_from_map.unwrap().inverse();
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
