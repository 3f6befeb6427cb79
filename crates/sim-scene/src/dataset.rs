//! PNG writers for frames and the posed-dataset layout of `shared/README.md`:
//! `camera.txt` (`fx fy cx cy`, optional `dist k1 k2 p1 p2 k3`, `depth_scale`),
//! `groundtruth.txt` (`name tx ty tz qx qy qz qw`, camera-to-world, metres),
//! `rgb/<name>.png` and `depth/<name>.png` (16-bit, `depth_scale` units per metre).

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use sim_geometry::camera::PinholeCamera;

use crate::error::SceneError;
use crate::render::{Frame, RenderOptions, render_pinhole};
use crate::scene::Scene;

/// Default depth PNG scale: 1000 units per metre (1 mm steps, up to 65.5 m).
pub const DEFAULT_DEPTH_SCALE: f64 = 1000.0;

fn write_png(
    path: &Path,
    w: u32,
    h: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), SceneError> {
    let file = File::create(path).map_err(|e| SceneError::io(path, e))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
    enc.set_color(color);
    enc.set_depth(depth);
    let enc_err = |source| SceneError::PngEncode { path: path.to_path_buf(), source };
    let mut writer = enc.write_header().map_err(enc_err)?;
    writer.write_image_data(data).map_err(enc_err)?;
    writer.finish().map_err(enc_err)
}

/// Writes the frame's RGB buffer as an 8-bit RGB PNG.
pub fn write_rgb_png(path: impl AsRef<Path>, frame: &Frame) -> Result<(), SceneError> {
    if frame.rgb.len() != frame.width as usize * frame.height as usize * 3 {
        return Err(SceneError::invalid("frame rgb buffer does not match its size"));
    }
    write_png(path.as_ref(), frame.width, frame.height, png::ColorType::Rgb, png::BitDepth::Eight, &frame.rgb)
}

/// Depth as 16-bit units: `round(depth_m * depth_scale)` clamped to `1..=65535`
/// for valid pixels, 0 where there is no hit.
pub fn depth_to_u16(frame: &Frame, depth_scale: f64) -> Vec<u16> {
    frame
        .depth_m
        .iter()
        .map(|&d| if d > 0.0 { (f64::from(d) * depth_scale).round().clamp(1.0, 65535.0) as u16 } else { 0 })
        .collect()
}

