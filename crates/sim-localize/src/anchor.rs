//! Building a spatial anchor (thesis Eq. 4.2, `A = SSL_A(I_r, D^{c_r}, T_{c_r}^{m_r})`):
//! keypoints of the reference image with 3D points `X^{c_r}` in the reference
//! camera frame, either back-projected from a registered depth image (RGB-D /
//! LiDAR) or triangulated from several posed images, plus a global descriptor
//! for retrieval (the `V_{rj}` of Eq. 5.1).

use std::sync::Arc;

use nalgebra::{Point2, Unit, Vector3};
use sim_features::{
    AnchorFeatures, DescriptorEncoding, Descriptors, FeatureKind, Features, GlobalDescriptor, HashedBow, MatchOptions,
    match_descriptors,
};
use sim_geometry::camera::PinholeCamera;
use sim_geometry::{CamRef, MapRef, NamedTransform, Transform};
use sim_pose::{TriangulationOptions, triangulate_with};

use crate::extract::{FeatureType, bearing};
use crate::image::{self, DEPTH_RANGE_M, DepthImage, EncodedImage};
use crate::solve::CandidateAnchor;
use crate::{Engine, Error};

/// Fewest keypoints with a 3D point an anchor may have.
pub const MIN_ANCHOR_POINTS: usize = 30;

/// A reference view with registered depth (thesis §4.3: `I_r`, `D^{c_r}`).
#[derive(Debug, Clone)]
pub struct RgbdView {
    pub image: EncodedImage,
    pub depth: DepthImage,
    pub camera: PinholeCamera,
}

/// A reference image with its camera pose `T_{c_i}^{m_r}` in the reference map.
#[derive(Debug, Clone)]
pub struct PosedImage {
    pub image: EncodedImage,
    pub camera: PinholeCamera,
    pub pose: Transform<MapRef, CamRef>,
}

/// An anchor ready to store: keypoints, descriptors and points `X^{c_r}`, and
/// the global descriptor.
#[derive(Debug, Clone)]
pub struct BuiltAnchor {
    pub features: AnchorFeatures,
    pub global: GlobalDescriptor,
}

impl BuiltAnchor {
    /// The stored form of the features (binary descriptors as bits, float ones as `i8`).
    pub fn features_blob(&self) -> Vec<u8> {
        let enc = if self.features.kind.is_binary() { DescriptorEncoding::Binary } else { DescriptorEncoding::I8 };
        self.features.to_bytes(enc)
    }
}

impl Engine {
    /// RGB-D anchor: keypoints with valid depth, back-projected into `c_r`.
    /// `field` names the view in errors (`{field}.image`, `{field}.depth`).
    pub fn rgbd_anchor(&self, ft: FeatureType, field: &str, v: &RgbdView) -> Result<BuiltAnchor, Error> {
        let ex = self.extractors.get(ft)?;
        let image_field = format!("{field}.image");
        let grey = image::decode_grey(&image_field, &v.image, self.max_pixels)?;
        image::check_size(&image_field, &grey, &v.camera)?;
        let size = image::mat_size(&grey);
        let depth = image::depth_metres(&format!("{field}.depth"), &v.depth, size, self.max_pixels)?;
        let f = ex.extract(&grey)?;
        let (keep, pts) = rgbd_points(&f, &v.camera, &depth);
        finish(&f, &keep, pts, size, "the depth image")
    }

    /// Triangulated anchor from posed images; the first image is the
    /// reference. `field` names the list in errors (`{field}[i].image`).
    pub fn posed_anchor(&self, ft: FeatureType, field: &str, images: &[PosedImage]) -> Result<BuiltAnchor, Error> {
        if images.len() < 2 {
            return Err(Error::invalid(field, "triangulation needs at least 2 posed images"));
        }
        let ex = self.extractors.get(ft)?;
        let mut views = Vec::with_capacity(images.len());
        let mut size = (0, 0);
        for (i, p) in images.iter().enumerate() {
            let image_field = format!("{field}[{i}].image");
            let grey = image::decode_grey(&image_field, &p.image, self.max_pixels)?;
            image::check_size(&image_field, &grey, &p.camera)?;
            if i == 0 {
                size = image::mat_size(&grey);
            }
            views.push(PosedFeatures { features: ex.extract(&grey)?, camera: p.camera, map_from_camera: p.pose });
        }
        let (keep, pts) = triangulated_points(field, &views)?;
        finish(&views[0].features, &keep, pts, size, "triangulation of the posed images")
    }
}

impl CandidateAnchor {
    /// A candidate from a freshly built anchor at `T_{c_r}^{m_r}` (frames `c_r`, `m_r`).
    pub fn from_built(name: &str, built: BuiltAnchor, map_from_ref: Transform<MapRef, CamRef>) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            version: 1,
            map_from_ref,
            ref_frame: "c_r".into(),
            map_frame: "m_r".into(),
            features: built.features,
            global: built.global,
        })
    }

    /// A candidate from a stored anchor: its reference pose, its features
    /// blob ([`BuiltAnchor::features_blob`]) and its stored global descriptor.
    pub fn from_stored(
        name: &str,
        version: i64,
        pose: &NamedTransform,
        features: &[u8],
        global: Vec<f32>,
    ) -> Result<Self, Error> {
        let features = AnchorFeatures::from_bytes(features)
            .map_err(|e| Error::Internal(format!("anchor {name}: unreadable features blob: {e}")))?;
        let global = stored_global(global, features.kind);
        Ok(Self {
            name: name.into(),
            version,
            map_from_ref: Transform::from_isometry(pose.iso),
            ref_frame: pose.from_frame.clone(),
            map_frame: pose.to_frame.clone(),
            features,
            global,
        })
    }
}

