//! Thin-structure (crack) mode: multi-scale Hessian vesselness (Frangi et al., "Multiscale
//! Vessel Enhancement Filtering", MICCAI 1998) on the grey image, tuned for dark ridges,
//! then seeded extraction: ridge pixels reached from positive seeds by a geodesic
//! (Dijkstra) walk along the ridge network, minus those geodesically closer to a negative seed.

use opencv::core::{self, Mat, Scalar};
use opencv::imgproc;
use opencv::prelude::*;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::Segmenter;
use crate::cvutil;
use crate::error::SegmentError;
use crate::types::{Mask, SegmentInput, SegmentOutput};
use crate::validate::{DEFAULT_PIXEL_BUDGET, validate};
use crate::work::Cache;

/// Parameters of [`ThinSegmenter`].
#[derive(Clone, Debug)]
pub struct ThinConfig {
    /// Gaussian scales (px) of the Hessian.
    pub sigmas: Vec<f64>,
    /// Frangi blob-ness weight beta.
    pub beta: f32,
    /// Frangi structure weight c as a fraction of the max Hessian norm.
    pub c_frac: f32,
    /// Ridge threshold on normalised vesselness (0..1).
    pub threshold: f32,
    /// Radius (px) within which a seed snaps to the strongest ridge pixel.
    pub snap_radius: i32,
    /// Extra path cost weight for weak ridge pixels.
    pub weak_cost: f32,
    /// Geodesic reach limit from a positive seed (path cost units ~ px).
    pub max_reach: f32,
}

impl Default for ThinConfig {
    fn default() -> Self {
        Self {
            sigmas: vec![1.0, 1.5, 2.0, 3.0],
            beta: 0.5,
            c_frac: 0.25,
            threshold: 0.4,
            snap_radius: 5,
            weak_cost: 4.0,
            max_reach: 2000.0,
        }
    }
}

/// Normalised dark-ridge vesselness in 0..1 (1 at the 99.5th percentile and above).
pub fn vesselness(gray: &Mat, cfg: &ThinConfig) -> Result<Vec<f32>, SegmentError> {
    let mut g = Mat::default();
    gray.convert_to(&mut g, core::CV_32F, 1.0 / 255.0, 0.0)?;
    let n = (g.rows() * g.cols()) as usize;
    let mut best = vec![0f32; n];
    for &s in &cfg.sigmas {
        let mut b = Mat::default();
        let k = ((s * 3.0).ceil() as i32) * 2 + 1;
        imgproc::gaussian_blur(&g, &mut b, core::Size::new(k, k), s, s, core::BORDER_REFLECT)?;
        let d = |dx: i32, dy: i32| -> Result<Mat, SegmentError> {
            let mut o = Mat::default();
            imgproc::sobel(&b, &mut o, core::CV_32F, dx, dy, 3, s * s, 0.0, core::BORDER_REFLECT)?;
            Ok(o)
        };
        let (dxx, dyy, dxy) = (d(2, 0)?, d(0, 2)?, d(1, 1)?);
        let (xx, yy, xy) = (dxx.data_typed::<f32>()?, dyy.data_typed::<f32>()?, dxy.data_typed::<f32>()?);
        let mut l1 = vec![0f32; n];
        let mut l2 = vec![0f32; n];
        let mut smax = 0f32;
        for i in 0..n {
            let (a, c, bb) = (xx[i], yy[i], xy[i]);
            let tmp = ((a - c) * (a - c) + 4.0 * bb * bb).sqrt();
            let (e1, e2) = ((a + c + tmp) * 0.5, (a + c - tmp) * 0.5);
            let (lo, hi) = if e1.abs() < e2.abs() { (e1, e2) } else { (e2, e1) };
            l1[i] = lo;
            l2[i] = hi;
            smax = smax.max((lo * lo + hi * hi).sqrt());
        }
        let c = (cfg.c_frac * smax).max(1e-6);
        for i in 0..n {
            // Dark ridge on bright background: large positive curvature across the ridge.
            if l2[i] <= 0.0 {
                continue;
            }
            let rb = l1[i] / l2[i];
            let s2 = l1[i] * l1[i] + l2[i] * l2[i];
            let v = (-rb * rb / (2.0 * cfg.beta * cfg.beta)).exp() * (1.0 - (-s2 / (2.0 * c * c)).exp());
            best[i] = best[i].max(v);
        }
    }
    let mut sorted: Vec<f32> = best.iter().copied().filter(|v| *v > 0.0).collect();
    sorted.sort_by(f32::total_cmp);
    let p = sorted.get(sorted.len() * 995 / 1000).copied().unwrap_or(1.0).max(1e-6);
    Ok(best.into_iter().map(|v| (v / p).min(1.0)).collect())
}

