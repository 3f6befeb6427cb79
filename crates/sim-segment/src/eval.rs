//! The standard click-protocol evaluator for interactive segmentation
//! (Xu et al. 2016 "Deep Interactive Object Selection"; as used by Sofiiuk et al. f-BRS 2020
//! and RITM 2022): the first click at the object's interior point farthest from its boundary;
//! each next click at the interior point farthest from the boundary of the largest error
//! region (8-connected components of the misses and of the false alarms; positive in a miss,
//! negative in a false alarm); every round sends all clicks so far plus the previous mask.

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use sim_measure::{Outside, distance_transform};

use crate::Segmenter;
use crate::cvutil::{load_image, load_mask};
use crate::error::SegmentError;
use crate::metrics::{area_ratio, boundary_f, iou};
use crate::types::{Mask, Mode, Seed, SegmentInput};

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
pub fn farthest_interior(region: &[u8], w: u32, h: u32) -> Option<(u32, u32, f32)> {
    let (pw, ph) = (w + 2, h + 2);
    let mut pad = vec![0u8; (pw * ph) as usize];
    for y in 0..h {
        for x in 0..w {
            pad[((y + 1) * pw + x + 1) as usize] = if region[(y * w + x) as usize] != 0 { 255 } else { 0 };
        }
    }
    let dt = distance_transform(pw as usize, ph as usize, |i| pad[i] != 0, Outside::Ignored);
    let mut best: Option<(u32, u32, f32)> = None;
    for y in 0..h {
        for x in 0..w {
            let d = dt[((y + 1) * pw + x + 1) as usize] as f32;
            if d > 0.0 && best.is_none_or(|b| d > b.2) {
                best = Some((x, y, d));
            }
        }
    }
    best
}

/// The largest 8-connected component of the non-zero pixels of `m` as a 0/1 map, with
/// its pixel count; None if `m` is all zero. Ties go to the component found first.
pub fn largest_component(m: &[u8], w: u32, h: u32) -> Option<(Vec<u8>, usize)> {
    let (w, h) = (w as i64, h as i64);
    let mut label = vec![0u32; m.len()];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..m.len() {
        if m[start] == 0 || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        stack.push(start);
        let mut size = 0usize;
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = (i as i64 % w, i as i64 / w);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                if m[j] != 0 && label[j] == 0 {
                    label[j] = next;
                    stack.push(j);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
    }
    (best_size > 0).then(|| (label.iter().map(|&l| u8::from(l == best)).collect(), best_size))
}

/// The next protocol click for prediction `pred` against truth `gt` (None if perfect):
/// the interior point farthest from the boundary of the largest error region, positive
/// in a miss, negative in a false alarm (a tie goes to the miss).
pub fn next_click(pred: Option<&Mask>, gt: &Mask) -> Result<Option<Seed>, SegmentError> {
    let (w, h) = (gt.width(), gt.height());
    let Some(pred) = pred else {
        return Ok(farthest_interior(gt.data(), w, h).map(|(x, y, _)| Seed::pos(x, y)));
    };
    let fnm: Vec<u8> = gt.data().iter().zip(pred.data()).map(|(&g, &p)| g & (1 - p)).collect();
    let fpm: Vec<u8> = gt.data().iter().zip(pred.data()).map(|(&g, &p)| p & (1 - g)).collect();
    let (region, positive) = match (largest_component(&fnm, w, h), largest_component(&fpm, w, h)) {
        (Some(a), Some(b)) if b.1 > a.1 => (b.0, false),
        (Some(a), _) => (a.0, true),
        (None, Some(b)) => (b.0, false),
        (None, None) => return Ok(None),
    };
    Ok(farthest_interior(&region, w, h).map(|(x, y, _)| if positive { Seed::pos(x, y) } else { Seed::neg(x, y) }))
}

/// Run the protocol on one image.
pub fn eval_image(
    name: &str,
    img: &crate::Image,
    gt: &Mask,
    seg: &dyn Segmenter,
    cfg: &EvalConfig,
) -> Result<ImageResult, SegmentError> {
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
        bfs.push(boundary_f(&out.mask, gt, cfg.bf_tol));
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
    let loaded = pairs
        .iter()
        .map(|(name, ip, mp)| -> Result<_, SegmentError> { Ok((name.clone(), load_image(ip)?, load_mask(mp)?)) });
    run_pairs(&dataset_dir.display().to_string(), loaded, seg, cfg)
}

/// Evaluate on in-memory (name, image, truth) triples, e.g. rendered views;
/// `dataset` names the set in the report.
pub fn run_pairs<I>(dataset: &str, pairs: I, seg: &dyn Segmenter, cfg: &EvalConfig) -> Result<EvalReport, SegmentError>
where
    I: IntoIterator<Item = Result<(String, crate::Image, Mask), SegmentError>>,
{
    let mut per = Vec::new();
    for p in pairs.into_iter().take(cfg.limit.unwrap_or(usize::MAX)) {
        let (name, img, gt) = p?;
        if gt.width() != img.width() || gt.height() != img.height() || gt.area() == 0 {
            tracing::warn!(%name, "skipping: mask size mismatch or empty mask");
            continue;
        }
        let r = eval_image(&name, &img, &gt, seg, cfg)?;
        tracing::debug!(%name, noc90 = r.noc90, "evaluated");
        per.push(r);
    }
    let n = per.len().max(1) as f64;
    let mean = |f: &dyn Fn(&ImageResult) -> f64| per.iter().map(f).sum::<f64>() / n;
    let curve = |f: &dyn Fn(&ImageResult) -> &Vec<f64>| {
        (1..=cfg.max_clicks).map(|k| per.iter().map(|r| at(f(r), k)).sum::<f64>() / n).collect::<Vec<_>>()
    };
    let calls: usize = per.iter().map(|r| r.ious.len()).sum();
    let ms = per.iter().map(|r| r.ms_per_click * r.ious.len() as f64).sum::<f64>() / calls.max(1) as f64;
    Ok(EvalReport {
        backend: seg.name().to_string(),
        dataset: dataset.to_string(),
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

#[cfg(test)]
mod click_tests {
    use super::*;

    #[test]
    fn next_click_targets_the_largest_error_region() {
        // Truth: a 20x20 square; the prediction misses its 3x3 corner (9 px, 2 px deep)
        // and adds a 2x30 false-alarm strip (60 px, 1 px deep): the click is negative, in the strip.
        let (w, h) = (60u32, 40u32);
        let mut gt = Mask::zeros(w, h);
        let mut pred = Mask::zeros(w, h);
        for y in 5..25 {
            for x in 5..25 {
                gt.data_mut()[(y * w + x) as usize] = 1;
                pred.data_mut()[(y * w + x) as usize] = u8::from(!(x < 8 && y < 8));
            }
        }
        for y in 5..35 {
            for x in 40..42 {
                pred.data_mut()[(y * w + x) as usize] = 1;
            }
        }
        let c = next_click(Some(&pred), &gt).expect("click").expect("not perfect");
        assert!(!c.is_positive() && (40..42).contains(&c.x), "{c:?}");
        assert_eq!(largest_component(&[1, 0, 1, 1], 4, 1).map(|r| r.1), Some(2));
        assert!(next_click(Some(&gt), &gt).expect("click").is_none());
    }
}
