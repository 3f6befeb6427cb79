//! Building a spatial anchor (thesis Eq. 4.2, `A = (X^{c_r}, d^r, T^{m_r}_{c_r})`):
//! keypoints of the reference image with 3D points in the reference camera frame
//! `c_r`, either back-projected from a registered depth image (RGB-D / LiDAR) or
//! triangulated from several posed images, plus a global descriptor for retrieval.

use nalgebra::{Isometry3, Unit, Vector3};
use opencv::core::Vector;
use opencv::prelude::*;
use sim_features::{AnchorFeatures, Features, GlobalDescriptor, HashedBow, MatchOptions, match_descriptors};
use sim_geometry::camera::PinholeCamera;
use sim_pose::{TriangulationOptions, triangulate_with};
use sim_proto::v1 as pb;

use crate::Error;
use crate::extract::bearing;

/// Fewest keypoints with a 3D point an anchor may have.
pub const MIN_ANCHOR_POINTS: usize = 30;
/// Accepted depth range of anchor points in the reference camera, metres.
pub const DEPTH_RANGE_M: (f64, f64) = (0.05, 150.0);

/// An anchor ready to store.
#[derive(Debug, Clone)]
pub struct BuiltAnchor {
    pub features: AnchorFeatures,
    pub global: GlobalDescriptor,
}

/// The vocabulary-free global descriptor used for retrieval (same encoder for
/// anchors and queries, so ranking is honest: no ground truth involved).
pub fn global_descriptor(
    f: &sim_features::Descriptors,
    kind: sim_features::FeatureKind,
) -> Result<GlobalDescriptor, Error> {
    HashedBow::new(kind).encode(f).map_err(|e| Error::feature("global descriptor", e))
}

/// Rebuilds a stored global descriptor (tagged like [`global_descriptor`]).
pub fn stored_global(data: Vec<f32>, kind: sim_features::FeatureKind) -> GlobalDescriptor {
    let tag = HashedBow::new(kind);
    GlobalDescriptor { kind: sim_features::retrieval::GlobalKind::Hashed { kind, seed: tag.seed }, data }
}

/// Keeps the features listed in `keep` with their points; FAILED_PRECONDITION
/// when fewer than [`MIN_ANCHOR_POINTS`] survive.
pub fn finish(
    features: &Features,
    keep: &[usize],
    points: Vec<[f32; 3]>,
    size: (u32, u32),
    how: &str,
) -> Result<BuiltAnchor, Error> {
    if keep.len() < MIN_ANCHOR_POINTS {
        return Err(Error::Precondition(format!(
            "anchor: only {} of {} keypoints got a 3D point from {how}, need at least {MIN_ANCHOR_POINTS}",
            keep.len(),
            features.len()
        )));
    }
    let sel = features.select(keep).map_err(|e| Error::feature("anchor", e))?;
    let global = global_descriptor(&sel.descriptors, sel.kind)?;
    let features = AnchorFeatures::new(sel, points, size.0, size.1).map_err(|e| Error::feature("anchor", e))?;
    Ok(BuiltAnchor { features, global })
}

