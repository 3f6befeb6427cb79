//! Rendered ground truth for the gRPC tests (sim-scene bridge abutment) as API messages.
#![allow(dead_code, clippy::unwrap_used)]

pub mod stack;

use std::sync::OnceLock;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use sim_geometry::camera::PinholeCamera;
use sim_kit::convert::rigid_to_pb;
use sim_proto::v1 as pb;
use sim_scene::library::{BridgeConfig, BridgeScene, bridge_abutment_with};
use sim_scene::{Frame, RenderOptions, SensorNoise, render_pinhole};

pub fn bridge() -> &'static BridgeScene {
    static B: OnceLock<BridgeScene> = OnceLock::new();
    B.get_or_init(|| bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() }).unwrap())
}

/// Orbit poses around the pier (5° apart), camera-to-world.
pub fn orbit() -> Vec<Isometry3<f64>> {
    bridge().trajectory(72)
}

pub fn camera(w: u32, h: u32, hfov: f64) -> PinholeCamera {
    PinholeCamera::from_hfov(w, h, hfov)
}

pub fn intrinsics(c: &PinholeCamera) -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics { fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, width: c.width, height: c.height, distortion: None }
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

pub fn image(f: &Frame) -> Option<pb::EncodedImage> {
    Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: png_rgb(f) })
}

pub fn depth_f32(f: &Frame) -> pb::DepthImage {
    pb::DepthImage {
        encoding: pb::DepthEncoding::RawF32Le as i32,
        data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
        width: f.width,
        height: f.height,
        units_per_metre: 0.0,
    }
}

pub fn pose_pb(from: &str, to: &str, iso: &Isometry3<f64>) -> Option<pb::RigidTransform> {
    Some(rigid_to_pb(from, to, iso))
}

/// An RGB-D reference view at `pose` with 1.5 cm depth noise.
pub fn rgbd_view(cam: &PinholeCamera, pose: &Isometry3<f64>, seed: u64) -> pb::RgbdView {
    let f = render(cam, pose, 0.015, seed);
    pb::RgbdView {
        image: image(&f),
        depth: Some(depth_f32(&f)),
        camera: Some(intrinsics(cam)),
        reference_pose: pose_pb("c_r", "m_r", pose),
    }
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

/// A TUM-style 16-bit greyscale PNG of `f`'s depth at `units_per_metre`
/// (depth beyond the 16-bit range, or missing, stored as 0 = no depth).
pub fn depth_png16(f: &Frame, units_per_metre: f64) -> Vec<u8> {
    let px: Vec<u8> = f
        .depth_m
        .iter()
        .map(|&d| {
            let u = f64::from(d) * units_per_metre;
            if d.is_finite() && d > 0.0 && u < 65535.0 { u.round() as u16 } else { 0 }
        })
        .flat_map(u16::to_be_bytes)
        .collect();
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, f.width, f.height);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Sixteen);
        let mut w = e.write_header().unwrap();
        w.write_image_data(&px).unwrap();
    }
    out
}
