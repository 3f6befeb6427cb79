//! VLAD global descriptors (Jegou et al., "Aggregating local descriptors into
//! a compact image representation", CVPR 2010) with the normalisations of
//! Arandjelovic & Zisserman ("All about VLAD", CVPR 2013): signed square root
//! (power law, alpha = 0.5), intra-normalisation per cluster, global L2.
//!
//! The [`Vocabulary`] is k-means (k-means++ seeding, Lloyd iterations) trained
//! on the site's own anchor descriptors. ORB descriptors are embedded as 256
//! {0,1} floats, so centroids are per-bit frequencies (a soft k-majority).

use crate::blob::{Reader, crc32};
use crate::error::{BlobError, FeatureError};
use crate::types::{Descriptors, FeatureKind};

const MAGIC: &[u8; 4] = b"SIMV";
const VERSION: u16 = 1;

/// Deterministic SplitMix64 generator (no external RNG needed).
#[derive(Debug, Clone)]
pub(crate) struct SplitMix(pub u64);

impl SplitMix {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub(crate) fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(crate) fn below(&mut self, n: usize) -> usize {
        (self.next_f64() * n as f64) as usize % n.max(1)
    }
}

/// Float view of descriptors: binary ones expanded to 256 {0, 1} values.
pub(crate) fn as_float(d: &Descriptors) -> (std::borrow::Cow<'_, [f32]>, usize) {
    match d {
        Descriptors::Float(v, dim) => (std::borrow::Cow::Borrowed(v.as_slice()), *dim),
        Descriptors::Binary(v) => {
            let mut out = Vec::with_capacity(v.len() * 256);
            for b in v.iter().flatten() {
                out.extend((0..8).map(|k| f32::from((b >> k) & 1)));
            }
            (std::borrow::Cow::Owned(out), 256)
        }
    }
}

fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// A k-means visual vocabulary for VLAD.
#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    kind: FeatureKind,
    dim: usize,
    centroids: Vec<f32>,
}

impl Vocabulary {
    /// Trains `k` centroids on the union of `sets` (subsampled to `max_samples`).
    pub fn train(
        kind: FeatureKind,
        sets: &[&Descriptors],
        k: usize,
        iterations: usize,
        seed: u64,
    ) -> Result<Self, FeatureError> {
        const MAX_SAMPLES: usize = 40_000;
        let mut data = Vec::new();
        let mut dim = 0;
        for s in sets {
            s.validate()?;
            let (v, d) = as_float(s);
            if dim != 0 && d != dim {
                return Err(FeatureError::Incompatible(format!("dims {dim} and {d}")));
            }
            dim = d;
            data.extend_from_slice(&v);
        }
        let n = data.len().checked_div(dim).unwrap_or(0);
        if k == 0 || n < k {
            return Err(FeatureError::InvalidArgument(format!("k = {k} with {n} samples")));
        }
        let mut rng = SplitMix(seed);
        if n > MAX_SAMPLES {
            let mut sub = Vec::with_capacity(MAX_SAMPLES * dim);
            for _ in 0..MAX_SAMPLES {
                let i = rng.below(n);
                sub.extend_from_slice(&data[i * dim..(i + 1) * dim]);
            }
            data = sub;
        }
        let n = data.len() / dim;
        let row = |i: usize| &data[i * dim..(i + 1) * dim];
        // k-means++ seeding (Arthur & Vassilvitskii 2007).
        let mut centroids: Vec<f32> = row(rng.below(n)).to_vec();
        let mut best: Vec<f32> = (0..n).map(|i| sq_dist(row(i), &centroids[..dim])).collect();
        for c in 1..k {
            let total: f64 = best.iter().map(|&v| f64::from(v)).sum();
            let mut t = rng.next_f64() * total;
            let mut pick = n - 1;
            for (i, &b) in best.iter().enumerate() {
                t -= f64::from(b);
                if t <= 0.0 {
                    pick = i;
                    break;
                }
            }
            centroids.extend_from_slice(row(pick));
            let cen = &centroids[c * dim..];
            best.iter_mut().enumerate().for_each(|(i, b)| *b = b.min(sq_dist(row(i), cen)));
        }
        let mut voc = Self { kind, dim, centroids };
        for _ in 0..iterations {
            let mut sums = vec![0f64; k * dim];
            let mut counts = vec![0usize; k];
            let labels = voc.assign_all(&data);
            for (i, &a) in labels.iter().enumerate() {
                counts[a] += 1;
                sums[a * dim..(a + 1) * dim].iter_mut().zip(row(i)).for_each(|(s, &v)| *s += f64::from(v));
            }
            for c in 0..k {
                if counts[c] == 0 {
                    // Re-seed an empty cluster on a random sample.
                    let i = rng.below(n);
                    voc.centroids[c * dim..(c + 1) * dim].copy_from_slice(row(i));
                    continue;
                }
                let inv = 1.0 / counts[c] as f64;
                for (d, s) in voc.centroids[c * dim..(c + 1) * dim].iter_mut().zip(&sums[c * dim..]) {
                    *d = (s * inv) as f32;
                }
            }
        }
        Ok(voc)
    }

    /// Number of clusters.
    pub fn k(&self) -> usize {
        self.centroids.len() / self.dim.max(1)
    }

    /// Feature kind the vocabulary was trained on.
    pub fn kind(&self) -> FeatureKind {
        self.kind
    }

    /// Length of the VLAD vector (`k * dim`).
    pub fn vlad_len(&self) -> usize {
        self.centroids.len()
    }

