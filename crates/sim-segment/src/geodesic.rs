//! Geodesic distance transforms and the geodesic seeded segmenter.
//!
//! Distances follow Criminisi et al., "GeoS: Geodesic Image Segmentation" (ECCV 2008),
//! computed with raster-scan passes; labelling follows Bai & Sapiro, "A Geodesic Framework
//! for Fast Interactive Image and Video Segmentation and Matting" (ICCV 2007): every pixel
//! takes the label of the geodesically nearest seed set.

use crate::Segmenter;
use crate::error::SegmentError;
use crate::types::{Mask, SegmentInput, SegmentOutput};
use crate::validate::{DEFAULT_PIXEL_BUDGET, validate};
use crate::work::{Cache, WorkImage, keep_components, paint_disk};

/// Unreached distance.
pub const INF: f32 = f32::INFINITY;

/// Precomputed edge costs of the 8-neighbour grid for one image.
#[derive(Debug)]
pub struct GeoGraph {
    w: usize,
    h: usize,
    /// Per pixel: cost to right, down, down-right, down-left neighbour.
    e: Vec<[f32; 4]>,
}

impl GeoGraph {
    /// Edge cost sqrt((eps*s)^2 + (gamma*|dc|)^2) in Lab units (s = 1 or sqrt 2).
    pub fn new(w: u32, h: u32, lab: &[[f32; 3]], eps: f32, gamma: f32) -> Self {
        let (w, h) = (w as usize, h as usize);
        let cost = |a: &[f32; 3], b: &[f32; 3], s2: f32| {
            let d = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            (eps * eps * s2 + gamma * gamma * d).sqrt()
        };
        let mut e = vec![[INF; 4]; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let p = &lab[i];
                if x + 1 < w {
                    e[i][0] = cost(p, &lab[i + 1], 1.0);
                }
                if y + 1 < h {
                    e[i][1] = cost(p, &lab[i + w], 1.0);
                    if x + 1 < w {
                        e[i][2] = cost(p, &lab[i + w + 1], 2.0);
                    }
                    if x > 0 {
                        e[i][3] = cost(p, &lab[i + w - 1], 2.0);
                    }
                }
            }
        }
        Self { w, h, e }
    }

    /// Relax `d` (initialised with source offsets, INF elsewhere) by `passes` forward+backward scans.
    pub fn distance(&self, d: &mut [f32], passes: usize) {
        let (w, h, e) = (self.w, self.h, &self.e);
        for _ in 0..passes {
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    let mut v = d[i];
                    if x > 0 {
                        v = v.min(d[i - 1] + e[i - 1][0]);
                    }
                    if y > 0 {
                        v = v.min(d[i - w] + e[i - w][1]);
                        if x > 0 {
                            v = v.min(d[i - w - 1] + e[i - w - 1][2]);
                        }
                        if x + 1 < w {
                            v = v.min(d[i - w + 1] + e[i - w + 1][3]);
                        }
                    }
                    d[i] = v;
                }
            }
            for y in (0..h).rev() {
                for x in (0..w).rev() {
                    let i = y * w + x;
                    let mut v = d[i];
                    if x + 1 < w {
                        v = v.min(d[i + 1] + e[i][0]);
                    }
                    if y + 1 < h {
                        v = v.min(d[i + w] + e[i][1]);
                        if x + 1 < w {
                            v = v.min(d[i + w + 1] + e[i][2]);
                        }
                        if x > 0 {
                            v = v.min(d[i + w - 1] + e[i][3]);
                        }
                    }
                    d[i] = v;
                }
            }
        }
    }
}

/// Parameters of the geodesic labelling.
#[derive(Clone, Debug)]
pub struct GeodesicConfig {
    /// Longest side of the working image.
    pub work_side: u32,
    /// Spatial weight of the metric.
    pub eps: f32,
    /// Colour weight of the metric.
    pub gamma: f32,
    /// Seed disk radius in working pixels.
    pub seed_radius: f32,
    /// Offset of the weak sources implied by the previous mask.
    pub prev_offset: f32,
    /// Offset of the weak background sources on the image border (first round).
    pub border_offset: f32,
    /// Raster-scan passes.
    pub passes: usize,
}

impl Default for GeodesicConfig {
    fn default() -> Self {
        Self {
            work_side: 320,
            eps: 0.15,
            gamma: 1.0,
            seed_radius: 3.0,
            prev_offset: 60.0,
            border_offset: 40.0,
            passes: 2,
        }
    }
}

/// Geodesic foreground/background labelling at working resolution.
#[derive(Debug)]
pub struct GeoLabels {
    /// 0/1 label per working pixel.
    pub fg: Vec<u8>,
    /// Signed margin D- minus D+ per working pixel (positive = object).
    pub margin: Vec<f32>,
}

