//! End-to-end SSL measurement on TUM RGB-D fr2_desk (thesis Ch. 4, Eq. 4.2-4.4).
//!
//! Even frames are reference frames; each consecutive pair of reference frames
//! forms one anchor (matched keypoints triangulated with the ground-truth
//! poses, kept in the first frame's camera frame, stored as a blob). Every odd
//! frame is a query: extract, rank anchors by VLAD (vocabulary trained on the
//! anchors), match against the top anchors jointly, P3P LO-RANSAC + LM
//! refinement on all inliers (`sim-pose`), compare with ground truth.
//!
//! Run: `taskset -c 0 cargo run --release -p sim-features --example tum_eval [orb|sift|xfeat]...`

#[allow(dead_code)]
mod tum {
    include!("../tests/common/tum.rs");
}

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use sim_features::{
    AnchorFeatures, DescriptorEncoding, FeatureExtractor, Features, GlobalDescriptor, GlobalEncoder, HashedBow,
    MatchOptions, OrbExtractor, Retrieval, SiftExtractor, Vocabulary, XFeatConfig, XFeatExtractor, match_descriptors,
};
use sim_pose::{Camera, Observation, RansacOptions, TriangulationOptions, estimate_pose, triangulate_with};
use std::time::Instant;
use tum::{Dataset, Intrinsics};

/// Top anchors matched jointly per query.
const TOP_ANCHORS: usize = 3;

struct Anchor {
    ref_frame: usize,
    world_from_ref: Isometry3<f64>,
    features: AnchorFeatures,
    global: GlobalDescriptor,
}

fn bearing(cam: &Intrinsics, x: f32, y: f32) -> Unit<Vector3<f64>> {
    let (u, v) = cam.undistort(f64::from(x), f64::from(y));
    Unit::new_normalize(Vector3::new(u, v, 1.0))
}

/// Triangulates the matches of reference frames `i` and `j`; points in frame `i`'s camera.
fn build_anchor(
    ds: &Dataset,
    feats: &[Features],
    i: usize,
    j: usize,
) -> Result<AnchorFeatures, Box<dyn std::error::Error>> {
    let (fi, fj) = (&feats[i], &feats[j]);
    let matches = match_descriptors(&fi.descriptors, &fj.descriptors, &MatchOptions::default())?;
    let (ci, cj) = (ds.poses[i].inverse(), ds.poses[j].inverse());
    let opts = TriangulationOptions { min_parallax_deg: 0.75, max_angular_error: 1.5 / ds.cam.fx, iterations: 10 };
    let (mut keep, mut pts) = (Vec::new(), Vec::new());
    for m in &matches {
        let (a, b) = (&fi.keypoints[m.query as usize], &fj.keypoints[m.train as usize]);
        let views = [(ci, bearing(&ds.cam, a.x, a.y)), (cj, bearing(&ds.cam, b.x, b.y))];
        if let Ok(t) = triangulate_with(&views, &opts) {
            let p = ci * t.point;
            if p.z > 0.1 && p.z < 10.0 {
                keep.push(m.query as usize);
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
    }
    Ok(AnchorFeatures::new(fi.select(&keep)?, pts, ds.width, ds.height)?)
}

/// Wall clock and on-CPU time of this thread (`/proc/thread-self/schedstat`),
/// so timings stay meaningful on a loaded machine.
#[derive(Clone, Copy)]
struct Tick(Instant, f64);

fn tick() -> Tick {
    let cpu = std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-6);
    Tick(Instant::now(), cpu)
}

fn stats(v: &mut [f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.95))
}

