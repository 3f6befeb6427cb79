//! LighterGlue, a learned matcher for XFeat features (Potje et al., CVPR 2024;
//! LightGlue architecture, Lindenberger et al., ICCV 2023) on ONNX Runtime.
//!
//! The model (`xfeat_lighterglue.onnx`) takes both images' keypoints in
//! pixels (`kpts0 [1,M,2]`, `kpts1 [1,N,2]`), their 64-d XFeat descriptors
//! (`desc0`, `desc1`) and the image sizes (`size0`, `size1`, `[1,2]` width,
//! height) and returns `matches0 [1,M]` (`-1` = none) with `mscores0`; the
//! mutual check and a 0.1 score threshold are inside the model. It sees the
//! keypoint layout, not only descriptor distances, so it keeps matches a
//! nearest-neighbour test drops under wide baselines and lighting change.

use std::path::Path;
use std::sync::Mutex;

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::Tensor;

use crate::error::FeatureError;
use crate::matching::Match;
use crate::types::{Descriptors, Keypoint};
use crate::xfeat::ort_environment;

/// One side of a LighterGlue match: keypoints, XFeat descriptors, image size.
#[derive(Debug, Clone, Copy)]
pub struct GlueInput<'a> {
    pub keypoints: &'a [Keypoint],
    pub descriptors: &'a Descriptors,
    /// `(width, height)`, pixels.
    pub size: (u32, u32),
}

/// The LighterGlue session (one per process; `Session::run` needs `&mut`).
#[derive(Debug)]
pub struct LighterGlue {
    session: Mutex<Session>,
}

/// Most keypoints per side given to the model (the attention cost is quadratic).
pub const MAX_KEYPOINTS: usize = 2048;

impl LighterGlue {
    /// Loads the model at `model` (ONNX Runtime from `dylib`, else the default search).
    pub fn new(model: &Path, dylib: Option<&Path>, threads: usize) -> Result<Self, FeatureError> {
        let env = ort_environment(dylib)?;
        let session = Session::builder(env)?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| FeatureError::Ort(e.to_string()))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| FeatureError::Ort(e.to_string()))?
            .commit_from_file(model)?;
        Ok(Self { session: Mutex::new(session) })
    }

    /// Matches `query` (rows of [`Match::query`]) against `train`; the
    /// distance of a match is `1 − score`. At most [`MAX_KEYPOINTS`] per side
    /// (the first ones: XFeat orders them by score).
    pub fn match_features(&self, query: &GlueInput<'_>, train: &GlueInput<'_>) -> Result<Vec<Match>, FeatureError> {
        let (q, dq) = float_rows(query.descriptors)?;
        let (t, dt) = float_rows(train.descriptors)?;
        if dq != 64 || dt != 64 {
            return Err(FeatureError::InvalidArgument(format!(
                "LighterGlue needs 64-d XFeat descriptors, got {dq}, {dt}"
            )));
        }
        let m = query.keypoints.len().min(MAX_KEYPOINTS).min(q.len() / 64);
        let n = train.keypoints.len().min(MAX_KEYPOINTS).min(t.len() / 64);
        if m == 0 || n == 0 {
            return Ok(Vec::new());
        }
        let kp = |k: &[Keypoint], c: usize| k[..c].iter().flat_map(|p| [p.x, p.y]).collect::<Vec<f32>>();
        let size = |s: (u32, u32)| vec![s.0 as f32, s.1 as f32];
        let inputs = ort::inputs![
            "kpts0" => Tensor::from_array(([1usize, m, 2], kp(query.keypoints, m)))?,
            "kpts1" => Tensor::from_array(([1usize, n, 2], kp(train.keypoints, n)))?,
            "desc0" => Tensor::from_array(([1usize, m, 64], q[..m * 64].to_vec()))?,
            "desc1" => Tensor::from_array(([1usize, n, 64], t[..n * 64].to_vec()))?,
            "size0" => Tensor::from_array(([1usize, 2], size(query.size)))?,
            "size1" => Tensor::from_array(([1usize, 2], size(train.size)))?,
        ];
        let mut session = self.session.lock().map_err(|_| FeatureError::Ort("session mutex poisoned".into()))?;
        let out = session.run(inputs)?;
        let (_, matches) = out["matches0"].try_extract_tensor::<i64>()?;
        let (_, scores) = out["mscores0"].try_extract_tensor::<f32>()?;
        Ok(matches
            .iter()
            .zip(scores.iter())
            .enumerate()
            .take(m)
            .filter(|(_, (j, _))| **j >= 0 && (**j as usize) < n)
            .map(|(i, (j, s))| Match { query: i as u32, train: *j as u32, distance: 1.0 - *s })
            .collect())
    }
}

fn float_rows(d: &Descriptors) -> Result<(&[f32], usize), FeatureError> {
    match d {
        Descriptors::Float(v, dim) => Ok((v.as_slice(), *dim)),
        Descriptors::Binary(_) => {
            Err(FeatureError::InvalidArgument("LighterGlue needs float (XFeat) descriptors".into()))
        }
    }
}
