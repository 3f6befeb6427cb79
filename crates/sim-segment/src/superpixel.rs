//! Superpixel voting: SLIC superpixels (Achanta et al., "SLIC Superpixels Compared to
//! State-of-the-Art Superpixel Methods", TPAMI 2012), implemented here (OpenCV's ximgproc is
//! not available), then a geodesic vote on the superpixel adjacency graph: each superpixel
//! takes the label of the nearest seed set in mean-colour distance (Bai & Sapiro 2007 on a
//! region graph), with the previous mask as weak sources.

use std::cmp::Ordering;
use std::collections::{BTreeSet, BinaryHeap};

use crate::Segmenter;
use crate::error::SegmentError;
use crate::types::{SegmentInput, SegmentOutput};
use crate::validate::{DEFAULT_PIXEL_BUDGET, validate};
use crate::work::{Cache, WorkImage, keep_components};

/// A SLIC over-segmentation of a working image.
#[derive(Debug)]
pub struct Superpixels {
    /// Label per working pixel.
    pub labels: Vec<u32>,
    /// Mean Lab colour per superpixel.
    pub mean: Vec<[f32; 3]>,
    /// Adjacency lists.
    pub adj: Vec<Vec<u32>>,
}

/// SLIC with about `n_sp` superpixels and compactness `m`, 5 iterations.
pub fn slic(w: u32, h: u32, lab: &[[f32; 3]], n_sp: u32, m: f32) -> Superpixels {
    let (w, h) = (w as usize, h as usize);
    let s = (((w * h) as f32 / n_sp.max(1) as f32).sqrt()).max(2.0);
    let mut centers: Vec<[f32; 5]> = Vec::new();
    let mut y = s / 2.0;
    while y < h as f32 {
        let mut x = s / 2.0;
        while x < w as f32 {
            let i = (y as usize) * w + x as usize;
            centers.push([lab[i][0], lab[i][1], lab[i][2], x, y]);
            x += s;
        }
        y += s;
    }
    let mut labels = vec![0u32; w * h];
    let mut dist = vec![f32::INFINITY; w * h];
    let wsp = (m / s).powi(2);
    for _ in 0..5 {
        dist.iter_mut().for_each(|d| *d = f32::INFINITY);
        for (k, c) in centers.iter().enumerate() {
            let (x0, x1) = ((c[3] - s).max(0.0) as usize, ((c[3] + s) as usize).min(w - 1));
            let (y0, y1) = ((c[4] - s).max(0.0) as usize, ((c[4] + s) as usize).min(h - 1));
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    let i = yy * w + xx;
                    let p = &lab[i];
                    let dc = (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2);
                    let ds = (xx as f32 - c[3]).powi(2) + (yy as f32 - c[4]).powi(2);
                    let d = dc + wsp * ds;
                    if d < dist[i] {
                        dist[i] = d;
                        labels[i] = k as u32;
                    }
                }
            }
        }
        let mut acc = vec![[0f32; 6]; centers.len()];
        for (i, &l) in labels.iter().enumerate() {
            let a = &mut acc[l as usize];
            a[0] += lab[i][0];
            a[1] += lab[i][1];
            a[2] += lab[i][2];
            a[3] += (i % w) as f32;
            a[4] += (i / w) as f32;
            a[5] += 1.0;
        }
        for (c, a) in centers.iter_mut().zip(&acc) {
            if a[5] > 0.0 {
                *c = [a[0] / a[5], a[1] / a[5], a[2] / a[5], a[3] / a[5], a[4] / a[5]];
            }
        }
    }
    // Relabel connected pieces so every superpixel is connected.
    let mut out = vec![u32::MAX; w * h];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for st in 0..w * h {
        if out[st] != u32::MAX {
            continue;
        }
        out[st] = next;
        stack.push(st);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let nb = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for j in nb.into_iter().flatten() {
                if out[j] == u32::MAX && labels[j] == labels[st] {
                    out[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    let nl = next as usize;
    let mut acc = vec![[0f32; 4]; nl];
    let mut adj: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); nl];
    for i in 0..w * h {
        let l = out[i] as usize;
        acc[l][0] += lab[i][0];
        acc[l][1] += lab[i][1];
        acc[l][2] += lab[i][2];
        acc[l][3] += 1.0;
        let (x, y) = (i % w, i / w);
        if x + 1 < w && out[i + 1] != out[i] {
            adj[l].insert(out[i + 1]);
            adj[out[i + 1] as usize].insert(out[i]);
        }
        if y + 1 < h && out[i + w] != out[i] {
            adj[l].insert(out[i + w]);
            adj[out[i + w] as usize].insert(out[i]);
        }
    }
    let mean = acc.iter().map(|a| [a[0] / a[3], a[1] / a[3], a[2] / a[3]]).collect();
    Superpixels { labels: out, mean, adj: adj.into_iter().map(|s| s.into_iter().collect()).collect() }
}

#[derive(PartialEq)]
struct Node(f32, u32);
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

fn graph_dist(sp: &Superpixels, init: &[f32], step: f32) -> Vec<f32> {
    let mut d = init.to_vec();
    let mut heap: BinaryHeap<Node> =
        d.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(i, &v)| Node(v, i as u32)).collect();
    while let Some(Node(c, i)) = heap.pop() {
        if c > d[i as usize] {
            continue;
        }
        let a = sp.mean[i as usize];
        for &j in &sp.adj[i as usize] {
            let b = sp.mean[j as usize];
            let dc = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            let nc = c + step + dc;
            if nc < d[j as usize] {
                d[j as usize] = nc;
                heap.push(Node(nc, j));
            }
        }
    }
    d
}

