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
use crate::work::{Cache, WorkImage, keep_components};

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
    /// First round: size the positive region by the contrast around the clicks
    /// ([`crate::sizing::contrast_threshold`]) instead of taking the whole
    /// geodesic Voronoi region against the border.
    pub size_first_region: bool,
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
            size_first_region: false,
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

/// Largest share of the image a first click's region may take before the
/// image's edges are asked ([`crate::sizing::contrast_threshold`]).
const FIRST_REGION_MAX_SHARE: f64 = 0.6;
/// A positive seed outside the previous mask may add up to the previous mask's
/// area, and at least 1/`ADD_MIN_SHARE_DIV` of the image.
const ADD_MIN_SHARE_DIV: usize = 400;
/// How far (share of the square root of its area) a round may move a region's boundary outwards.
const GROWTH_SHARE: f64 = 0.3;
/// Width of the image border band that stands for a defect's surroundings, share of the short side.
const BORDER_BAND_SHARE: f64 = 0.05;
/// A grown region is kept whole when its contrast is at least this share of the best cut.
const KEEP_WHOLE_RATIO: f64 = 0.7;

/// Geodesic distances from the pixels where `src` is set (0 there, INF elsewhere).
fn distances(graph: &GeoGraph, src: &[bool], passes: usize) -> Vec<f32> {
    let mut d: Vec<f32> = src.iter().map(|&s| if s { 0.0 } else { INF }).collect();
    graph.distance(&mut d, passes);
    d
}

