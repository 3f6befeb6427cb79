//! JSON model manifests.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::SegmentError;

/// Model family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// One network: image + click maps (+ previous mask) -> logits (f-BRS / RITM style).
    ClickMap,
    /// Encoder once per image + light point-prompt decoder per round (SAM style).
    Prompt,
}

/// How clicks are rasterised for click-map models.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClickEncoding {
    /// 1 inside a disk of `radius` model pixels around each click, else 0 (RITM).
    #[default]
    Disk,
    /// min(distance to the nearest click, 255) / 255 (Xu et al. 2016 distance maps).
    Distance,
}

/// A model description. Tensor names are looked up in `inputs` / `outputs` by role:
/// click-map roles `image`, `clicks` (1x2xHxW: positive, negative), optional `prev_mask`
/// (1x1xHxW), output `logits`; prompt roles `image` (encoder), `embeddings` (encoder output
/// and decoder input), `point_coords` (1xNx2, x,y in model pixels), `point_labels` (1xN,
/// 1 positive / 0 negative), output `masks` (logits).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    /// Family.
    pub kind: ModelKind,
    /// Click-map model file (relative to the manifest).
    #[serde(default)]
    pub model: Option<PathBuf>,
    /// Prompt encoder file.
    #[serde(default)]
    pub encoder: Option<PathBuf>,
    /// Prompt decoder file.
    #[serde(default)]
    pub decoder: Option<PathBuf>,
    /// Model input size [height, width].
    pub input_size: [u32; 2],
    /// RGB mean in 0..1 units.
    pub mean: [f32; 3],
    /// RGB std in 0..1 units.
    pub std: [f32; 3],
    /// Role -> input tensor name.
    pub inputs: BTreeMap<String, String>,
    /// Role -> output tensor name.
    pub outputs: BTreeMap<String, String>,
    /// Click rasterisation.
    #[serde(default)]
    pub click_encoding: ClickEncoding,
    /// Click disk radius in model pixels.
    #[serde(default = "default_radius")]
    pub radius: f32,
    /// Logit threshold.
    #[serde(default)]
    pub threshold: f32,
    /// Directory of the manifest (set on load).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

fn default_radius() -> f32 {
    5.0
}

impl Manifest {
    /// Read and check a manifest file.
    pub fn load(path: &Path) -> Result<Self, SegmentError> {
        let mut m: Manifest = serde_json::from_str(&std::fs::read_to_string(path)?)?;
        m.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        if m.input_size[0] == 0 || m.input_size[1] == 0 {
            return Err(SegmentError::Model("input_size must be positive".into()));
        }
        Ok(m)
    }
    /// Tensor name of an input role.
    pub fn input(&self, role: &str) -> Result<&str, SegmentError> {
        self.inputs
            .get(role)
            .map(String::as_str)
            .ok_or_else(|| SegmentError::Model(format!("manifest lacks input role '{role}'")))
    }
    /// Tensor name of an output role.
    pub fn output(&self, role: &str) -> Result<&str, SegmentError> {
        self.outputs
            .get(role)
            .map(String::as_str)
            .ok_or_else(|| SegmentError::Model(format!("manifest lacks output role '{role}'")))
    }
    /// Resolve a model path relative to the manifest.
    pub fn path(&self, p: &Option<PathBuf>, what: &str) -> Result<PathBuf, SegmentError> {
        let p = p.as_ref().ok_or_else(|| SegmentError::Model(format!("manifest lacks '{what}'")))?;
        Ok(if p.is_absolute() { p.clone() } else { self.base_dir.join(p) })
    }
}