#[derive(PartialEq)]
struct Node(f32, usize);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Dijkstra over ridge pixels (`v >= thr`) from `sources`; step cost = length * (1 + k (1 - v)).
pub fn ridge_geodesic(v: &[f32], w: usize, h: usize, sources: &[usize], thr: f32, k: f32, reach: f32) -> Vec<f32> {
    let mut d = vec![f32::INFINITY; v.len()];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        if s < v.len() {
            d[s] = 0.0;
            heap.push(Node(0.0, s));
        }
    }
    while let Some(Node(c, i)) = heap.pop() {
        if c > d[i] || c > reach {
            continue;
        }
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        for dy in -1i64..=1 {
            for dx in -1i64..=1 {
                let (nx, ny) = (x + dx, y + dy);
                if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if v[j] < thr {
                    continue;
                }
                let len = if dx != 0 && dy != 0 { std::f32::consts::SQRT_2 } else { 1.0 };
                let nc = c + len * (1.0 + k * (1.0 - v[j]));
                if nc < d[j] {
                    d[j] = nc;
                    heap.push(Node(nc, j));
                }
            }
        }
    }
    d
}

/// Seeded crack / thin-structure segmenter (Frangi vesselness + ridge geodesics).
#[derive(Debug)]
pub struct ThinSegmenter {
    /// Parameters.
    pub cfg: ThinConfig,
    cache: Cache<Vec<f32>>,
}

impl Default for ThinSegmenter {
    fn default() -> Self {
        Self::new(ThinConfig::default())
    }
}

impl ThinSegmenter {
    /// With explicit parameters.
    pub fn new(cfg: ThinConfig) -> Self {
        Self { cfg, cache: Cache::new(4) }
    }

    /// Snap a seed to the strongest ridge pixel within the snap radius.
    fn snap(&self, v: &[f32], w: usize, h: usize, x: u32, y: u32) -> usize {
        let r = self.cfg.snap_radius as i64;
        let mut best = (y as usize * w + x as usize, -1.0f32);
        for dy in -r..=r {
            for dx in -r..=r {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 || dx * dx + dy * dy > r * r {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if v[j] > best.1 {
                    best = (j, v[j]);
                }
            }
        }
        best.0
    }
}

impl Segmenter for ThinSegmenter {
    fn name(&self) -> &str {
        "thin"
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        validate(input, DEFAULT_PIXEL_BUDGET)?;
        let (w, h) = (input.image.width() as usize, input.image.height() as usize);
        let v = self.cache.get_or((input.image.content_hash(), 0), || {
            let m = cvutil::image_to_mat(input.image)?;
            let mut g = Mat::default();
            imgproc::cvt_color_def(&m, &mut g, imgproc::COLOR_BGR2GRAY)?;
            vesselness(&g, &self.cfg)
        })?;
        let mut vv = (*v).clone();
        let mut pos = Vec::new();
        let mut neg = Vec::new();
        for s in input.seeds {
            let j = self.snap(&vv, w, h, s.x, s.y);
            if s.is_positive() {
                pos.push(j);
            } else {
                neg.push(j);
            }
        }
        // Seeds are on the structure (or off it) by definition: lift positives above threshold.
        for &p in &pos {
            vv[p] = vv[p].max(self.cfg.threshold);
        }
        let thr = self.cfg.threshold;
        let dp = ridge_geodesic(&vv, w, h, &pos, thr, self.cfg.weak_cost, self.cfg.max_reach);
        let dn = ridge_geodesic(&vv, w, h, &neg, thr, self.cfg.weak_cost, self.cfg.max_reach);
        let mut data: Vec<u8> = dp.iter().zip(&dn).map(|(a, b)| u8::from(a.is_finite() && a < b)).collect();
        if let Some(r) = input.roi {
            for (i, d) in data.iter_mut().enumerate() {
                if !r.contains((i % w) as u32, (i / w) as u32) {
                    *d = 0;
                }
            }
        }
        let on: Vec<f32> = data.iter().zip(&vv).filter(|(d, _)| **d != 0).map(|(_, v)| *v).collect();
        let quality = if on.is_empty() { 0.0 } else { on.iter().sum::<f32>() / on.len() as f32 };
        let _ = Scalar::all(0.0);
        Ok(SegmentOutput { mask: Mask::from_binary_unchecked(w as u32, h as u32, data), quality })
    }
}
