//! Reduced-resolution working copies of an image, cached across rounds by content hash.
//!
//! Interactive sessions send the same image every round; the downscaled BGR/Lab planes
//! (and superpixels, Hessian responses, encoder embeddings in other modules) are
//! computed once per image and reused.

use opencv::core::{self, Mat};
use opencv::imgproc;
use opencv::prelude::*;
use std::sync::{Arc, Mutex};

use crate::cvutil;
use crate::error::SegmentError;
use crate::types::{Image, Mask, Seed};

/// A downscaled copy of an image with derived planes.
#[derive(Debug)]
pub struct WorkImage {
    /// work = full * scale.
    pub scale: f64,
    /// Working width.
    pub w: u32,
    /// Working height.
    pub h: u32,
    /// Full-resolution width.
    pub full_w: u32,
    /// Full-resolution height.
    pub full_h: u32,
    /// Packed BGR8 at working resolution.
    pub bgr: Vec<u8>,
    /// CIE Lab (OpenCV 8-bit scaling, as f32) per pixel.
    pub lab: Vec<[f32; 3]>,
}

impl WorkImage {
    /// Build the working copy whose longest side is at most `max_side` (never upscales).
    pub fn build(img: &Image, max_side: u32) -> Result<Self, SegmentError> {
        let (fw, fh) = (img.width(), img.height());
        let long = fw.max(fh);
        let scale = if long > max_side { max_side as f64 / long as f64 } else { 1.0 };
        let w = ((fw as f64 * scale).round() as u32).max(1);
        let h = ((fh as f64 * scale).round() as u32).max(1);
        let full = cvutil::image_to_mat(img)?;
        let small = if (w, h) == (fw, fh) {
            full
        } else {
            let mut s = Mat::default();
            imgproc::resize(&full, &mut s, core::Size::new(w as i32, h as i32), 0.0, 0.0, imgproc::INTER_AREA)?;
            s
        };
        let mut labm = Mat::default();
        imgproc::cvt_color_def(&small, &mut labm, imgproc::COLOR_BGR2Lab)?;
        let lab = labm.data_bytes()?.chunks_exact(3).map(|c| [c[0] as f32, c[1] as f32, c[2] as f32]).collect();
        Ok(Self { scale, w, h, full_w: fw, full_h: fh, bgr: small.data_bytes()?.to_vec(), lab })
    }
    /// Working-resolution BGR as a new Mat.
    pub fn bgr_mat(&self) -> Result<Mat, SegmentError> {
        let img = Image::from_bgr(self.w, self.h, self.bgr.clone())?;
        cvutil::image_to_mat(&img)
    }
    /// Map a full-resolution seed into working pixel coordinates (clamped).
    pub fn seed_xy(&self, s: &Seed) -> (u32, u32) {
        let x = ((s.x as f64 + 0.5) * self.scale - 0.5).round().clamp(0.0, (self.w - 1) as f64) as u32;
        let y = ((s.y as f64 + 0.5) * self.scale - 0.5).round().clamp(0.0, (self.h - 1) as f64) as u32;
        (x, y)
    }
    /// Downscale a full-resolution mask to working resolution as soft 0..255 coverage.
    pub fn down_mask(&self, m: &Mask) -> Result<Vec<u8>, SegmentError> {
        cvutil::resize_gray(m.width(), m.height(), &m.to_u8_255(), self.w, self.h, imgproc::INTER_AREA)
    }
    /// Upscale a working-resolution 0/1 map to a full-resolution mask (bilinear + threshold).
    pub fn up_mask(&self, bin: &[u8]) -> Result<Mask, SegmentError> {
        let v: Vec<u8> = bin.iter().map(|&b| if b != 0 { 255 } else { 0 }).collect();
        let up = cvutil::resize_gray(self.w, self.h, &v, self.full_w, self.full_h, imgproc::INTER_LINEAR)?;
        Ok(Mask::from_binary_unchecked(self.full_w, self.full_h, up.into_iter().map(|b| u8::from(b >= 128)).collect()))
    }
}

/// Entries of a [`Cache`], most recently used last.
type Entries<T> = Mutex<Vec<((u64, u64), Arc<T>)>>;

/// A tiny LRU of per-image derived data keyed by (content hash, parameter).
#[derive(Debug)]
pub struct Cache<T> {
    cap: usize,
    items: Entries<T>,
}

