//! ORB/SIFT extraction and self-matching on a real TUM frame; XFeat on a synthetic image.
//! Missing data prints "skipped: no data" unless `CI=true`, where it fails.

mod common {
    #![allow(dead_code)]
    pub mod tum {
        include!("common/tum.rs");
    }
}

use common::tum::{self, Dataset};
use opencv::core::{CV_8UC1, Mat, Scalar};
use opencv::prelude::*;
use sim_features::{
    Descriptors, FeatureExtractor, FeatureKind, MatchOptions, OrbExtractor, SiftConfig, SiftExtractor, XFeatConfig,
    XFeatExtractor, match_descriptors,
};

fn dataset() -> Option<Dataset> {
    match Dataset::load() {
        Ok(Some(ds)) => Some(ds),
        Ok(None) => {
            assert!(!tum::require_data(), "CI=true but TUM data missing at {:?}", tum::data_dir());
            println!("skipped: no data");
            None
        }
        Err(e) => panic!("failed to load TUM data: {e}"),
    }
}

fn check_extractor(ext: &dyn FeatureExtractor, min: usize) {
    let Some(ds) = dataset() else { return };
    let f = ext.extract(&ds.grey[0]).expect("extract");
    assert!(f.len() >= min, "{:?}: only {} features", ext.kind(), f.len());
    assert_eq!(f.descriptors.len(), f.len());
    for k in &f.keypoints {
        assert!(k.x >= 0.0 && k.y >= 0.0 && k.x < ds.width as f32 && k.y < ds.height as f32);
    }
    // Matching an image with itself recovers the identity.
    let m = match_descriptors(&f.descriptors, &f.descriptors, &MatchOptions::default()).expect("match");
    let identity = m.iter().filter(|x| x.query == x.train && x.distance < 1e-3).count();
    assert!(identity as f64 >= 0.9 * f.len() as f64, "{identity} of {} identity matches", f.len());
    // Consecutive frames match well.
    let g = ext.extract(&ds.grey[1]).expect("extract");
    let m = match_descriptors(&f.descriptors, &g.descriptors, &MatchOptions::default()).expect("match");
    assert!(m.len() >= 100, "{:?}: {} matches between consecutive frames", ext.kind(), m.len());
}

#[test]
fn orb_on_tum_frame() {
    check_extractor(&OrbExtractor::default(), 1000);
}

#[test]
fn sift_on_tum_frame() {
    check_extractor(&SiftExtractor::default(), 500);
    let Some(ds) = dataset() else { return };
    let f = SiftExtractor::default().extract(&ds.grey[0]).expect("extract");
    assert_eq!(f.kind, FeatureKind::RootSift);
    if let Descriptors::Float(v, d) = &f.descriptors {
        assert_eq!(*d, 128);
        for r in v.chunks_exact(128) {
            let n: f32 = r.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-3 && r.iter().all(|&x| x >= 0.0));
        }
    } else {
        panic!("SIFT must give float descriptors");
    }
}

/// A smaller first octave (`upsample` < 2, the detector run on a resized
/// image) maps keypoints back onto the image's own pixel grid: the features
/// also found with OpenCV's doubling sit at the same places, up to the
/// quarter pixel by which OpenCV's doubled-octave positions are shifted (it
/// reports `x_d / 2` for the doubled pixel whose centre is `x_d / 2 - 1/4`).
#[test]
fn sift_upsample_keeps_keypoint_positions() {
    let Some(ds) = dataset() else { return };
    let sift = |u: f64| SiftExtractor::new(SiftConfig { upsample: u, ..Default::default() });
    let full = sift(2.0).extract(&ds.grey[0]).expect("extract");
    for u in [1.5, 1.0] {
        let f = sift(u).extract(&ds.grey[0]).expect("extract");
        let opts = MatchOptions { ratio: Some(0.6), ..Default::default() };
        let m = match_descriptors(&f.descriptors, &full.descriptors, &opts).expect("match");
        let off: Vec<(f32, f32)> = m
            .iter()
            .map(|x| {
                let (a, b) = (&f.keypoints[x.query as usize], &full.keypoints[x.train as usize]);
                (a.x - b.x, a.y - b.y)
            })
            .collect();
        let n = off.len().max(1) as f32;
        let (dx, dy) = (off.iter().map(|o| o.0).sum::<f32>() / n, off.iter().map(|o| o.1).sum::<f32>() / n);
        let mut r: Vec<f32> = off.iter().map(|o| (o.0 + 0.25).hypot(o.1 + 0.25)).collect();
        r.sort_by(f32::total_cmp);
        let med = r.get(r.len() / 2).copied().unwrap_or(f32::INFINITY);
        println!(
            "upsample {u}: {} features, {} matches to upsample 2, mean offset ({dx:.3}, {dy:.3}) px, median residual {med:.3} px",
            f.len(),
            m.len()
        );
        assert!(m.len() >= 200, "{} matches", m.len());
        assert!((dx + 0.25).abs() < 0.1 && (dy + 0.25).abs() < 0.1, "mean offset ({dx}, {dy}) px");
        assert!(med < 0.3, "median residual {med} px");
    }
}

#[test]
fn extractors_reject_bad_images() {
    let empty = Mat::default();
    assert!(OrbExtractor::default().extract(&empty).is_err());
    let colour = Mat::new_rows_cols_with_default(10, 10, opencv::core::CV_8UC3, Scalar::all(0.0)).expect("mat");
    assert!(SiftExtractor::default().extract(&colour).is_err());
    let flat = Mat::new_rows_cols_with_default(64, 64, CV_8UC1, Scalar::all(128.0)).expect("mat");
    let f = OrbExtractor::default().extract(&flat).expect("flat image is valid");
    assert!(f.is_empty());
}

/// A synthetic textured 640x480 image (checkerboard + blobs).
fn synthetic() -> Mat {
    let mut m = Mat::new_rows_cols_with_default(480, 640, CV_8UC1, Scalar::all(0.0)).expect("mat");
    for y in 0..480 {
        for x in 0..640 {
            let c = ((x / 40 + y / 40) % 2) * 180 + ((x * 7 + y * 13) % 50);
            *m.at_2d_mut::<u8>(y, x).expect("px") = c as u8;
        }
    }
    m
}

#[test]
fn xfeat_on_synthetic_image() {
    let Some(model) = tum::xfeat_model() else {
        assert!(!tum::require_data(), "CI=true but XFeat model missing");
        println!("skipped: no model");
        return;
    };
    let cfg = XFeatConfig { top_k: 1000, dylib_path: tum::ort_dylib(), ..Default::default() };
    let ext = XFeatExtractor::new(&model, cfg).expect("load XFeat");
    let f = ext.extract(&synthetic()).expect("extract");
    assert_eq!(f.kind, FeatureKind::XFeat);
    assert!(f.len() > 50 && f.len() <= 1000, "{} keypoints", f.len());
    assert_eq!(f.descriptors.float_dim(), Some(64));
    assert_eq!(f.descriptors.len(), f.len());
    assert!(f.keypoints.iter().all(|k| k.x >= 0.0 && k.x < 640.0 && k.y >= 0.0 && k.y < 480.0));
    assert!(f.keypoints.windows(2).all(|w| w[0].response >= w[1].response));
    let m = match_descriptors(&f.descriptors, &f.descriptors, &MatchOptions::default()).expect("match");
    assert!(m.iter().filter(|x| x.query == x.train).count() as f64 > 0.5 * f.len() as f64);
}