/// Compute geodesic labels. Seeds are hard constraints: the (edge-aware) seed disks
/// are sources at distance 0 and keep their label whatever else says so. Without a
/// previous mask, the image border is a weak background source and the positive
/// region is sized by the contrast around the clicks. A previous mask is a prior:
/// first corrected by the seeds (every prior-object pixel geodesically nearer to a
/// negative seed than to any positive one, within the negative seeds' own region,
/// leaves it; the sized region of a positive seed outside the prior joins it), then
/// used as weak sources of both classes.
pub fn geodesic_labels(
    input: &SegmentInput<'_>,
    wi: &WorkImage,
    graph: &GeoGraph,
    cfg: &GeodesicConfig,
) -> Result<GeoLabels, SegmentError> {
    let (w, h) = (wi.w, wi.h);
    let n = (w * h) as usize;
    let mut sp = vec![0u8; n];
    let mut sn = vec![0u8; n];
    for s in input.seeds {
        let (x, y) = wi.seed_xy(s);
        let target = if s.is_positive() { &mut sp } else { &mut sn };
        crate::sizing::paint_seed(target, wi, x, y, cfg.seed_radius, 1);
    }
    let mut hard_bg: Vec<bool> = sn.iter().map(|&v| v != 0).collect();
    if let Some(r) = input.roi {
        // Outside the ROI is hard background.
        for y in 0..h {
            for x in 0..w {
                let fx = ((x as f64 + 0.5) / wi.scale) as u32;
                let fy = ((y as f64 + 0.5) / wi.scale) as u32;
                if !r.contains(fx, fy) {
                    hard_bg[(y * w + x) as usize] = true;
                }
            }
        }
    }
    let pos_src: Vec<bool> = sp.iter().zip(&hard_bg).map(|(&p, &b)| p != 0 && !b).collect();
    let dp_s = distances(graph, &pos_src, cfg.passes);
    let dn_s = distances(graph, &hard_bg, cfg.passes);
    let mut border = vec![false; n];
    for x in 0..w as usize {
        border[x] = true;
        border[(h as usize - 1) * w as usize + x] = true;
    }
    for y in 0..h as usize {
        border[y * w as usize] = true;
        border[y * w as usize + w as usize - 1] = true;
    }
    let db = distances(graph, &border, cfg.passes);
    let dn_b: Vec<f32> = dn_s.iter().zip(&db).map(|(&a, &b)| a.min(b + cfg.border_offset)).collect();
    let max_first = (FIRST_REGION_MAX_SHARE * n as f64) as usize;
    // The image's border band: what a defect's surroundings look like.
    let bw = (BORDER_BAND_SHARE * f64::from(w.min(h))).ceil().max(1.0) as u32;
    let band: Vec<bool> =
        (0..n as u32).map(|i| (i % w) < bw || (i / w) < bw || (i % w) + bw >= w || (i / w) + bw >= h).collect();
    // The region of the positive seeds `src` against the negatives and the border, sized by contrast.
    let sized = |d: &[f32], max_pixels: usize| -> Vec<bool> {
        let allowed: Vec<bool> = (0..n).map(|i| d[i] < dn_b[i]).collect();
        match crate::sizing::contrast_threshold(d, &wi.lab, &allowed, max_pixels, KEEP_WHOLE_RATIO, Some(&band)) {
            Some(t) => (0..n).map(|i| allowed[i] && d[i] <= t).collect(),
            None => allowed,
        }
    };
    let near: Option<Vec<bool>>;
    let (dp, dn) = match input.prev_mask {
        None => {
            let fg: Vec<bool> = if cfg.size_first_region {
                sized(&dp_s, max_first)
            } else {
                (0..n).map(|i| dp_s[i] < dn_b[i]).collect()
            };
            let margin: Vec<f32> = (0..n)
                .map(|i| if fg[i] { (dn_b[i] - dp_s[i]).max(1e-3) } else { -(dp_s[i] - dn_b[i]).abs().max(1e-3) })
                .collect();
            let fg = fg.iter().zip(&hard_bg).map(|(&f, &b)| u8::from(f && !b)).collect();
            return Ok(GeoLabels { fg, margin });
        }
        Some(m) => {
            let soft = wi.down_mask(m)?;
            let mut prior: Vec<bool> = soft.iter().map(|&v| v >= 128).collect();
            // Negative seeds take back what is nearer to them than to any positive seed,
            // as far as their own region reaches.
            if hard_bg.iter().any(|&b| b) {
                let allowed: Vec<bool> = (0..n).map(|i| dn_s[i] < dp_s[i]).collect();
                // The object as the prior and the positive seeds see it: what lies beyond
                // a negative region's edge.
                let object: Vec<bool> = (0..n).map(|i| prior[i] && dp_s[i] < dn_s[i]).collect();
                let reference = object.iter().any(|&o| o).then_some(object.as_slice());
                // An implausible prior (most of the frame or its border: a spill) loses
                // everything nearer to a negative seed; a plausible one only the
                // negative seeds' own contrast region.
                let prior_mask = Mask::from_bytes(w, h, prior.iter().map(|&p| u8::from(p)).collect())?;
                let t = if crate::quality::plausibility(&prior_mask) < 1.0 {
                    None
                } else {
                    crate::sizing::contrast_threshold(&dn_s, &wi.lab, &allowed, n, KEEP_WHOLE_RATIO, reference)
                };
                for i in 0..n {
                    if allowed[i] && t.is_none_or(|t| dn_s[i] <= t) {
                        prior[i] = false;
                    }
                }
            }
            // Positive seeds outside the prior bring their own sized region, at most
            // as large as the prior region itself (a click fixes a miss; it does not
            // start a new object ten times the size).
            let outside: Vec<bool> = (0..n).map(|i| pos_src[i] && !prior[i]).collect();
            if outside.iter().any(|&o| o) {
                let d_out = distances(graph, &outside, cfg.passes);
                let have = prior.iter().filter(|&&p| p).count();
                let max_add = have.max(n / ADD_MIN_SHARE_DIV).min(max_first);
                for (p, add) in prior.iter_mut().zip(sized(&d_out, max_add)) {
                    *p |= add;
                }
            }
            // This round refines the corrected prior near its boundary; it does not regrow
            // (a growth bound proportional to the region's size).
            let have = prior.iter().zip(&pos_src).filter(|(a, b)| **a || **b).count();
            let reach = (GROWTH_SHARE * (have as f64).sqrt()).max(2.0) as u32;
            let seeded: Vec<bool> = prior.iter().zip(&pos_src).map(|(a, b)| *a || *b).collect();
            near = Some(crate::sizing::within(&seeded, w, h, reach));
            let mut dp = vec![INF; n];
            let mut dn = vec![INF; n];
            for i in 0..n {
                if prior[i] {
                    dp[i] = cfg.prev_offset;
                } else {
                    dn[i] = cfg.prev_offset;
                }
                if pos_src[i] {
                    dp[i] = 0.0;
                }
                if hard_bg[i] {
                    dn[i] = 0.0;
                }
            }
            (dp, dn)
        }
    };
    let (mut dp, mut dn) = (dp, dn);
    graph.distance(&mut dp, cfg.passes);
    graph.distance(&mut dn, cfg.passes);
    let margin: Vec<f32> = dp
        .iter()
        .zip(&dn)
        .map(|(a, b)| if a.is_finite() || b.is_finite() { b.min(1e6) - a.min(1e6) } else { 0.0 })
        .collect();
    let fg = (0..n).map(|i| u8::from(margin[i] > 0.0 && !hard_bg[i] && near.as_ref().is_none_or(|r| r[i]))).collect();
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
        let mut mask: Mask = wi.up_mask(&lab.fg)?;
        crate::work::impose_seeds(&mut mask, input.seeds);
        Ok(SegmentOutput { mask, quality: (1.0 - 5.0 * near).clamp(0.0, 1.0) })
    }
}
