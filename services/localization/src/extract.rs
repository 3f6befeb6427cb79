//! Feature extraction: one extractor per feature type (ORB and RootSIFT built
//! eagerly, XFeat loaded on first use), image decoding under the pixel budget
//! and the camera model of a request.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::{Point2, Unit, Vector3};
use opencv::core::Mat;
use opencv::prelude::*;
use sim_features::{ColorMode, FeatureExtractor, Features, OrbExtractor, SiftExtractor, XFeatConfig, XFeatExtractor};
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_proto::v1 as pb;

use crate::Error;

/// The feature type actually used for a request value (`UNSPECIFIED` -> ORB).
pub fn resolve_feature_type(v: i32) -> pb::FeatureType {
    match pb::FeatureType::try_from(v) {
        Ok(pb::FeatureType::Sift) => pb::FeatureType::Sift,
        Ok(pb::FeatureType::Xfeat) => pb::FeatureType::Xfeat,
        _ => pb::FeatureType::Orb,
    }
}

/// Where the XFeat model and ONNX Runtime live.
#[derive(Debug, Clone)]
pub struct ModelPaths {
    /// `<models_dir>/xfeat/xfeat.onnx`.
    pub models_dir: PathBuf,
    /// ONNX Runtime shared library (else `ORT_DYLIB_PATH` / the system path).
    pub ort_dylib: Option<PathBuf>,
}

impl ModelPaths {
    /// `models_dir` as configured; ONNX Runtime from `ORT_DYLIB_PATH`, else the
    /// project-local copy under `.local/ort` if present.
    pub fn new(models_dir: impl Into<PathBuf>) -> Self {
        let ort_dylib = std::env::var_os(sim_kit::env::ORT_DYLIB_PATH).map(PathBuf::from).or_else(|| {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../.local/ort/onnxruntime/capi/libonnxruntime.so.1.31.1");
            p.is_file().then_some(p)
        });
        Self { models_dir: models_dir.into(), ort_dylib }
    }

    fn xfeat_model(&self) -> PathBuf {
        self.models_dir.join("xfeat").join("xfeat.onnx")
    }
}

/// The extractors of the service; cheap to share behind an `Arc`.
pub struct Extractors {
    orb: OrbExtractor,
    sift: SiftExtractor,
    xfeat: Mutex<Option<Arc<XFeatExtractor>>>,
    paths: ModelPaths,
}

impl std::fmt::Debug for Extractors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Extractors").field("paths", &self.paths).finish_non_exhaustive()
    }
}

/// A borrowed or shared extractor.
#[allow(missing_debug_implementations)]
pub enum Extractor<'a> {
    Borrowed(&'a dyn FeatureExtractor),
    Shared(Arc<XFeatExtractor>),
}

impl Extractor<'_> {
    /// Detects and describes features of a grey image.
    pub fn extract(&self, grey: &Mat) -> Result<Features, Error> {
        let r = match self {
            Extractor::Borrowed(e) => e.extract(grey),
            Extractor::Shared(e) => e.extract(grey),
        };
        r.map_err(|e| Error::feature("feature extraction", e))
    }
}

impl Extractors {
    pub fn new(paths: ModelPaths) -> Self {
        Self { orb: OrbExtractor::default(), sift: SiftExtractor::default(), xfeat: Mutex::new(None), paths }
    }

    /// The extractor of `ft` (loading XFeat on first use). FAILED_PRECONDITION
    /// when the XFeat model or ONNX Runtime is missing.
    pub fn get(&self, ft: pb::FeatureType) -> Result<Extractor<'_>, Error> {
        match ft {
            pb::FeatureType::Sift => Ok(Extractor::Borrowed(&self.sift)),
            pb::FeatureType::Xfeat => self.xfeat().map(Extractor::Shared),
            _ => Ok(Extractor::Borrowed(&self.orb)),
        }
    }

    fn xfeat(&self) -> Result<Arc<XFeatExtractor>, Error> {
        let mut slot = self.xfeat.lock().map_err(|_| Error::Internal("xfeat lock poisoned".into()))?;
        if let Some(x) = slot.as_ref() {
            return Ok(x.clone());
        }
        let model = self.paths.xfeat_model();
        if !model.is_file() {
            return Err(Error::Precondition(format!(
                "feature_type XFEAT: model not found at {} (set SIM_MODELS_DIR to the directory holding xfeat/xfeat.onnx)",
                model.display()
            )));
        }
        if let Some(p) = &self.paths.ort_dylib {
            if !p.is_file() {
                return Err(Error::Precondition(format!(
                    "feature_type XFEAT: ONNX Runtime library not found at {} (set ORT_DYLIB_PATH)",
                    p.display()
                )));
            }
        }
        let cfg = XFeatConfig { dylib_path: self.paths.ort_dylib.clone(), ..Default::default() };
        let x = XFeatExtractor::new(&model, cfg).map_err(|e| {
            Error::Precondition(format!(
                "feature_type XFEAT: cannot load the model with ONNX Runtime (set ORT_DYLIB_PATH): {e}"
            ))
        })?;
        let x = Arc::new(x);
        *slot = Some(x.clone());
        Ok(x)
    }
}

/// Decodes an encoded image to 8-bit grey under the pixel budget
/// (RESOURCE_EXHAUSTED above it, INVALID_ARGUMENT when corrupt).
pub fn decode_grey(field: &str, img: &pb::EncodedImage, max_pixels: u64) -> Result<Mat, Error> {
    sim_features::decode(&img.data, ColorMode::Grey, max_pixels).map_err(|e| Error::decode(field, e))
}

/// `(width, height)` of a decoded image.
pub fn mat_size(m: &Mat) -> (u32, u32) {
    (m.cols().max(0) as u32, m.rows().max(0) as u32)
}

/// INVALID_ARGUMENT unless the image has the camera's size.
pub fn check_size(field: &str, img: &Mat, k: &pb::PinholeIntrinsics) -> Result<(), Error> {
    let (w, h) = mat_size(img);
    if (w, h) != (k.width, k.height) {
        return Err(Error::invalid(format!(
            "{field}: image size {w}x{h} does not match camera {}x{}",
            k.width, k.height
        )));
    }
    Ok(())
}

/// Decodes `img`, checks it against `k` and extracts features.
pub fn image_features(
    field: &str,
    img: &pb::EncodedImage,
    k: &pb::PinholeIntrinsics,
    ex: &Extractor<'_>,
    max_pixels: u64,
) -> Result<Features, Error> {
    let grey = decode_grey(field, img, max_pixels)?;
    check_size(field, &grey, k)?;
    ex.extract(&grey)
}

/// The geometric camera of validated intrinsics.
pub fn camera(k: &pb::PinholeIntrinsics) -> PinholeCamera {
    let mut c = PinholeCamera::new(k.fx, k.fy, k.cx, k.cy, k.width, k.height);
    if let Some(d) = &k.distortion {
        c.distortion = Distortion { k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2, k3: d.k3 };
    }
    c
}

/// Undistorted unit bearing of a (distorted) keypoint pixel.
pub fn bearing(cam: &PinholeCamera, x: f32, y: f32) -> Unit<Vector3<f64>> {
    cam.unproject(&Point2::new(f64::from(x), f64::from(y)))
}
