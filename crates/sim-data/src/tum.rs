//! A posed image sequence in the TUM RGB-D layout (`../shared/README.md`):
//! `camera.txt` (`fx`, `fy`, `cx`, `cy`, optional `dist k1 k2 p1 p2 k3`, one
//! key per line, `#` comments), `groundtruth.txt` (TUM trajectory format:
//! `name tx ty tz qx qy qz qw` per line, the pose camera -> world),
//! `rgb/<name>.png` and optionally `depth/<name>.png`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use sim_geometry::camera::Distortion;

use crate::DataError;

/// The sequence's camera: pinhole intrinsics with OpenCV radial-tangential
/// distortion and the image size (read from the first frame's PNG header).
pub use sim_geometry::camera::PinholeCamera as Camera;

/// One frame: its ground-truth pose `T_c^w` and its images.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The frame name (TUM timestamp), as in `groundtruth.txt`.
    pub name: String,
    /// Camera -> world.
    pub pose: Isometry3<f64>,
    pub rgb: PathBuf,
    /// `depth/<name>.png` when that file exists.
    pub depth: Option<PathBuf>,
}

/// A sequence, frames sorted by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub dir: PathBuf,
    pub camera: Camera,
    pub frames: Vec<Frame>,
}

fn read(path: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// Reads the sequence in `dir` (images are listed, not decoded).
pub fn load(dir: &Path) -> Result<Sequence, DataError> {
    let cam_path = dir.join("camera.txt");
    let mut kv: HashMap<&str, Vec<f64>> = HashMap::new();
    let text = read(&cam_path)?;
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() >= 2 && !t[0].starts_with('#') {
            kv.insert(t[0], t[1..].iter().filter_map(|s| s.parse().ok()).collect());
        }
    }
    let get = |k: &str| {
        kv.get(k).and_then(|v| v.first().copied()).ok_or_else(|| DataError::format(&cam_path, format!("no {k}")))
    };
    let mut dist = [0.0; 5];
    if let Some(d) = kv.get("dist") {
        dist.iter_mut().zip(d).for_each(|(o, v)| *o = *v);
    }
    let gt_path = dir.join("groundtruth.txt");
    let mut frames = Vec::new();
    for (i, line) in read(&gt_path)?.lines().enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() != 8 || t[0].starts_with('#') {
            continue;
        }
        let v: Vec<f64> = t[1..]
            .iter()
            .map(|s| s.parse())
            .collect::<Result<_, _>>()
            .map_err(|e| DataError::format(&gt_path, format!("line {}: {e}", i + 1)))?;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
        let depth = dir.join("depth").join(format!("{}.png", t[0]));
        frames.push(Frame {
            name: t[0].to_string(),
            pose: Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), q),
            rgb: dir.join("rgb").join(format!("{}.png", t[0])),
            depth: depth.is_file().then_some(depth),
        });
    }
    frames.sort_by(|a, b| a.name.cmp(&b.name));
    let first = frames.first().ok_or_else(|| DataError::format(&gt_path, "no frames"))?;
    let (width, height) = png_size(&first.rgb)?;
    let [k1, k2, p1, p2, k3] = dist;
    let mut camera = Camera::new(get("fx")?, get("fy")?, get("cx")?, get("cy")?, width, height);
    camera.distortion = Distortion { k1, k2, p1, p2, k3 };
    Ok(Sequence { dir: dir.to_path_buf(), camera, frames })
}

/// Width and height from a PNG's IHDR chunk (the first 24 bytes).
fn png_size(path: &Path) -> Result<(u32, u32), DataError> {
    use std::io::Read as _;
    let mut head = [0u8; 24];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).map_err(|e| DataError::io(path, e))?;
    if &head[..8] != b"\x89PNG\r\n\x1a\n" || &head[12..16] != b"IHDR" {
        return Err(DataError::format(path, "not a PNG"));
    }
    let be = |i: usize| u32::from_be_bytes([head[i], head[i + 1], head[i + 2], head[i + 3]]);
    Ok((be(16), be(20)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn reads_the_layout() {
        let dir = std::env::temp_dir().join(format!("sim-data-tum-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("rgb")).expect("mkdir");
        std::fs::write(
            dir.join("camera.txt"),
            "# pinhole\nfx 520.9\nfy 521.0\ncx 325.1\ncy 249.7\ndist 0.23 -0.78 -0.0033 -0.0001 0.92\n",
        )
        .expect("camera");
        std::fs::write(
            dir.join("groundtruth.txt"),
            "# t tx ty tz qx qy qz qw\n2.0 1 2 3 0 0 0 1\n1.0 0.5 0 0 0 0 0.7071067811865476 0.7071067811865476\n",
        )
        .expect("gt");
        let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        png.extend_from_slice(&640u32.to_be_bytes());
        png.extend_from_slice(&480u32.to_be_bytes());
        for name in ["1.0", "2.0"] {
            std::fs::write(dir.join("rgb").join(format!("{name}.png")), &png).expect("png");
        }
        let s = load(&dir).expect("loads");
        assert_eq!((s.camera.width, s.camera.height), (640, 480));
        assert_relative_eq!(s.camera.distortion.k3, 0.92);
        assert_eq!(s.frames.iter().map(|f| f.name.as_str()).collect::<Vec<_>>(), ["1.0", "2.0"]);
        assert_relative_eq!(s.frames[0].pose.rotation.angle(), std::f64::consts::FRAC_PI_2, epsilon = 1e-12);
        assert_relative_eq!(s.frames[1].pose.translation.vector.z, 3.0);
        assert!(s.frames[0].depth.is_none());
        std::fs::write(dir.join("camera.txt"), "fx 1\n").expect("camera");
        assert!(matches!(load(&dir), Err(DataError::Format { .. })));
        std::fs::remove_dir_all(&dir).ok();
    }
}
