//! The standard click-protocol evaluator for interactive segmentation
//! (Xu et al. 2016 "Deep Interactive Object Selection"; as used by Sofiiuk et al. f-BRS 2020
//! and RITM 2022): the first click at the object's interior point farthest from its boundary;
//! each next click at the point farthest from the boundary of the error regions (positive in
//! a miss, negative in a false alarm, whichever error region is deeper); every round sends all
//! clicks so far plus the previous mask.

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::cvutil::{distance_transform, load_image, load_mask};
use crate::error::SegmentError;
use crate::metrics::{area_ratio, boundary_f, iou};
use crate::types::{Mask, Mode, SegmentInput, Seed};
use crate::Segmenter;

/// Evaluation settings.
#[derive(Clone, Debug, Serialize)]
pub struct EvalConfig {
    /// Clicks per image (20 in the standard protocol).
    pub max_clicks: usize,
    /// Segmentation mode passed to the backend.
    pub mode: Mode,
    /// Stop an image early once IoU >= `stop_iou` and at least 5 clicks were made.
    pub stop_iou: f64,
    /// Boundary tolerance (px) of the boundary F-score.
    pub bf_tol: f32,
    /// Evaluate only the first `limit` images (sorted by name).
    pub limit: Option<usize>,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self { max_clicks: 20, mode: Mode::Region, stop_iou: 0.90, bf_tol: 2.0, limit: None }
    }
}

/// Per-image result.
#[derive(Clone, Debug, Serialize)]
pub struct ImageResult {
    /// File stem.
    pub name: String,
    /// IoU after each click (index 0 = 1 click).
    pub ious: Vec<f64>,
    /// Boundary F-score after each click.
    pub bfs: Vec<f64>,
    /// Clicks to reach 85% IoU (max_clicks if never).
    pub noc85: usize,
    /// Clicks to reach 90% IoU (max_clicks if never).
    pub noc90: usize,
    /// Area ratio after 5 clicks.
    pub area_ratio5: f64,
    /// Mean milliseconds per segment call.
    pub ms_per_click: f64,
}

/// Aggregate report (serde-serialisable for the bench binary).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Backend name.
    pub backend: String,
    /// Dataset directory.
    pub dataset: String,
    /// Number of images.
    pub images: usize,
    /// Mean NoC@85.
    pub noc85: f64,
    /// Mean NoC@90.
    pub noc90: f64,
    /// Mean IoU after 5 clicks.
    pub miou5: f64,
    /// Mean IoU after 1 click.
    pub miou1: f64,
    /// Mean predicted/true area after 5 clicks.
    pub area_ratio5: f64,
    /// Mean boundary F-score (tolerance `bf_tol`) after 5 clicks.
    pub bf5: f64,
    /// Mean IoU after each click 1..=max_clicks (images that stopped early keep their last IoU).
    pub miou_curve: Vec<f64>,
    /// Mean boundary F-score after each click.
    pub bf_curve: Vec<f64>,
    /// Mean milliseconds per click over all calls.
    pub ms_per_click: f64,
    /// Settings used.
    pub config: EvalConfig,
    /// Per-image details.
    pub per_image: Vec<ImageResult>,
}

