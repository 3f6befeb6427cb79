//! Rendered ground truth for the library tests (sim-scene bridge abutment).
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::{Arc, OnceLock};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use sim_geometry::camera::PinholeCamera;
use sim_geometry::{CamRef, MapRef, Transform};
use sim_localize::{
    CandidateAnchor, DepthEncoding, DepthImage, EncodedImage, Engine, Extractors, FeatureType, ImageFormat, ModelPaths,
    QueryView, RgbdView,
};
use sim_scene::library::{BridgeConfig, BridgeScene, bridge_abutment_with};
use sim_scene::{Frame, RenderOptions, SensorNoise, render_pinhole};

pub const ORB: FeatureType = FeatureType::Orb;

pub fn bridge() -> &'static BridgeScene {
    static B: OnceLock<BridgeScene> = OnceLock::new();
    B.get_or_init(|| bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() }).unwrap())
}

/// Orbit poses around the pier (5° apart), camera-to-world.
pub fn orbit() -> Vec<Isometry3<f64>> {
    bridge().trajectory(72)
}

/// An engine without learned models (XFeat unavailable).
pub fn engine() -> Engine {
    Engine::new(Extractors::new(ModelPaths { models_dir: "/nonexistent-models".into(), ort_dylib: None }), 40_000_000)
}

pub fn camera(w: u32, h: u32, hfov: f64) -> PinholeCamera {
    PinholeCamera::from_hfov(w, h, hfov)
}

/// `T_{c_r}^{m_r}` of a camera-to-world pose.
pub fn reference(pose: &Isometry3<f64>) -> Transform<MapRef, CamRef> {
    Transform::from_isometry(*pose)
}

/// Renders with 2 grey levels of image noise and `depth_sigma` metres of depth noise.
pub fn render(cam: &PinholeCamera, pose: &Isometry3<f64>, depth_sigma: f64, seed: u64) -> Frame {
    let opts = RenderOptions {
        noise: Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: depth_sigma, seed }),
        ..Default::default()
    };
    render_pinhole(&bridge().scene, cam, pose, &opts)
}

pub fn png_rgb(f: &Frame) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, f.width, f.height);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut w = e.write_header().unwrap();
        w.write_image_data(&f.rgb).unwrap();
    }
    out
}

pub fn image(f: &Frame) -> EncodedImage {
    EncodedImage { format: ImageFormat::Png, data: png_rgb(f) }
}

pub fn depth_f32(f: &Frame) -> DepthImage {
    DepthImage {
        encoding: DepthEncoding::RawF32Le,
        data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
        width: f.width,
        height: f.height,
        units_per_metre: 0.0,
    }
}

/// An RGB-D reference view at `pose` with 1.5 cm depth noise.
pub fn rgbd_view(cam: &PinholeCamera, pose: &Isometry3<f64>, seed: u64) -> RgbdView {
    let f = render(cam, pose, 0.015, seed);
    RgbdView { image: image(&f), depth: depth_f32(&f), camera: *cam }
}

/// The RGB-D anchor of orbit pose `i`.
pub fn anchor_at(i: usize, cam: &PinholeCamera) -> Arc<CandidateAnchor> {
    let poses = orbit();
    let built = engine().rgbd_anchor(ORB, "rgbd", &rgbd_view(cam, &poses[i], i as u64)).unwrap();
    assert!(built.features.points.len() >= 100, "{} anchor points", built.features.points.len());
    CandidateAnchor::from_built(&format!("a{i}"), built, reference(&poses[i]))
}

/// A single-image (SSL) query view of `f`.
pub fn ssl_view(cam: &PinholeCamera, f: &Frame) -> QueryView {
    engine().pinhole_view(ORB, "query", &image(f), cam, Transform::identity()).unwrap()
}

/// `pose` turned by `yaw_deg` about its camera y axis (and `pitch_deg` about x).
pub fn turned(pose: &Isometry3<f64>, yaw_deg: f64, pitch_deg: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch_deg.to_radians());
    pose * Isometry3::from_parts(Default::default(), r)
}

pub fn cm(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm() * 100.0,
        (a.rotation.inverse() * b.rotation).angle().to_degrees(),
    )
}

/// Mean displacement (cm) of the fiducial corners when content is placed with
/// the estimated instead of the true query pose (thesis §4.6.3).
pub fn fiducial_error_cm(est_map_from_q: &Isometry3<f64>, true_map_from_q: &Isometry3<f64>) -> f64 {
    let fid = &bridge().fiducials[1];
    let d = est_map_from_q * true_map_from_q.inverse();
    fid.corners_world.iter().map(|p: &Point3<f64>| (d * p - p).norm() * 100.0).sum::<f64>() / 4.0
}
