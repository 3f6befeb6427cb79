//! Two-stage prompt model backend (SAM style: Kirillov et al., "Segment Anything", 2023).

use ort::value::Tensor;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use super::manifest::{Manifest, ModelKind};
use crate::Segmenter;
use crate::error::SegmentError;
use crate::types::{SegmentInput, SegmentOutput};
use crate::validate::{DEFAULT_PIXEL_BUDGET, validate};

/// Cached encoder output: shape and values.
type Embedding = Arc<(Vec<usize>, Vec<f32>)>;

/// Image encoder once per image (cached by content hash) + per-round point decoder.
#[derive(Debug)]
pub struct PromptSegmenter {
    manifest: Manifest,
    encoder: Mutex<ort::session::Session>,
    decoder: Mutex<ort::session::Session>,
    cache: Mutex<HashMap<u64, Embedding>>,
    encoder_runs: AtomicUsize,
}

impl PromptSegmenter {
    /// Load from a manifest of kind `prompt`.
    pub fn load(manifest_path: &std::path::Path) -> Result<Self, SegmentError> {
        let manifest = Manifest::load(manifest_path)?;
        if manifest.kind != ModelKind::Prompt {
            return Err(SegmentError::Model("manifest kind is not prompt".into()));
        }
        let encoder = super::session(&manifest.path(&manifest.encoder, "encoder")?)?;
        let decoder = super::session(&manifest.path(&manifest.decoder, "decoder")?)?;
        Ok(Self {
            manifest,
            encoder: Mutex::new(encoder),
            decoder: Mutex::new(decoder),
            cache: Mutex::new(HashMap::new()),
            encoder_runs: AtomicUsize::new(0),
        })
    }

    /// How many times the encoder actually ran (cache misses).
    pub fn encoder_runs(&self) -> usize {
        self.encoder_runs.load(Ordering::Relaxed)
    }

    fn embed(&self, input: &SegmentInput<'_>) -> Result<Embedding, SegmentError> {
        let key = input.image.content_hash();
        if let Some(e) = self.cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(e);
        }
        let m = &self.manifest;
        let [h, w] = m.input_size;
        let img = super::image_tensor(input.image, h, w, m.mean, m.std)?;
        let feeds = vec![(
            m.input("image")?.to_string(),
            Tensor::from_array(([1usize, 3, h as usize, w as usize], img.into_boxed_slice()))?,
        )];
        let name = m.output("embeddings")?.to_string();
        let mut enc = self.encoder.lock().map_err(|_| SegmentError::Ort("encoder lock poisoned".into()))?;
        let out = enc.run(feeds)?;
        let v = out.get(&name).ok_or_else(|| SegmentError::Model(format!("no output {name}")))?;
        let (shape, data) = v.try_extract_tensor::<f32>()?;
        let e: Embedding = Arc::new((shape.iter().map(|&d| d.max(0) as usize).collect(), data.to_vec()));
        self.encoder_runs.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut c) = self.cache.lock() {
            if c.len() >= 8 {
                c.clear();
            }
            c.insert(key, e.clone());
        }
        Ok(e)
    }
}

impl Segmenter for PromptSegmenter {
    fn name(&self) -> &str {
        "onnx-prompt"
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        validate(input, DEFAULT_PIXEL_BUDGET)?;
        let m = &self.manifest;
        let [h, w] = m.input_size;
        let emb = self.embed(input)?;
        let n = input.seeds.len();
        let mut coords = Vec::with_capacity(2 * n);
        let mut labels = Vec::with_capacity(n);
        for s in input.seeds {
            let (x, y) = super::seed_to_model(s, input.image, h, w);
            coords.extend([x, y]);
            labels.push(if s.is_positive() { 1.0f32 } else { 0.0 });
        }
        let feeds = vec![
            (
                m.input("embeddings")?.to_string(),
                Tensor::from_array((emb.0.clone(), emb.1.clone().into_boxed_slice()))?,
            ),
            (m.input("point_coords")?.to_string(), Tensor::from_array(([1usize, n, 2], coords.into_boxed_slice()))?),
            (m.input("point_labels")?.to_string(), Tensor::from_array(([1usize, n], labels.into_boxed_slice()))?),
        ];
        let name = m.output("masks")?.to_string();
        let mut dec = self.decoder.lock().map_err(|_| SegmentError::Ort("decoder lock poisoned".into()))?;
        let out = dec.run(feeds)?;
        let v = out.get(&name).ok_or_else(|| SegmentError::Model(format!("no output {name}")))?;
        let (shape, data) = v.try_extract_tensor::<f32>()?;
        let dims: Vec<i64> = shape.iter().copied().collect();
        let (lh, lw) = match dims.as_slice() {
            [.., a, b] => (*a as u32, *b as u32),
            _ => return Err(SegmentError::Model(format!("mask shape {dims:?}"))),
        };
        let plane = (lh * lw) as usize;
        if data.len() < plane {
            return Err(SegmentError::Model("mask logits too small".into()));
        }
        super::logits_to_mask(&data[..plane], lh, lw, input.image, m.threshold)
    }
}