/// Compute geodesic labels: seeds are hard sources, the previous mask (if any) gives weak
/// sources of both classes, the image border is a weak background source.
pub fn geodesic_labels(
    input: &SegmentInput<'_>,
    wi: &WorkImage,
    graph: &GeoGraph,
    cfg: &GeodesicConfig,
) -> Result<GeoLabels, SegmentError> {
    let (w, h) = (wi.w, wi.h);
    let n = (w * h) as usize;
    let mut dp = vec![INF; n];
    let mut dn = vec![INF; n];
    if let Some(m) = input.prev_mask {
        let soft = wi.down_mask(m)?;
        for i in 0..n {
            if soft[i] >= 128 {
                dp[i] = cfg.prev_offset;
            } else {
                dn[i] = cfg.prev_offset;
            }
        }
    } else {
        for x in 0..w as usize {
            dn[x] = cfg.border_offset;
            dn[(h as usize - 1) * w as usize + x] = cfg.border_offset;
        }
        for y in 0..h as usize {
            dn[y * w as usize] = cfg.border_offset;
            dn[y * w as usize + w as usize - 1] = cfg.border_offset;
        }
    }
    let mut sp = vec![0u8; n];
    let mut sn = vec![0u8; n];
    for s in input.seeds {
        let (x, y) = wi.seed_xy(s);
        let target = if s.is_positive() { &mut sp } else { &mut sn };
        paint_disk(target, w, h, x, y, cfg.seed_radius, 1);
    }
    for i in 0..n {
        if sp[i] != 0 {
            dp[i] = 0.0;
        }
        if sn[i] != 0 {
            dn[i] = 0.0;
        }
    }
    if let Some(r) = input.roi {
        // Outside the ROI is hard background.
        for y in 0..h {
            for x in 0..w {
                let fx = ((x as f64 + 0.5) / wi.scale) as u32;
                let fy = ((y as f64 + 0.5) / wi.scale) as u32;
                if !r.contains(fx, fy) {
                    dn[(y * w + x) as usize] = 0.0;
                }
            }
        }
    }
    graph.distance(&mut dp, cfg.passes);
    graph.distance(&mut dn, cfg.passes);
    let margin: Vec<f32> = dp
        .iter()
        .zip(&dn)
        .map(|(a, b)| if a.is_finite() || b.is_finite() { b.min(1e6) - a.min(1e6) } else { 0.0 })
        .collect();
    let fg = margin.iter().zip(&sn).map(|(&m, &neg)| u8::from(m > 0.0 && neg == 0)).collect();
    Ok(GeoLabels { fg, margin })
}

/// Seeded segmentation by geodesic distance (Bai & Sapiro 2007 / Criminisi 2008).
#[derive(Debug)]
pub struct GeodesicSegmenter {
    /// Parameters.
    pub cfg: GeodesicConfig,
    cache: Cache<(WorkImage, GeoGraph)>,
}

impl GeodesicSegmenter {
    /// With explicit parameters.
    pub fn new(cfg: GeodesicConfig) -> Self {
        Self { cfg, cache: Cache::new(4) }
    }
    pub(crate) fn prepared(
        &self,
        input: &SegmentInput<'_>,
    ) -> Result<std::sync::Arc<(WorkImage, GeoGraph)>, SegmentError> {
        let key = (input.image.content_hash(), self.cfg.work_side as u64);
        self.cache.get_or(key, || {
            let wi = WorkImage::build(input.image, self.cfg.work_side)?;
            let g = GeoGraph::new(wi.w, wi.h, &wi.lab, self.cfg.eps, self.cfg.gamma);
            Ok((wi, g))
        })
    }
}

impl Default for GeodesicSegmenter {
    fn default() -> Self {
        Self::new(GeodesicConfig::default())
    }
}

impl Segmenter for GeodesicSegmenter {
    fn name(&self) -> &str {
        "geodesic"
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        validate(input, DEFAULT_PIXEL_BUDGET)?;
        let prep = self.prepared(input)?;
        let (wi, g) = (&prep.0, &prep.1);
        let mut lab = geodesic_labels(input, wi, g, &self.cfg)?;
        let pos: Vec<(u32, u32)> = input.seeds.iter().filter(|s| s.is_positive()).map(|s| wi.seed_xy(s)).collect();
        keep_components(&mut lab.fg, wi.w, wi.h, &pos);
        let near = lab.margin.iter().filter(|m| m.abs() < 10.0).count() as f32 / lab.margin.len().max(1) as f32;
        let mask: Mask = wi.up_mask(&lab.fg)?;
        Ok(SegmentOutput { mask, quality: (1.0 - 5.0 * near).clamp(0.0, 1.0) })
    }
}
