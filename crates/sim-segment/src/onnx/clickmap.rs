//! Click-map model backend (f-BRS / RITM input convention).

use ort::value::Tensor;
use std::sync::Mutex;

use super::manifest::{ClickEncoding, Manifest, ModelKind};
use crate::Segmenter;
use crate::error::SegmentError;
use crate::types::{SegmentInput, SegmentOutput};
use crate::validate::{DEFAULT_PIXEL_BUDGET, validate};

/// Runs an image + click maps (+ previous mask) -> logits network.
#[derive(Debug)]
pub struct ClickMapSegmenter {
    manifest: Manifest,
    session: Mutex<ort::session::Session>,
}

impl ClickMapSegmenter {
    /// Load from a manifest of kind `click_map`.
    pub fn load(manifest_path: &std::path::Path) -> Result<Self, SegmentError> {
        let manifest = Manifest::load(manifest_path)?;
        if manifest.kind != ModelKind::ClickMap {
            return Err(SegmentError::Model("manifest kind is not click_map".into()));
        }
        let session = super::session(&manifest.path(&manifest.model, "model")?)?;
        Ok(Self { manifest, session: Mutex::new(session) })
    }

    /// Rasterise clicks into a 2xHxW (positive, negative) map at model resolution.
    pub fn click_maps(&self, input: &SegmentInput<'_>) -> Vec<f32> {
        let [h, w] = self.manifest.input_size;
        let n = (h * w) as usize;
        let mut out = vec![0f32; 2 * n];
        let r = self.manifest.radius;
        let mut dist = [vec![f32::INFINITY; n], vec![f32::INFINITY; n]];
        for s in input.seeds {
            let (sx, sy) = super::seed_to_model(s, input.image, h, w);
            let c = usize::from(!s.is_positive());
            for y in 0..h as usize {
                for x in 0..w as usize {
                    let d = ((x as f32 - sx).powi(2) + (y as f32 - sy).powi(2)).sqrt();
                    let v = &mut dist[c][y * w as usize + x];
                    *v = v.min(d);
                }
            }
        }
        for c in 0..2 {
            for i in 0..n {
                let d = dist[c][i];
                out[c * n + i] = match self.manifest.click_encoding {
                    ClickEncoding::Disk => f32::from(u8::from(d <= r)),
                    ClickEncoding::Distance => d.min(255.0) / 255.0,
                };
            }
        }
        out
    }
}

impl Segmenter for ClickMapSegmenter {
    fn name(&self) -> &str {
        "onnx-clickmap"
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        validate(input, DEFAULT_PIXEL_BUDGET)?;
        let m = &self.manifest;
        let [h, w] = m.input_size;
        let (hu, wu) = (h as usize, w as usize);
        let img = super::image_tensor(input.image, h, w, m.mean, m.std)?;
        let clicks = self.click_maps(input);
        let mut feeds: Vec<(String, ort::session::SessionInputValue<'_>)> = vec![
            (m.input("image")?.to_string(), Tensor::from_array(([1usize, 3, hu, wu], img.into_boxed_slice()))?.into()),
            (
                m.input("clicks")?.to_string(),
                Tensor::from_array(([1usize, 2, hu, wu], clicks.into_boxed_slice()))?.into(),
            ),
        ];
        if let Some(name) = m.inputs.get("prev_mask") {
            let pm = match input.prev_mask {
                Some(pm) => crate::cvutil::resize_gray(
                    pm.width(),
                    pm.height(),
                    &pm.to_u8_255(),
                    w,
                    h,
                    opencv::imgproc::INTER_LINEAR,
                )?
                .into_iter()
                .map(|v| v as f32 / 255.0)
                .collect(),
                None => vec![0f32; hu * wu],
            };
            feeds.push((name.clone(), Tensor::from_array(([1usize, 1, hu, wu], pm.into_boxed_slice()))?.into()));
        }
        let out_name = m.output("logits")?.to_string();
        let mut sess = self.session.lock().map_err(|_| SegmentError::Ort("session lock poisoned".into()))?;
        let outputs = sess.run(feeds)?;
        let v = outputs.get(&out_name).ok_or_else(|| SegmentError::Model(format!("no output {out_name}")))?;
        let (shape, data) = v.try_extract_tensor::<f32>()?;
        let dims: Vec<i64> = shape.iter().copied().collect();
        let (lh, lw) = match dims.as_slice() {
            [.., a, b] => (*a as u32, *b as u32),
            _ => return Err(SegmentError::Model(format!("logits shape {dims:?}"))),
        };
        let plane = (lh * lw) as usize;
        if data.len() < plane {
            return Err(SegmentError::Model("logits too small".into()));
        }
        super::logits_to_mask(&data[..plane], lh, lw, input.image, m.threshold)
    }
}
