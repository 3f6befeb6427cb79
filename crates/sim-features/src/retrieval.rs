//! Global descriptors and cosine-similarity ranking of anchors (the image
//! retrieval step before SSL/MSL matching, thesis Ch. 4-5).
//!
//! * [`GlobalEncoder::Vlad`] — VLAD over a site [`Vocabulary`] (Jegou 2010).
//! * [`GlobalEncoder::Hashed`] — fallback when no vocabulary exists yet: a
//!   bag of words whose "words" are locality-sensitive hashes (Charikar 2002:
//!   sign of fixed random projections for float descriptors; fixed random bit
//!   subsets for binary ones, Indyk & Motwani 1998), several independent
//!   tables, square-rooted counts (burstiness) and L2 normalisation.

use crate::error::FeatureError;
use crate::types::{Descriptors, FeatureKind};
use crate::vlad::{SplitMix, Vocabulary, as_float, normalize};

/// Which encoder produced a [`GlobalDescriptor`]; only equal tags are comparable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GlobalKind {
    /// VLAD under the vocabulary with this [`Vocabulary::id`].
    Vlad {
        /// Vocabulary id.
        vocabulary: u64,
    },
    /// Hashed bag of words with these parameters.
    Hashed {
        /// Feature kind hashed.
        kind: FeatureKind,
        /// Hash seed.
        seed: u64,
    },
}

/// An L2-normalised global image descriptor.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalDescriptor {
    /// Producer tag.
    pub kind: GlobalKind,
    /// The vector (unit norm, or zero for an image without features).
    pub data: Vec<f32>,
}

/// Hashed bag-of-words parameters (vocabulary-free).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HashedBow {
    /// Feature kind to encode.
    pub kind: FeatureKind,
    /// Independent hash tables.
    pub tables: usize,
    /// Bits per table (`2^bits` bins each, at most 16).
    pub bits: u32,
    /// Seed of the fixed projections.
    pub seed: u64,
}

impl HashedBow {
    /// 8 tables of 8 bits (2048-d), seed 0.
    pub fn new(kind: FeatureKind) -> Self {
        Self { kind, tables: 8, bits: 8, seed: 0 }
    }

    /// Encodes a descriptor set.
    pub fn encode(&self, desc: &Descriptors) -> Result<GlobalDescriptor, FeatureError> {
        desc.validate()?;
        if !(1..=16).contains(&self.bits) || self.tables == 0 {
            return Err(FeatureError::InvalidArgument("bits in 1..=16, tables >= 1".into()));
        }
        let bins = 1usize << self.bits;
        let mut hist = vec![0f32; bins * self.tables];
        let mut rng = SplitMix(self.seed ^ 0x5151_u64);
        let nproj = self.tables * self.bits as usize;
        match desc {
            Descriptors::Binary(v) => {
                let pos: Vec<usize> = (0..nproj).map(|_| rng.below(256)).collect();
                for d in v {
                    for (t, p) in pos.chunks_exact(self.bits as usize).enumerate() {
                        let h = p.iter().fold(0usize, |h, &b| (h << 1) | usize::from((d[b / 8] >> (b % 8)) & 1));
                        hist[t * bins + h] += 1.0;
                    }
                }
            }
            Descriptors::Float(..) => {
                let (v, dim) = as_float(desc);
                // Gaussian-ish projections (sum of 4 uniforms), centred for non-negative SIFT.
                let w: Vec<f32> =
                    (0..nproj * dim).map(|_| ((0..4).map(|_| rng.next_f64()).sum::<f64>() - 2.0) as f32).collect();
                let shift = if matches!(self.kind, FeatureKind::Sift | FeatureKind::RootSift) {
                    1.0 / (dim as f32).sqrt()
                } else {
                    0.0
                };
                for x in v.chunks_exact(dim) {
                    for t in 0..self.tables {
                        let mut h = 0usize;
                        for b in 0..self.bits as usize {
                            let wr = &w[(t * self.bits as usize + b) * dim..][..dim];
                            let s: f32 = wr.iter().zip(x).map(|(a, c)| a * (c - shift)).sum();
                            h = (h << 1) | usize::from(s > 0.0);
                        }
                        hist[t * bins + h] += 1.0;
                    }
                }
            }
        }
        hist.iter_mut().for_each(|h| *h = h.sqrt());
        normalize(&mut hist);
        Ok(GlobalDescriptor { kind: GlobalKind::Hashed { kind: self.kind, seed: self.seed }, data: hist })
    }
}

/// Produces global descriptors: VLAD when a site vocabulary exists, hashed BoW otherwise.
#[derive(Debug, Clone)]
pub enum GlobalEncoder {
    /// VLAD over a trained vocabulary.
    Vlad(Vocabulary),
    /// Vocabulary-free fallback.
    Hashed(HashedBow),
}

impl GlobalEncoder {
    /// Encodes a descriptor set.
    pub fn encode(&self, desc: &Descriptors) -> Result<GlobalDescriptor, FeatureError> {
        match self {
            Self::Vlad(v) => {
                Ok(GlobalDescriptor { kind: GlobalKind::Vlad { vocabulary: v.id() }, data: v.vlad(desc)? })
            }
            Self::Hashed(h) => h.encode(desc),
        }
    }
}

/// Cosine-similarity ranking of anchors.
#[derive(Debug, Clone, Copy, Default)]
pub struct Retrieval;

impl Retrieval {
    /// The `k` anchors most similar to `query`, best first, as `(id, cosine)`.
    /// Anchors encoded by a different encoder (tag or length) are skipped.
    pub fn rank<I: Clone>(query: &GlobalDescriptor, anchors: &[(I, GlobalDescriptor)], k: usize) -> Vec<(I, f32)> {
        let qn = query.data.iter().map(|x| x * x).sum::<f32>().sqrt();
        let mut scored: Vec<(I, f32)> = anchors
            .iter()
            .filter(|(_, g)| g.kind == query.kind && g.data.len() == query.data.len())
            .map(|(id, g)| {
                let dot: f32 = g.data.iter().zip(&query.data).map(|(a, b)| a * b).sum();
                let gn = g.data.iter().map(|x| x * x).sum::<f32>().sqrt();
                let s = if qn > 0.0 && gn > 0.0 { dot / (qn * gn) } else { 0.0 };
                (id.clone(), if s.is_finite() { s } else { 0.0 })
            })
            .collect();
        scored.sort_by(|a, b| b.1.total_cmp(&a.1));
        scored.truncate(k);
        scored
    }
}
