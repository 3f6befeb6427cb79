// Shared TUM fr2_desk loader for tests and the `tum_eval` example (included, not a module tree).

use nalgebra::Isometry3;
use opencv::core::Mat;
use std::path::PathBuf;

/// Data root: `SIM_DATA_DIR`, else `<workspace>/../shared/data`.
pub fn data_dir() -> PathBuf {
    sim_data::root()
}

/// `true` when missing data must fail (CI).
pub fn require_data() -> bool {
    sim_data::ci()
}

/// The XFeat model, if present.
pub fn xfeat_model() -> Option<PathBuf> {
    let p = data_dir().join("../models/xfeat/xfeat.onnx");
    p.is_file().then_some(p)
}

/// ONNX Runtime library: `ORT_DYLIB_PATH`, else the project-local copy.
pub fn ort_dylib() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        return Some(PathBuf::from(p));
    }
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../.local/ort/onnxruntime/capi/libonnxruntime.so.1.31.1"
    ));
    p.is_file().then_some(p)
}

/// Pinhole intrinsics with OpenCV radial-tangential distortion.
#[derive(Debug, Clone, Copy)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// k1 k2 p1 p2 k3
    pub dist: [f64; 5],
}

impl Intrinsics {
    /// Pixel to undistorted normalised coordinates (OpenCV's fixed-point iteration).
    pub fn undistort(&self, u: f64, v: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x0, y0) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (x0, y0);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let icd = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2);
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (x0 - dx) * icd;
            y = (y0 - dy) * icd;
        }
        (x, y)
    }
}

/// The 20 frames, sorted by name, with camera-to-world poses.
pub struct Dataset {
    pub cam: Intrinsics,
    pub names: Vec<String>,
    pub grey: Vec<Mat>,
    pub poses: Vec<Isometry3<f64>>,
    pub width: u32,
    pub height: u32,
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.grey.len()
    }

    /// `Ok(None)` when the data directory is missing.
    pub fn load() -> Result<Option<Dataset>, Box<dyn std::error::Error>> {
        let dir = data_dir().join("tum_fr2_desk");
        if !dir.join("groundtruth.txt").is_file() {
            return Ok(None);
        }
        let seq = sim_data::tum::load(&dir)?;
        let c = seq.camera;
        let d = c.distortion;
        let cam = Intrinsics { fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, dist: [d.k1, d.k2, d.p1, d.p2, d.k3] };
        let rows: Vec<(String, Isometry3<f64>)> = seq.frames.into_iter().map(|f| (f.name, f.pose)).collect();
        let mut ds = Dataset { cam, names: vec![], grey: vec![], poses: vec![], width: 0, height: 0 };
        for (name, pose) in rows {
            let bytes = std::fs::read(dir.join("rgb").join(format!("{name}.png")))?;
            let img = sim_features::decode(&bytes, sim_features::ColorMode::Grey, sim_features::DEFAULT_MAX_PIXELS)?;
            use opencv::prelude::MatTraitConst;
            ds.width = img.cols() as u32;
            ds.height = img.rows() as u32;
            ds.names.push(name);
            ds.grey.push(img);
            ds.poses.push(pose);
        }
        Ok(Some(ds))
    }
}