/// Parameters of [`SuperpixelSegmenter`].
#[derive(Clone, Debug)]
pub struct SuperpixelConfig {
    /// Working longest side.
    pub work_side: u32,
    /// Target number of superpixels.
    pub n_superpixels: u32,
    /// SLIC compactness.
    pub compactness: f32,
    /// Offset of previous-mask weak sources.
    pub prev_offset: f32,
    /// Offset of border background sources (first round).
    pub border_offset: f32,
    /// Per-hop cost.
    pub step: f32,
}

impl Default for SuperpixelConfig {
    fn default() -> Self {
        Self {
            work_side: 320,
            n_superpixels: 1200,
            compactness: 10.0,
            prev_offset: 40.0,
            border_offset: 30.0,
            step: 1.0,
        }
    }
}

/// SLIC superpixels + geodesic voting on the region adjacency graph.
#[derive(Debug)]
pub struct SuperpixelSegmenter {
    /// Parameters.
    pub cfg: SuperpixelConfig,
    cache: Cache<(WorkImage, Superpixels)>,
}

impl Default for SuperpixelSegmenter {
    fn default() -> Self {
        Self { cfg: SuperpixelConfig::default(), cache: Cache::new(4) }
    }
}

impl Segmenter for SuperpixelSegmenter {
    fn name(&self) -> &str {
        "superpixel"
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        validate(input, DEFAULT_PIXEL_BUDGET)?;
        let c = &self.cfg;
        let prep = self.cache.get_or((input.image.content_hash(), c.work_side as u64), || {
            let wi = WorkImage::build(input.image, c.work_side)?;
            let sp = slic(wi.w, wi.h, &wi.lab, c.n_superpixels, c.compactness);
            Ok((wi, sp))
        })?;
        let (wi, sp) = (&prep.0, &prep.1);
        let (w, h) = (wi.w as usize, wi.h as usize);
        let n = sp.mean.len();
        let mut ip = vec![f32::INFINITY; n];
        let mut inn = vec![f32::INFINITY; n];
        if let Some(m) = input.prev_mask {
            let soft = wi.down_mask(m)?;
            let mut frac = vec![(0u32, 0u32); n];
            for (i, &l) in sp.labels.iter().enumerate() {
                frac[l as usize].0 += u32::from(soft[i] >= 128);
                frac[l as usize].1 += 1;
            }
            for (k, (a, b)) in frac.iter().enumerate() {
                if 2 * a >= *b { ip[k] = c.prev_offset } else { inn[k] = c.prev_offset }
            }
        } else {
            for x in 0..w {
                inn[sp.labels[x] as usize] = c.border_offset;
                inn[sp.labels[(h - 1) * w + x] as usize] = c.border_offset;
            }
            for y in 0..h {
                inn[sp.labels[y * w] as usize] = c.border_offset;
                inn[sp.labels[y * w + w - 1] as usize] = c.border_offset;
            }
        }
        for s in input.seeds {
            let (x, y) = wi.seed_xy(s);
            let l = sp.labels[y as usize * w + x as usize] as usize;
            if s.is_positive() { ip[l] = 0.0 } else { inn[l] = 0.0 }
        }
        let dp = graph_dist(sp, &ip, c.step);
        let dn = graph_dist(sp, &inn, c.step);
        let lab_fg: Vec<u8> = (0..n).map(|k| u8::from(dp[k] < dn[k])).collect();
        let mut fg: Vec<u8> = sp.labels.iter().map(|&l| lab_fg[l as usize]).collect();
        let pos: Vec<(u32, u32)> = input.seeds.iter().filter(|s| s.is_positive()).map(|s| wi.seed_xy(s)).collect();
        keep_components(&mut fg, wi.w, wi.h, &pos);
        let margin: f32 = (0..n).map(|k| (dp[k] - dn[k]).abs().min(50.0)).sum::<f32>() / (50.0 * n.max(1) as f32);
        Ok(SegmentOutput { mask: wi.up_mask(&fg)?, quality: margin.clamp(0.0, 1.0) })
    }
}