/// Writes depth as a 16-bit grey PNG with `depth_scale` units per metre (0 = no hit).
pub fn write_depth_png(path: impl AsRef<Path>, frame: &Frame, depth_scale: f64) -> Result<(), SceneError> {
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(SceneError::invalid("depth_scale must be positive"));
    }
    if frame.depth_m.len() != frame.width as usize * frame.height as usize {
        return Err(SceneError::invalid("frame depth buffer does not match its size"));
    }
    let bytes: Vec<u8> = depth_to_u16(frame, depth_scale).iter().flat_map(|v| v.to_be_bytes()).collect();
    write_png(path.as_ref(), frame.width, frame.height, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

/// Writes surface ids as an 8-bit false-colour RGB PNG (debugging aid; black = none).
pub fn write_surface_png(path: impl AsRef<Path>, frame: &Frame) -> Result<(), SceneError> {
    let rgb: Vec<u8> = frame
        .surface_id
        .iter()
        .flat_map(|&id| {
            if id == crate::scene::NO_SURFACE {
                [0, 0, 0]
            } else {
                let h = crate::procedural::hash64(u64::from(id));
                [(h & 0xFF) as u8 | 0x40, (h >> 8 & 0xFF) as u8 | 0x40, (h >> 16 & 0xFF) as u8 | 0x40]
            }
        })
        .collect();
    write_png(path.as_ref(), frame.width, frame.height, png::ColorType::Rgb, png::BitDepth::Eight, &rgb)
}

/// The `camera.txt` text for a camera and depth scale.
pub fn camera_txt(camera: &PinholeCamera, depth_scale: f64) -> String {
    let mut s = format!(
        "# pinhole intrinsics ({}x{}, synthetic sim-scene render) and OpenCV distortion k1 k2 p1 p2 k3\n",
        camera.width, camera.height
    );
    let _ = writeln!(s, "fx {}\nfy {}\ncx {}\ncy {}", camera.fx, camera.fy, camera.cx, camera.cy);
    let d = camera.distortion;
    if [d.k1, d.k2, d.p1, d.p2, d.k3].iter().any(|k| *k != 0.0) {
        let _ = writeln!(s, "dist {} {} {} {} {}", d.k1, d.k2, d.p1, d.p2, d.k3);
    }
    let _ = writeln!(s, "depth_scale {depth_scale}");
    s
}

/// One `groundtruth.txt` line: `name tx ty tz qx qy qz qw` (camera-to-world).
pub fn groundtruth_line(name: &str, world_from_camera: &Isometry3<f64>) -> String {
    let t = world_from_camera.translation.vector;
    let q = world_from_camera.rotation.coords; // (i, j, k, w)
    format!("{name} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}", t.x, t.y, t.z, q.x, q.y, q.z, q.w)
}

/// Image name (file stem) of pose `i` in a written dataset: six digits.
pub fn frame_name(i: usize) -> String {
    format!("{i:06}")
}

/// [`write_posed_dataset_with`] with default render options (exact, lit) and
/// [`DEFAULT_DEPTH_SCALE`].
pub fn write_posed_dataset(
    dir: impl AsRef<Path>,
    scene: &Scene,
    camera: &PinholeCamera,
    poses: &[Isometry3<f64>],
) -> Result<Vec<PathBuf>, SceneError> {
    write_posed_dataset_with(dir, scene, camera, poses, &RenderOptions::default(), DEFAULT_DEPTH_SCALE)
}

/// Renders one frame per `world_from_camera` pose and writes the posed-dataset
/// layout into `dir` (created if missing). Returns the RGB image paths in order.
/// When `opts.noise` is set, frame `i` uses seed `noise.seed + i`.
pub fn write_posed_dataset_with(
    dir: impl AsRef<Path>,
    scene: &Scene,
    camera: &PinholeCamera,
    poses: &[Isometry3<f64>],
    opts: &RenderOptions,
    depth_scale: f64,
) -> Result<Vec<PathBuf>, SceneError> {
    let dir = dir.as_ref();
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(SceneError::invalid("depth_scale must be positive"));
    }
    for sub in [dir.to_path_buf(), dir.join("rgb"), dir.join("depth")] {
        std::fs::create_dir_all(&sub).map_err(|e| SceneError::io(&sub, e))?;
    }
    let cam_path = dir.join("camera.txt");
    std::fs::write(&cam_path, camera_txt(camera, depth_scale)).map_err(|e| SceneError::io(&cam_path, e))?;
    let mut gt = String::from("# name tx ty tz qx qy qz qw  (camera-to-world, metres; name = image file stem)\n");
    let mut written = Vec::with_capacity(poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let name = frame_name(i);
        let mut o = *opts;
        if let Some(n) = &mut o.noise {
            n.seed = n.seed.wrapping_add(i as u64);
        }
        let frame = render_pinhole(scene, camera, pose, &o);
        let rgb = dir.join("rgb").join(format!("{name}.png"));
        write_rgb_png(&rgb, &frame)?;
        write_depth_png(dir.join("depth").join(format!("{name}.png")), &frame, depth_scale)?;
        gt.push_str(&groundtruth_line(&name, pose));
        gt.push('\n');
        written.push(rgb);
    }
    let gt_path = dir.join("groundtruth.txt");
    std::fs::write(&gt_path, gt).map_err(|e| SceneError::io(&gt_path, e))?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use sim_geometry::camera::Distortion;

    #[test]
    fn camera_txt_and_groundtruth_format() {
        let mut cam = PinholeCamera::new(520.9, 521.0, 325.1, 249.7, 640, 480);
        assert!(!camera_txt(&cam, 1000.0).contains("\ndist "));
        cam.distortion = Distortion { k1: 0.2312, k2: -0.7849, p1: -0.0033, p2: -0.0001, k3: 0.9172 };
        let txt = camera_txt(&cam, 5000.0);
        assert!(txt.contains("\nfx 520.9\n") && txt.contains("\ncy 249.7\n"));
        assert!(txt.contains("\ndist 0.2312 -0.7849 -0.0033 -0.0001 0.9172\n"));
        assert!(txt.ends_with("depth_scale 5000\n"));
        let pose = Isometry3::from_parts(Translation3::new(1.0, -2.0, 0.5), UnitQuaternion::identity());
        assert_eq!(
            groundtruth_line("000003", &pose),
            "000003 1.000000000 -2.000000000 0.500000000 0.000000000 0.000000000 0.000000000 1.000000000"
        );
        let f = Frame { rgb: vec![0; 3], depth_m: vec![70.0], surface_id: vec![0], width: 1, height: 1 };
        assert_eq!(depth_to_u16(&f, 1000.0), vec![65535]);
        assert!(write_rgb_png("/nonexistent-dir/x.png", &f).is_err());
        assert!(write_depth_png("/tmp/x.png", &f, 0.0).is_err());
    }
}