/// Decodes a depth image to metres (0 = no depth). Its size must equal the
/// colour image's `size`.
pub fn depth_metres(field: &str, d: &pb::DepthImage, size: (u32, u32), max_pixels: u64) -> Result<Vec<f32>, Error> {
    if (d.width, d.height) != size {
        return Err(Error::invalid(format!(
            "{field}: depth size {}x{} does not match image size {}x{}",
            d.width, d.height, size.0, size.1
        )));
    }
    let n = size.0 as usize * size.1 as usize;
    let le16 = |b: &[u8]| b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect::<Vec<u16>>();
    let units = d.units_per_metre;
    let scale = |v: Vec<u16>| -> Vec<f32> {
        v.into_iter().map(|u| if u == 0 { 0.0 } else { (f64::from(u) / units) as f32 }).collect()
    };
    let out: Vec<f32> = match pb::DepthEncoding::try_from(d.encoding) {
        Ok(pb::DepthEncoding::RawU16Le) => scale(le16(&d.data)),
        Ok(pb::DepthEncoding::RawF32Le) => d
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
            .collect(),
        Ok(pb::DepthEncoding::Png16) => {
            let (fmt, w, h) = sim_features::probe(&d.data).map_err(|e| Error::decode(&format!("{field}.data"), e))?;
            if u64::from(w) * u64::from(h) > max_pixels {
                return Err(Error::TooLarge(format!(
                    "{field}: depth {w}x{h} exceeds the pixel budget of {max_pixels}"
                )));
            }
            if fmt != sim_features::ImageFormat::Png || (w, h) != size {
                return Err(Error::invalid(format!(
                    "{field}.data: expected a {}x{} PNG, got {fmt:?} {w}x{h}",
                    size.0, size.1
                )));
            }
            let buf = Vector::<u8>::from_slice(&d.data);
            let m = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_ANYDEPTH)
                .map_err(|e| Error::invalid(format!("{field}.data: corrupt PNG: {e}")))?;
            if m.empty() || m.typ() != opencv::core::CV_16UC1 {
                return Err(Error::invalid(format!("{field}.data: not a 16-bit greyscale PNG")));
            }
            let v = m.data_typed::<u16>().map_err(|e| Error::invalid(format!("{field}.data: {e}")))?.to_vec();
            scale(v)
        }
        _ => return Err(Error::invalid(format!("{field}.encoding: unsupported"))),
    };
    if out.len() != n {
        return Err(Error::invalid(format!("{field}.data: {} depth values for {n} pixels", out.len())));
    }
    check_scale(field, d, &out)?;
    Ok(out)
}

/// INVALID_ARGUMENT when the median valid depth lies outside [`DEPTH_RANGE_M`]:
/// the depth is in the wrong unit (e.g. `units_per_metre` 1 for a TUM PNG
/// stored at 5000 units per metre gives kilometres; millimetres sent as
/// float metres give hundreds of metres). An all-zero depth is left to the
/// anchor-point count (FAILED_PRECONDITION).
fn check_scale(field: &str, d: &pb::DepthImage, depth: &[f32]) -> Result<(), Error> {
    let mut valid: Vec<f32> = depth.iter().step_by(7).copied().filter(|v| *v > 0.0).collect();
    if valid.is_empty() {
        return Ok(());
    }
    let mid = valid.len() / 2;
    let median = f64::from(*valid.select_nth_unstable_by(mid, f32::total_cmp).1);
    if (DEPTH_RANGE_M.0..DEPTH_RANGE_M.1).contains(&median) {
        return Ok(());
    }
    let hint = match pb::DepthEncoding::try_from(d.encoding) {
        Ok(pb::DepthEncoding::RawF32Le) => "float depth must be in metres".to_string(),
        _ => format!("check units_per_metre ({}; TUM-style PNGs use 5000, millimetre depth 1000)", d.units_per_metre),
    };
    Err(Error::invalid(format!(
        "{field}: median depth {median:.3} m is outside {}..{} m, so the depth scale is wrong: {hint}",
        DEPTH_RANGE_M.0, DEPTH_RANGE_M.1
    )))
}

/// Depth at a keypoint: mean of the valid 3x3 neighbourhood of the nearest
/// pixel, `None` on missing depth or a depth discontinuity.
fn depth_at(depth: &[f32], w: usize, h: usize, x: f32, y: f32) -> Option<f64> {
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    if cx < 1 || cy < 1 || cx + 1 >= w as i64 || cy + 1 >= h as i64 {
        return None;
    }
    let mut v = Vec::with_capacity(9);
    for dy in -1..=1 {
        for dx in -1..=1 {
            let d = depth[(cy + dy) as usize * w + (cx + dx) as usize];
            if d > 0.0 {
                v.push(f64::from(d));
            }
        }
    }
    if v.len() < 5 {
        return None;
    }
    let (lo, hi) = v.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (hi - lo <= 0.05 * mean + 0.06).then_some(mean)
}

