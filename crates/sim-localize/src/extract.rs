//! Feature extraction: one extractor per feature type (ORB and RootSIFT built
//! eagerly, XFeat loaded on first use).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use nalgebra::{Point2, Unit, Vector3};
use opencv::core::Mat;
use sim_features::{
    FeatureExtractor, FeatureKind, Features, LighterGlue, OrbExtractor, SiftExtractor, XFeatConfig, XFeatExtractor,
};
use sim_geometry::camera::PinholeCamera;

use crate::Error;

/// The local feature an anchor or a query is described with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum FeatureType {
    /// ORB (binary), the default.
    #[default]
    Orb,
    /// RootSIFT.
    Sift,
    /// XFeat (learned, ONNX Runtime).
    XFeat,
}

impl FeatureType {
    /// The descriptor kind of this feature type.
    pub fn kind(self) -> FeatureKind {
        match self {
            FeatureType::Orb => FeatureKind::Orb,
            FeatureType::Sift => FeatureKind::RootSift,
            FeatureType::XFeat => FeatureKind::XFeat,
        }
    }
}

/// Where the XFeat model and ONNX Runtime live.
#[derive(Debug, Clone)]
pub struct ModelPaths {
    /// `<models_dir>/xfeat/xfeat.onnx`.
    pub models_dir: PathBuf,
    /// ONNX Runtime shared library (`None`: the loader's default search).
    pub ort_dylib: Option<PathBuf>,
}

impl ModelPaths {
    fn xfeat_model(&self) -> PathBuf {
        self.models_dir.join("xfeat").join("xfeat.onnx")
    }

    fn glue_model(&self) -> PathBuf {
        self.models_dir.join("xfeat_lighterglue").join("xfeat_lighterglue.onnx")
    }
}

/// The extractors of a process; cheap to share behind an `Arc`.
pub struct Extractors {
    orb: OrbExtractor,
    sift: SiftExtractor,
    xfeat: Mutex<Option<Arc<XFeatExtractor>>>,
    glue: Mutex<Option<Arc<LighterGlue>>>,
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
        Self {
            orb: OrbExtractor::default(),
            sift: SiftExtractor::default(),
            xfeat: Mutex::new(None),
            glue: Mutex::new(None),
            paths,
        }
    }

    /// The extractor of `ft` (loading XFeat on first use):
    /// [`Error::ModelMissing`] / [`Error::RuntimeMissing`] / [`Error::ModelLoad`]
    /// when XFeat cannot be used.
    pub fn get(&self, ft: FeatureType) -> Result<Extractor<'_>, Error> {
        match ft {
            FeatureType::Orb => Ok(Extractor::Borrowed(&self.orb)),
            FeatureType::Sift => Ok(Extractor::Borrowed(&self.sift)),
            FeatureType::XFeat => self.xfeat().map(Extractor::Shared),
        }
    }

    /// The LighterGlue matcher for XFeat (loaded on first use), or why it cannot be used.
    pub fn glue(&self) -> Result<Arc<LighterGlue>, Error> {
        let mut slot = self.glue.lock().map_err(|_| Error::Internal("glue lock poisoned".into()))?;
        if let Some(g) = slot.as_ref() {
            return Ok(g.clone());
        }
        let model = self.paths.glue_model();
        if !model.is_file() {
            return Err(Error::ModelMissing(model));
        }
        if let Some(p) = &self.paths.ort_dylib
            && !p.is_file()
        {
            return Err(Error::RuntimeMissing(p.clone()));
        }
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let g = LighterGlue::new(&model, self.paths.ort_dylib.as_deref(), threads)
            .map_err(|e| Error::ModelLoad(e.to_string()))?;
        let g = Arc::new(g);
        *slot = Some(g.clone());
        Ok(g)
    }

    fn xfeat(&self) -> Result<Arc<XFeatExtractor>, Error> {
        let mut slot = self.xfeat.lock().map_err(|_| Error::Internal("xfeat lock poisoned".into()))?;
        if let Some(x) = slot.as_ref() {
            return Ok(x.clone());
        }
        let model = self.paths.xfeat_model();
        if !model.is_file() {
            return Err(Error::ModelMissing(model));
        }
        if let Some(p) = &self.paths.ort_dylib
            && !p.is_file()
        {
            return Err(Error::RuntimeMissing(p.clone()));
        }
        let cfg = XFeatConfig { dylib_path: self.paths.ort_dylib.clone(), ..Default::default() };
        let x = Arc::new(XFeatExtractor::new(&model, cfg).map_err(|e| Error::ModelLoad(e.to_string()))?);
        *slot = Some(x.clone());
        Ok(x)
    }
}

/// Undistorted unit bearing of a (distorted) keypoint pixel.
pub(crate) fn bearing(cam: &PinholeCamera, x: f32, y: f32) -> Unit<Vector3<f64>> {
    cam.unproject(&Point2::new(f64::from(x), f64::from(y)))
}