fn run(name: &str, ext: &dyn FeatureExtractor, ds: &Dataset) -> Result<(), Box<dyn std::error::Error>> {
    let feats: Vec<Features> = ds.grey.iter().map(|g| ext.extract(g)).collect::<Result<_, _>>()?;
    let refs: Vec<usize> = (0..ds.len()).step_by(2).collect();
    let mut blobs = Vec::new();
    for w in refs.windows(2) {
        let a = build_anchor(ds, &feats, w[0], w[1])?;
        blobs.push((w[0], a.to_bytes(DescriptorEncoding::I8)));
    }
    // The service reads anchors back from their blobs.
    let decoded: Vec<(usize, AnchorFeatures)> =
        blobs.iter().map(|(f, b)| AnchorFeatures::from_bytes(b).map(|a| (*f, a))).collect::<Result<_, _>>()?;
    let sets: Vec<_> = decoded.iter().map(|(_, a)| &a.descriptors).collect();
    let encoder = GlobalEncoder::Vlad(Vocabulary::train(ext.kind(), &sets, 32, 15, 7)?);
    let fallback = GlobalEncoder::Hashed(HashedBow::new(ext.kind()));
    let mut anchors = Vec::new();
    let mut fb_globals = Vec::new();
    for (f, a) in decoded {
        let global = encoder.encode(&a.descriptors)?;
        fb_globals.push((anchors.len(), fallback.encode(&a.descriptors)?));
        anchors.push(Anchor { ref_frame: f, world_from_ref: ds.poses[f], features: a, global });
    }
    let globals: Vec<(usize, GlobalDescriptor)> =
        anchors.iter().enumerate().map(|(k, a)| (k, a.global.clone())).collect();
    let mean_pts = anchors.iter().map(|a| a.features.points.len()).sum::<usize>() / anchors.len().max(1);
    let mean_bytes = blobs.iter().map(|(_, b)| b.len()).sum::<usize>() / blobs.len().max(1);

    let cam = Camera::pinhole(Isometry3::identity(), ds.cam.fx, ds.cam.fy);
    let (mut te, mut re) = (Vec::new(), Vec::new());
    let (mut t_ext, mut t_ret, mut t_mat, mut t_pose, mut t_all) = (vec![], vec![], vec![], vec![], vec![]);
    let (mut ok, mut good, mut total, mut top1_near, mut fb_top1_near) = (0, 0, 0, 0, 0);
    for q in (1..ds.len()).step_by(2) {
        total += 1;
        let t0 = tick();
        let f = ext.extract(&ds.grey[q])?;
        let t1 = tick();
        let g = encoder.encode(&f.descriptors)?;
        let ranked = Retrieval::rank(&g, &globals, TOP_ANCHORS);
        let t2 = tick();
        let near = |k: usize| anchors[k].ref_frame + 1 == q || anchors[k].ref_frame + 3 == q;
        top1_near += usize::from(ranked.first().is_some_and(|r| near(r.0)));
        let mut obs = Vec::new();
        for &(k, _) in &ranked {
            let a = &anchors[k];
            let ms = match_descriptors(&f.descriptors, &a.features.descriptors, &MatchOptions::default())?;
            for m in ms {
                let kp = &f.keypoints[m.query as usize];
                let p = a.features.points[m.train as usize];
                let pw = a.world_from_ref * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                obs.push(Observation { camera: 0, bearing: bearing(&ds.cam, kp.x, kp.y), point: pw });
            }
        }
        let t3 = tick();
        let opts = RansacOptions { threshold: 2.0, min_inliers: 30, max_iterations: 2000, ..Default::default() };
        let est = estimate_pose(&[cam], &obs, &opts);
        let t4 = tick();
        // Vocabulary-free fallback retrieval, evaluated outside the timed path.
        let fb = Retrieval::rank(&fallback.encode(&f.descriptors)?, &fb_globals, 1);
        fb_top1_near += usize::from(fb.first().is_some_and(|r| near(r.0)));
        let ms = |a: Tick, b: Tick| ((b.0 - a.0).as_secs_f64() * 1e3, b.1 - a.1);
        t_ext.push(ms(t0, t1));
        t_ret.push(ms(t1, t2));
        t_mat.push(ms(t2, t3));
        t_pose.push(ms(t3, t4));
        t_all.push(ms(t0, t4));
        let Ok(est) = est else {
            println!("  [{name}] query {q}: not localized ({} matches)", obs.len());
            continue;
        };
        ok += 1;
        let est_wc = est.rig_from_world.inverse();
        let gt = ds.poses[q];
        let dt = (est_wc.translation.vector - gt.translation.vector).norm() * 100.0;
        let dr = (est_wc.rotation.inverse() * gt.rotation).angle().to_degrees();
        good += usize::from(dt < 5.0 && dr < 5.0);
        te.push(dt);
        re.push(dr);
        println!(
            "  [{name}] query {q}: anchors {:?} matches {} inliers {} err {dt:.2} cm {dr:.3} deg",
            ranked.iter().map(|r| anchors[r.0].ref_frame).collect::<Vec<_>>(),
            obs.len(),
            est.num_inliers
        );
    }
    let (tm, _) = stats(&mut te);
    let (rm, _) = stats(&mut re);
    println!(
        "{name}: anchors {} (mean {mean_pts} pts, {mean_bytes} B) | localized {ok}/{total} | median {tm:.2} cm {rm:.3} deg | recall(5cm,5deg) {:.0}% | VLAD top-1 adjacent {top1_near}/{total}, hashed-BoW {fb_top1_near}/{total}",
        anchors.len(),
        100.0 * good as f64 / total.max(1) as f64
    );
    for (label, v) in
        [("extract", &t_ext), ("retrieve", &t_ret), ("match", &t_mat), ("pose", &t_pose), ("total", &t_all)]
    {
        let (wm, wp) = stats(&mut v.iter().map(|x| x.0).collect::<Vec<_>>());
        let (cm, cp) = stats(&mut v.iter().map(|x| x.1).collect::<Vec<_>>());
        println!("  {label:>8}: cpu {cm:6.1} / {cp:6.1} ms   wall {wm:6.1} / {wp:6.1} ms  (median / p95)");
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    opencv::core::set_num_threads(1)?;
    let Some(ds) = Dataset::load()? else {
        println!("skipped: no data");
        return Ok(());
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let want = |k: &str| args.is_empty() || args.iter().any(|a| a == k);
    if want("orb") {
        run("ORB", &OrbExtractor::default(), &ds)?;
    }
    if want("sift") {
        run("RootSIFT", &SiftExtractor::default(), &ds)?;
    }
    if want("xfeat") {
        match tum::xfeat_model() {
            Some(model) => {
                let cfg = XFeatConfig { dylib_path: tum::ort_dylib(), ..Default::default() };
                run("XFeat", &XFeatExtractor::new(&model, cfg)?, &ds)?;
            }
            None => println!("XFeat skipped: no model"),
        }
    }
    Ok(())
}