/// (image, mask) file pairs of `dir/images` and `dir/masks` matched by stem.
pub fn dataset_pairs(dir: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>, SegmentError> {
    let mut out = Vec::new();
    let masks = dir.join("masks");
    for e in std::fs::read_dir(dir.join("images"))? {
        let p = e?.path();
        let Some(stem) = p.file_stem().and_then(|s| s.to_str()).map(str::to_string) else { continue };
        let mp = ["png", "bmp", "jpg"].iter().map(|x| masks.join(format!("{stem}.{x}"))).find(|m| m.exists());
        if let Some(mp) = mp {
            out.push((stem, p, mp));
        }
    }
    out.sort();
    Ok(out)
}

/// The interior point of `region` farthest from its boundary (image border counts as
/// boundary) and that distance; None if the region is empty.
pub fn farthest_interior(region: &[u8], w: u32, h: u32) -> Result<Option<(u32, u32, f32)>, SegmentError> {
    let (pw, ph) = (w + 2, h + 2);
    let mut pad = vec![0u8; (pw * ph) as usize];
    for y in 0..h {
        for x in 0..w {
            pad[((y + 1) * pw + x + 1) as usize] = if region[(y * w + x) as usize] != 0 { 255 } else { 0 };
        }
    }
    let dt = distance_transform(pw, ph, &pad)?;
    let mut best: Option<(u32, u32, f32)> = None;
    for y in 0..h {
        for x in 0..w {
            let d = dt[((y + 1) * pw + x + 1) as usize];
            if d > 0.0 && best.is_none_or(|b| d > b.2) {
                best = Some((x, y, d));
            }
        }
    }
    Ok(best)
}

/// The next protocol click for prediction `pred` against truth `gt` (None if perfect).
pub fn next_click(pred: Option<&Mask>, gt: &Mask) -> Result<Option<Seed>, SegmentError> {
    let (w, h) = (gt.width(), gt.height());
    let Some(pred) = pred else {
        return Ok(farthest_interior(gt.data(), w, h)?.map(|(x, y, _)| Seed::pos(x, y)));
    };
    let fnm: Vec<u8> = gt.data().iter().zip(pred.data()).map(|(&g, &p)| g & (1 - p)).collect();
    let fpm: Vec<u8> = gt.data().iter().zip(pred.data()).map(|(&g, &p)| p & (1 - g)).collect();
    let a = farthest_interior(&fnm, w, h)?;
    let b = farthest_interior(&fpm, w, h)?;
    Ok(match (a, b) {
        (Some(a), Some(b)) if b.2 > a.2 => Some(Seed::neg(b.0, b.1)),
        (Some(a), _) => Some(Seed::pos(a.0, a.1)),
        (None, Some(b)) => Some(Seed::neg(b.0, b.1)),
        (None, None) => None,
    })
}

/// Run the protocol on one image.
pub fn eval_image(name: &str, img: &crate::Image, gt: &Mask, seg: &dyn Segmenter, cfg: &EvalConfig) -> Result<ImageResult, SegmentError> {
    let mut seeds: Vec<Seed> = Vec::new();
    let mut prev: Option<Mask> = None;
    let (mut ious, mut bfs) = (Vec::new(), Vec::new());
    let mut total_ms = 0.0;
    let mut area5 = 0.0;
    for k in 1..=cfg.max_clicks {
        let Some(c) = next_click(prev.as_ref(), gt)? else { break };
        seeds.push(c);
        let input = SegmentInput { image: img, seeds: &seeds, prev_mask: prev.as_ref(), roi: None, mode: cfg.mode };
        let t = Instant::now();
        let out = seg.segment(&input)?;
        total_ms += t.elapsed().as_secs_f64() * 1e3;
        ious.push(iou(&out.mask, gt));
        bfs.push(boundary_f(&out.mask, gt, cfg.bf_tol)?);
        if k <= 5 {
            area5 = area_ratio(&out.mask, gt);
        }
        prev = Some(out.mask);
        if k >= 5 && ious.last().is_some_and(|&v| v >= cfg.stop_iou) {
            break;
        }
    }
    let noc = |t: f64| ious.iter().position(|&v| v >= t).map_or(cfg.max_clicks, |i| i + 1);
    Ok(ImageResult {
        name: name.to_string(),
        noc85: noc(0.85),
        noc90: noc(0.90),
        area_ratio5: area5,
        ms_per_click: total_ms / ious.len().max(1) as f64,
        ious,
        bfs,
    })
}

/// Value of a per-click curve at click `k` (1-based), holding the last value.
fn at(v: &[f64], k: usize) -> f64 {
    v.get(k - 1).or(v.last()).copied().unwrap_or(0.0)
}

/// Evaluate `seg` on `dataset_dir` (with `images/` and `masks/`) in region mode.
pub fn run(dataset_dir: &Path, seg: &dyn Segmenter) -> Result<EvalReport, SegmentError> {
    run_with(dataset_dir, seg, &EvalConfig::default())
}

/// Evaluate with explicit settings.
pub fn run_with(dataset_dir: &Path, seg: &dyn Segmenter, cfg: &EvalConfig) -> Result<EvalReport, SegmentError> {
    let mut pairs = dataset_pairs(dataset_dir)?;
    if let Some(l) = cfg.limit {
        pairs.truncate(l);
    }
    let mut per = Vec::new();
    for (name, ip, mp) in &pairs {
        let img = load_image(ip)?;
        let gt = load_mask(mp)?;
        if gt.width() != img.width() || gt.height() != img.height() || gt.area() == 0 {
            tracing::warn!(%name, "skipping: mask size mismatch or empty mask");
            continue;
        }
        let r = eval_image(name, &img, &gt, seg, cfg)?;
        tracing::debug!(%name, noc90 = r.noc90, "evaluated");
        per.push(r);
    }
    let n = per.len().max(1) as f64;
    let mean = |f: &dyn Fn(&ImageResult) -> f64| per.iter().map(f).sum::<f64>() / n;
    let curve = |f: &dyn Fn(&ImageResult) -> &Vec<f64>| (1..=cfg.max_clicks).map(|k| per.iter().map(|r| at(f(r), k)).sum::<f64>() / n).collect::<Vec<_>>();
    let calls: usize = per.iter().map(|r| r.ious.len()).sum();
    let ms = per.iter().map(|r| r.ms_per_click * r.ious.len() as f64).sum::<f64>() / calls.max(1) as f64;
    Ok(EvalReport {
        backend: seg.name().to_string(),
        dataset: dataset_dir.display().to_string(),
        images: per.len(),
        noc85: mean(&|r| r.noc85 as f64),
        noc90: mean(&|r| r.noc90 as f64),
        miou5: mean(&|r| at(&r.ious, 5)),
        miou1: mean(&|r| at(&r.ious, 1)),
        area_ratio5: mean(&|r| r.area_ratio5),
        bf5: mean(&|r| at(&r.bfs, 5)),
        miou_curve: curve(&|r| &r.ious),
        bf_curve: curve(&|r| &r.bfs),
        ms_per_click: ms,
        config: cfg.clone(),
        per_image: per,
    })
}