    /// Content hash (FNV-1a 64) identifying the vocabulary; VLADs are only comparable under equal ids.
    pub fn id(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |b: u8| h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        eat(self.kind as u8);
        (self.dim as u32).to_le_bytes().into_iter().for_each(&mut eat);
        self.centroids.iter().flat_map(|c| c.to_le_bytes()).for_each(eat);
        h
    }

    /// Index of the nearest centroid.
    pub fn assign(&self, x: &[f32]) -> usize {
        let mut best = (f32::INFINITY, 0);
        for (c, cen) in self.centroids.chunks_exact(self.dim.max(1)).enumerate() {
            let d = sq_dist(x, cen);
            if d < best.0 {
                best = (d, c);
            }
        }
        best.1
    }

    /// Nearest centroid of every row of `x` (`n x dim`), via one SGEMM:
    /// `argmin_c |c|^2 - 2 x.c`.
    pub fn assign_all(&self, x: &[f32]) -> Vec<usize> {
        let dim = self.dim.max(1);
        let (n, k) = (x.len() / dim, self.k());
        let (Ok(xv), Ok(cv)) = (
            ndarray::ArrayView2::from_shape((n, dim), &x[..n * dim]),
            ndarray::ArrayView2::from_shape((k, dim), &self.centroids[..]),
        ) else {
            return x.chunks_exact(dim).map(|r| self.assign(r)).collect();
        };
        let cn: Vec<f32> = self.centroids.chunks_exact(dim).map(|c| c.iter().map(|v| v * v).sum()).collect();
        let mut dots = ndarray::Array2::<f32>::zeros((n, k));
        ndarray::linalg::general_mat_mul(1.0, &xv, &cv.t(), 0.0, &mut dots);
        dots.rows()
            .into_iter()
            .map(|r| {
                let mut best = (f32::INFINITY, 0);
                for (c, (&d, &nc)) in r.iter().zip(&cn).enumerate() {
                    let v = nc - 2.0 * d;
                    if v < best.0 {
                        best = (v, c);
                    }
                }
                best.1
            })
            .collect()
    }

    /// VLAD vector of a descriptor set (zero vector for an empty set).
    pub fn vlad(&self, desc: &Descriptors) -> Result<Vec<f32>, FeatureError> {
        desc.validate()?;
        let binary = matches!(desc, Descriptors::Binary(_));
        if binary != self.kind.is_binary() {
            return Err(FeatureError::Incompatible(format!("vocabulary for {:?}", self.kind)));
        }
        let (v, dim) = as_float(desc);
        if dim != self.dim {
            return Err(FeatureError::Incompatible(format!("dim {dim}, vocabulary {}", self.dim)));
        }
        let mut out = vec![0f32; self.centroids.len()];
        let labels = self.assign_all(&v);
        for (x, &c) in v.chunks_exact(dim).zip(&labels) {
            let (acc, cen) = (&mut out[c * dim..(c + 1) * dim], &self.centroids[c * dim..(c + 1) * dim]);
            acc.iter_mut().zip(x.iter().zip(cen)).for_each(|(a, (xv, cv))| *a += xv - cv);
        }
        out.iter_mut().for_each(|a| *a = a.signum() * a.abs().sqrt());
        for block in out.chunks_exact_mut(dim) {
            normalize(block);
        }
        normalize(&mut out);
        Ok(out)
    }

    /// Serializes the vocabulary (magic, version, kind, dim, k, centroids, CRC-32).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(20 + self.centroids.len() * 4);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.push(self.kind as u8);
        b.push(0);
        b.extend_from_slice(&(self.dim as u32).to_le_bytes());
        b.extend_from_slice(&(self.k() as u32).to_le_bytes());
        self.centroids.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
        let crc = crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parses and validates [`Vocabulary::to_bytes`] output.
    pub fn from_bytes(b: &[u8]) -> Result<Self, BlobError> {
        let mut r = Reader::new(b);
        if r.take(4)? != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let v = r.u16()?;
        if v != VERSION {
            return Err(BlobError::UnsupportedVersion(v));
        }
        let kind_tag = r.u8()?;
        let kind =
            FeatureKind::from_u8(kind_tag).ok_or_else(|| BlobError::Invalid(format!("feature kind {kind_tag}")))?;
        let _pad = r.u8()?;
        let (dim, k) = (r.u32()? as usize, r.u32()? as usize);
        let need = dim.checked_mul(k).and_then(|v| v.checked_mul(4)).and_then(|v| v.checked_add(20));
        let need = need.ok_or_else(|| BlobError::Invalid("size overflow".into()))?;
        if b.len() < need {
            return Err(BlobError::Truncated { need, have: b.len() });
        }
        if b.len() != need || dim == 0 || k == 0 {
            return Err(BlobError::Invalid(format!("dim {dim}, k {k}, {} bytes", b.len())));
        }
        if crc32(&b[..need - 4]) != u32::from_le_bytes([b[need - 4], b[need - 3], b[need - 2], b[need - 1]]) {
            return Err(BlobError::Checksum);
        }
        let expect_dim = if kind.is_binary() { 256 } else { kind.descriptor_dim() };
        if dim != expect_dim {
            return Err(BlobError::Invalid(format!("dim {dim} for {kind:?}")));
        }
        let centroids: Vec<f32> = (0..dim * k).map(|_| r.f32()).collect::<Result<_, _>>()?;
        if centroids.iter().any(|c| !c.is_finite()) {
            return Err(BlobError::Invalid("non-finite centroid".into()));
        }
        Ok(Self { kind, dim, centroids })
    }
}

/// L2-normalises in place (no-op on a zero vector).
pub(crate) fn normalize(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    }
}