impl<T> Cache<T> {
    /// Cache holding at most `cap` entries.
    pub fn new(cap: usize) -> Self {
        Self { cap: cap.max(1), items: Mutex::new(Vec::new()) }
    }
    /// The cached value for `key`, if any (marks it most recently used).
    pub fn get(&self, key: (u64, u64)) -> Option<Arc<T>> {
        let mut items = self.items.lock().ok()?;
        let i = items.iter().position(|(k, _)| *k == key)?;
        let it = items.remove(i);
        let v = it.1.clone();
        items.push(it);
        Some(v)
    }
    /// Insert (or replace) the value for `key`, evicting the least recently used.
    pub fn insert(&self, key: (u64, u64), value: T) {
        if let Ok(mut items) = self.items.lock() {
            items.retain(|(k, _)| *k != key);
            if items.len() >= self.cap {
                items.remove(0);
            }
            items.push((key, Arc::new(value)));
        }
    }
    /// Return the cached value for `key` or compute, insert and return it.
    pub fn get_or<F>(&self, key: (u64, u64), make: F) -> Result<Arc<T>, SegmentError>
    where
        F: FnOnce() -> Result<T, SegmentError>,
    {
        if let Ok(mut items) = self.items.lock()
            && let Some(i) = items.iter().position(|(k, _)| *k == key)
        {
            let it = items.remove(i);
            let v = it.1.clone();
            items.push(it);
            return Ok(v);
        }
        let v = Arc::new(make()?);
        if let Ok(mut items) = self.items.lock() {
            if items.len() >= self.cap {
                items.remove(0);
            }
            items.push((key, v.clone()));
        }
        Ok(v)
    }
}

/// Paint a filled disk of `value` into a w x h byte map.
pub fn paint_disk(map: &mut [u8], w: u32, h: u32, cx: u32, cy: u32, r: f32, value: u8) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f32 > r * r + 0.25 {
                continue;
            }
            let (x, y) = (cx as i64 + dx, cy as i64 + dy);
            if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                map[(y as u32 * w + x as u32) as usize] = value;
            }
        }
    }
}

/// Radius (full-resolution pixels) of the disk around every seed that a mask
/// always labels as the seed says: seeds are hard constraints.
pub const HARD_SEED_RADIUS_PX: f32 = 1.5;

/// Labels the seed pixel and its [`HARD_SEED_RADIUS_PX`] disk as each seed says,
/// in request order (a later seed wins where disks overlap).
pub fn impose_seeds(mask: &mut Mask, seeds: &[Seed]) {
    let (w, h) = (mask.width(), mask.height());
    for s in seeds {
        if s.x < w && s.y < h {
            paint_disk(mask.data_mut(), w, h, s.x, s.y, HARD_SEED_RADIUS_PX, u8::from(s.is_positive()));
        }
    }
}

/// Keep only the 8-connected components of `bin` (0/1) that contain one of `keep` points.
pub fn keep_components(bin: &mut [u8], w: u32, h: u32, keep: &[(u32, u32)]) {
    let n = bin.len();
    let mut mark = vec![false; n];
    let mut stack = Vec::new();
    for &(x, y) in keep {
        let i = (y * w + x) as usize;
        if i < n && bin[i] != 0 && !mark[i] {
            mark[i] = true;
            stack.push(i);
        }
    }
    let (wi, hi) = (w as i64, h as i64);
    while let Some(i) = stack.pop() {
        let (x, y) = ((i as i64) % wi, (i as i64) / wi);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= wi || ny >= hi {
                    continue;
                }
                let j = (ny * wi + nx) as usize;
                if bin[j] != 0 && !mark[j] {
                    mark[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    for (b, m) in bin.iter_mut().zip(mark) {
        if !m {
            *b = 0;
        }
    }
}

/// Fill background holes of `bin` not connected to the border and smaller than `max_area`.
pub fn fill_small_holes(bin: &mut [u8], w: u32, h: u32, max_area: usize) {
    let inv: Vec<u8> = bin.iter().map(|&b| 1 - b.min(1)).collect();
    let mut seen = vec![false; bin.len()];
    let (wi, hi) = (w as i64, h as i64);
    for start in 0..bin.len() {
        if inv[start] == 0 || seen[start] {
            continue;
        }
        let mut comp = vec![start];
        seen[start] = true;
        let mut k = 0;
        let mut border = false;
        while k < comp.len() {
            let i = comp[k];
            k += 1;
            let (x, y) = ((i as i64) % wi, (i as i64) / wi);
            if x == 0 || y == 0 || x == wi - 1 || y == hi - 1 {
                border = true;
            }
            for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= wi || ny >= hi {
                    continue;
                }
                let j = (ny * wi + nx) as usize;
                if inv[j] != 0 && !seen[j] {
                    seen[j] = true;
                    comp.push(j);
                }
            }
        }
        if !border && comp.len() <= max_area {
            for i in comp {
                bin[i] = 1;
            }
        }
    }
}