/// The vocabulary-free global descriptor used for retrieval (same encoder for
/// anchors and queries, so ranking is honest: no ground truth involved).
pub(crate) fn global_descriptor(f: &Descriptors, kind: FeatureKind) -> Result<GlobalDescriptor, Error> {
    HashedBow::new(kind).encode(f).map_err(|e| Error::feature("global descriptor", e))
}

/// Rebuilds a stored global descriptor (tagged like [`global_descriptor`]).
fn stored_global(data: Vec<f32>, kind: FeatureKind) -> GlobalDescriptor {
    let tag = HashedBow::new(kind);
    GlobalDescriptor { kind: sim_features::retrieval::GlobalKind::Hashed { kind, seed: tag.seed }, data }
}

/// Keeps the features listed in `keep` with their points;
/// [`Error::TooFewAnchorPoints`] when fewer than [`MIN_ANCHOR_POINTS`] survive.
fn finish(
    features: &Features,
    keep: &[usize],
    points: Vec<[f32; 3]>,
    size: (u32, u32),
    from: &'static str,
) -> Result<BuiltAnchor, Error> {
    if keep.len() < MIN_ANCHOR_POINTS {
        return Err(Error::TooFewAnchorPoints { kept: keep.len(), total: features.len(), from });
    }
    let sel = features.select(keep).map_err(|e| Error::feature("anchor", e))?;
    let global = global_descriptor(&sel.descriptors, sel.kind)?;
    let features = AnchorFeatures::new(sel, points, size.0, size.1).map_err(|e| Error::feature("anchor", e))?;
    Ok(BuiltAnchor { features, global })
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

/// A view's `T_map^cam` and the bearing of a keypoint in it.
type Ray = (nalgebra::Isometry3<f64>, Unit<Vector3<f64>>);

/// The kept keypoints (indices) and their points `X^{c_r}`.
type Points = (Vec<usize>, Vec<[f32; 3]>);

/// Back-projects keypoints with valid depth (undistorted first) into `c_r`.
fn rgbd_points(f: &Features, cam: &PinholeCamera, depth: &[f32]) -> Points {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (mut keep, mut pts) = (Vec::new(), Vec::new());
    for (i, k) in f.keypoints.iter().enumerate() {
        let Some(d) = depth_at(depth, w, h, k.x, k.y) else { continue };
        if !(DEPTH_RANGE_M.0..DEPTH_RANGE_M.1).contains(&d) {
            continue;
        }
        let n = cam.pixel_to_normalized(&Point2::new(f64::from(k.x), f64::from(k.y)));
        keep.push(i);
        pts.push([(n.x * d) as f32, (n.y * d) as f32, d as f32]);
    }
    (keep, pts)
}

/// One posed view for triangulation: features, camera and its pose in the map.
struct PosedFeatures {
    features: Features,
    camera: PinholeCamera,
    map_from_camera: Transform<MapRef, CamRef>,
}

/// Matches the reference view (`views[0]`) against every other view and
/// triangulates each matched reference keypoint from all its views; points
/// are expressed in the reference camera frame.
fn triangulated_points(field: &str, views: &[PosedFeatures]) -> Result<Points, Error> {
    let r = &views[0];
    let ref_from_map = r.map_from_camera.inverse();
    // Per reference keypoint: (camera-from-map, bearing) of every view that saw it.
    let mut rays: Vec<Vec<Ray>> = vec![Vec::new(); r.features.len()];
    for (i, k) in r.features.keypoints.iter().enumerate() {
        rays[i].push((*ref_from_map.isometry(), bearing(&r.camera, k.x, k.y)));
    }
    let mut pixel_err = 1.5 / r.camera.fx;
    for v in &views[1..] {
        pixel_err = pixel_err.max(1.5 / v.camera.fx);
        let ms = match_descriptors(&r.features.descriptors, &v.features.descriptors, &MatchOptions::default())
            .map_err(|e| Error::invalid(field, format!("features cannot be matched: {e}")))?;
        let cam_from_map = *v.map_from_camera.inverse().isometry();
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

/// Keyframe selection of a mapping run (reference camera poses `T_{c_r}^{m_r}`):
/// keep frame 0, then every frame that moved at least `min_t` metres or turned
/// at least `min_deg` from the last kept one (both 0 keeps every frame).
pub fn select_keyframes(poses: &[Transform<MapRef, CamRef>], min_t: f64, min_deg: f64) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let Some(&last) = kept.last() else {
            kept.push(i);
            continue;
        };
        let q = &poses[last];
        let dt = (p.translation() - q.translation()).norm();
        let dr = (q.rotation().inverse() * p.rotation()).angle().to_degrees();
        if (min_t <= 0.0 && min_deg <= 0.0) || (min_t > 0.0 && dt >= min_t) || (min_deg > 0.0 && dr >= min_deg) {
            kept.push(i);
        }
    }
    kept
}
