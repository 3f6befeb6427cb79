//! Coarse-to-fine boundary refinement for GrabCut.
//!
//! The global segmentation runs at a reduced working resolution (scale `s`, e.g.
//! 256 px for a 640 px image, `s = 0.4`); upsampling its mask leaves boundary errors
//! of about `1/(2s)` full-resolution pixels, which on a typical object costs
//! 2-3 points of IoU. Refinement re-solves the GrabCut energy (Rother et al. 2004,
//! Eq. 2-11: GMM colour unaries `U = -log p(z | α)` plus the contrast-sensitive
//! pairwise term `γ exp(-β ||z_m - z_n||²)`) at a higher resolution, but only in a
//! narrow band around the upsampled boundary: pixels deeper than `band` inside are
//! fixed foreground, pixels farther than `band` outside are fixed background, and
//! the colour models learned at low resolution are reused frozen
//! (`GC_EVAL_FREEZE_MODEL`), so only the band's unaries are evaluated and the
//! max-flow has little to do.

use opencv::core::{self, Mat, Point, Rect, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;

use crate::error::SegmentError;
use crate::types::{Roi, Seed};
use crate::work::{WorkImage, fill_small_holes, keep_components};

const BGD: u8 = imgproc::GC_BGD as u8;
const FGD: u8 = imgproc::GC_FGD as u8;
const PR_BGD: u8 = imgproc::GC_PR_BGD as u8;
const PR_FGD: u8 = imgproc::GC_PR_FGD as u8;

/// Frozen GrabCut colour models (OpenCV layout: 5 components x (weight, mean 3, cov 9)).
#[derive(Clone, Debug, PartialEq)]
pub struct Models {
    /// Background GMM, 65 doubles.
    pub bgd: Vec<f64>,
    /// Foreground GMM, 65 doubles.
    pub fgd: Vec<f64>,
}

impl Models {
    /// Copy OpenCV's 1x65 CV_64F model Mats.
    pub fn from_mats(bgd: &Mat, fgd: &Mat) -> Result<Option<Self>, SegmentError> {
        if bgd.empty() || fgd.empty() || bgd.typ() != core::CV_64FC1 || fgd.typ() != core::CV_64FC1 {
            return Ok(None);
        }
        Ok(Some(Self { bgd: bgd.data_typed::<f64>()?.to_vec(), fgd: fgd.data_typed::<f64>()?.to_vec() }))
    }
    /// As OpenCV Mats.
    pub fn to_mats(&self) -> Result<(Mat, Mat), SegmentError> {
        let mk = |v: &[f64]| -> Result<Mat, SegmentError> {
            let mut m = Mat::new_rows_cols_with_default(1, v.len() as i32, core::CV_64FC1, Scalar::all(0.0))?;
            m.data_typed_mut::<f64>()?.copy_from_slice(v);
            Ok(m)
        };
        Ok((mk(&self.bgd)?, mk(&self.fgd)?))
    }
}

/// Refine the low-resolution 0/1 map `low` (at `lo`'s resolution) on `hi` in a
/// band of `band` `hi`-pixels around its boundary; returns a 0/1 map at `hi`'s
/// resolution. Seeds are painted as definite labels with radius `seed_radius`
/// (`hi` pixels); outside `roi` is definite background.
#[allow(clippy::too_many_arguments)] // the two resolutions and their derived data, all needed
pub fn refine_band(
    lo: &WorkImage,
    low: &[u8],
    hi: &WorkImage,
    hi_mat: &Mat,
    seeds: &[Seed],
    seed_radius: f32,
    roi: Option<Roi>,
    models: &Models,
    band: i32,
) -> Result<Vec<u8>, SegmentError> {
    let (w, h) = (hi.w, hi.h);
    let v: Vec<u8> = low.iter().map(|&b| if b != 0 { 255 } else { 0 }).collect();
    let up = crate::cvutil::resize_gray(lo.w, lo.h, &v, w, h, imgproc::INTER_LINEAR)?;
    let bin: Vec<u8> = up.iter().map(|&b| if b >= 128 { 255 } else { 0 }).collect();
    let m = crate::cvutil::gray_to_mat(w, h, &bin)?;
    let k = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(2 * band + 1, 2 * band + 1),
        Point::new(-1, -1),
    )?;
    let (mut inner, mut outer) = (Mat::default(), Mat::default());
    let bv = imgproc::morphology_default_border_value()?;
    imgproc::erode(&m, &mut inner, &k, Point::new(-1, -1), 1, core::BORDER_CONSTANT, bv)?;
    imgproc::dilate(&m, &mut outer, &k, Point::new(-1, -1), 1, core::BORDER_CONSTANT, bv)?;
    let (inner, outer) = (inner.data_bytes()?, outer.data_bytes()?);
    let mut lab: Vec<u8> = (0..bin.len())
        .map(|i| {
            if inner[i] != 0 {
                FGD
            } else if outer[i] == 0 {
                BGD
            } else if bin[i] != 0 {
                PR_FGD
            } else {
                PR_BGD
            }
        })
        .collect();
    for s in seeds {
        let (x, y) = hi.seed_xy(s);
        crate::sizing::paint_seed(&mut lab, hi, x, y, seed_radius, if s.is_positive() { FGD } else { BGD });
    }
    if let Some(r) = roi {
        for y in 0..h {
            for x in 0..w {
                let fx = ((x as f64 + 0.5) / hi.scale) as u32;
                let fy = ((y as f64 + 0.5) / hi.scale) as u32;
                if !r.contains(fx, fy) {
                    lab[(y * w + x) as usize] = BGD;
                }
            }
        }
    }
    // Crop to the band's bounding box (+1 px so the pairwise term sees fixed neighbours).
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
    for y in 0..h {
        for x in 0..w {
            let l = lab[(y * w + x) as usize];
            if l == PR_FGD || l == PR_BGD {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    let mut out: Vec<u8> = lab.iter().map(|&l| u8::from(l == FGD || l == PR_FGD)).collect();
    if x0 <= x1 {
        let (x0, y0) = (x0.saturating_sub(1), y0.saturating_sub(1));
        let (x1, y1) = ((x1 + 1).min(w - 1), (y1 + 1).min(h - 1));
        let rc = Rect::new(x0 as i32, y0 as i32, (x1 - x0 + 1) as i32, (y1 - y0 + 1) as i32);
        let img = Mat::roi(hi_mat, rc)?.try_clone()?;
        let mut mk = Mat::new_rows_cols_with_default(rc.height, rc.width, core::CV_8UC1, Scalar::all(0.0))?;
        {
            let d = mk.data_bytes_mut()?;
            for yy in 0..rc.height as u32 {
                let src = ((yy + y0) * w + x0) as usize;
                let dst = (yy * rc.width as u32) as usize;
                d[dst..dst + rc.width as usize].copy_from_slice(&lab[src..src + rc.width as usize]);
            }
        }
        let (mut bgm, mut fgm) = models.to_mats()?;
        imgproc::grab_cut(&img, &mut mk, rc, &mut bgm, &mut fgm, 1, imgproc::GC_EVAL_FREEZE_MODEL)?;
        let d = mk.data_bytes()?;
        for yy in 0..rc.height as u32 {
            for xx in 0..rc.width as u32 {
                let v = d[(yy * rc.width as u32 + xx) as usize];
                out[((yy + y0) * w + xx + x0) as usize] = u8::from(v == FGD || v == PR_FGD);
            }
        }
    }
    let pos: Vec<(u32, u32)> = seeds.iter().filter(|s| s.is_positive()).map(|s| hi.seed_xy(s)).collect();
    keep_components(&mut out, w, h, &pos);
    fill_small_holes(&mut out, w, h, (w * h / 400) as usize);
    Ok(out)
}