/// Back-projects keypoints with valid depth (undistorted first) into `c_r`.
pub fn rgbd_points(f: &Features, cam: &PinholeCamera, depth: &[f32]) -> (Vec<usize>, Vec<[f32; 3]>) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (mut keep, mut pts) = (Vec::new(), Vec::new());
    for (i, k) in f.keypoints.iter().enumerate() {
        let Some(d) = depth_at(depth, w, h, k.x, k.y) else { continue };
        if !(DEPTH_RANGE_M.0..DEPTH_RANGE_M.1).contains(&d) {
            continue;
        }
        let n = cam.pixel_to_normalized(&nalgebra::Point2::new(f64::from(k.x), f64::from(k.y)));
        keep.push(i);
        pts.push([(n.x * d) as f32, (n.y * d) as f32, d as f32]);
    }
    (keep, pts)
}

/// One posed view for triangulation: features, camera and `T_c^mr` (camera -> map).
#[derive(Debug)]
pub struct PosedFeatures {
    pub features: Features,
    pub camera: PinholeCamera,
    pub map_from_camera: Isometry3<f64>,
}

/// Matches the reference view (`views[0]`) against every other view and
/// triangulates each matched reference keypoint from all its views; points
/// are expressed in the reference camera frame.
pub fn triangulated_points(views: &[PosedFeatures]) -> Result<(Vec<usize>, Vec<[f32; 3]>), Error> {
    let r = &views[0];
    let ref_from_map = r.map_from_camera.inverse();
    let mut rays: Vec<Vec<(Isometry3<f64>, Unit<Vector3<f64>>)>> = vec![Vec::new(); r.features.len()];
    for (i, k) in r.features.keypoints.iter().enumerate() {
        rays[i].push((ref_from_map, bearing(&r.camera, k.x, k.y)));
    }
    let mut pixel_err = 1.5 / r.camera.fx;
    for v in &views[1..] {
        pixel_err = pixel_err.max(1.5 / v.camera.fx);
        let ms = match_descriptors(&r.features.descriptors, &v.features.descriptors, &MatchOptions::default())
            .map_err(|e| Error::invalid(format!("posed_images: features cannot be matched: {e}")))?;
        let cam_from_map = v.map_from_camera.inverse();
        for m in ms {
            let k = &v.features.keypoints[m.train as usize];
            rays[m.query as usize].push((cam_from_map, bearing(&v.camera, k.x, k.y)));
        }
    }
    let opts = TriangulationOptions { min_parallax_deg: 0.75, max_angular_error: pixel_err, iterations: 10 };
    let (mut keep, mut pts) = (Vec::new(), Vec::new());
    for (i, views) in rays.iter().enumerate().filter(|(_, v)| v.len() >= 2) {
        // All views first; on failure (an outlier match), the best single pair.
        let t = triangulate_with(views, &opts)
            .ok()
            .or_else(|| views[1..].iter().find_map(|v| triangulate_with(&[views[0], *v], &opts).ok()));
        let Some(t) = t else { continue };
        let p = ref_from_map * t.point;
        if (DEPTH_RANGE_M.0..DEPTH_RANGE_M.1).contains(&p.z) {
            keep.push(i);
            pts.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    Ok((keep, pts))
}

/// Keyframe selection of a mapping run: keep frame 0, then every frame that
/// moved at least `min_t` metres or turned at least `min_deg` from the last kept
/// one (both 0 keeps every frame).
pub fn select_keyframes(poses: &[Isometry3<f64>], min_t: f64, min_deg: f64) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let Some(&last) = kept.last() else {
            kept.push(i);
            continue;
        };
        let q = &poses[last];
        let dt = (p.translation.vector - q.translation.vector).norm();
        let dr = (q.rotation.inverse() * p.rotation).angle().to_degrees();
        if (min_t <= 0.0 && min_deg <= 0.0) || (min_t > 0.0 && dt >= min_t) || (min_deg > 0.0 && dr >= min_deg) {
            kept.push(i);
        }
    }
    kept
}
