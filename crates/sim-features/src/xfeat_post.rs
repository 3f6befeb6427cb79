//! XFeat post-processing (Potje et al., "XFeat: Accelerated Features for
//! Lightweight Image Matching", CVPR 2024; reference `xfeat.py`
//! `detectAndCompute`): softmax over the 65 keypoint logits, drop the
//! dustbin, pixel-shuffle the 64 cells of each 8x8 block into a full
//! resolution heatmap, 5x5 non-maximum suppression above a threshold, score =
//! heatmap x bilinear reliability, top-k, bilinear descriptor sampling with
//! `grid_sample(align_corners=False)` semantics and L2 normalisation.

/// Raw network outputs for one image (NCHW, batch 1).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawOutputs<'a> {
    /// `dim x hc x wc` descriptors.
    pub desc: &'a [f32],
    /// Descriptor dimension (64).
    pub dim: usize,
    /// `65 x hc x wc` keypoint logits.
    pub logits: &'a [f32],
    /// `hc x wc` reliability.
    pub reliability: &'a [f32],
    /// Coarse grid height (input / 8).
    pub hc: usize,
    /// Coarse grid width.
    pub wc: usize,
}

/// A detected keypoint in network-input pixels with its score and descriptor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Detection {
    pub x: f32,
    pub y: f32,
    pub score: f32,
    pub desc: Vec<f32>,
}

/// Full-resolution heatmap `(8 hc) x (8 wc)`, row-major.
pub(crate) fn heatmap(raw: &RawOutputs<'_>) -> Vec<f32> {
    let (hc, wc) = (raw.hc, raw.wc);
    let plane = hc * wc;
    let w = wc * 8;
    let mut heat = vec![0f32; plane * 64];
    let mut p = [0f32; 65];
    for y in 0..hc {
        for x in 0..wc {
            let at = y * wc + x;
            let mut m = f32::NEG_INFINITY;
            for (c, v) in p.iter_mut().enumerate() {
                *v = raw.logits[c * plane + at];
                m = m.max(*v);
            }
            let mut s = 0.0;
            p.iter_mut().for_each(|v| {
                *v = (*v - m).exp();
                s += *v;
            });
            for (c, &pc) in p.iter().take(64).enumerate() {
                let (dy, dx) = (c / 8, c % 8);
                heat[(y * 8 + dy) * w + x * 8 + dx] = pc / s;
            }
        }
    }
    heat
}

/// Bilinear sample of channel plane `plane` (`hc x wc`) at full-res pixel
/// `(x, y)` of an image `w x h`, zero padding like `grid_sample`.
fn bilinear(plane: &[f32], hc: usize, wc: usize, x: f32, y: f32, w: usize, h: usize) -> f32 {
    let fx = x * wc as f32 / (w as f32 - 1.0) - 0.5;
    let fy = y * hc as f32 / (h as f32 - 1.0) - 0.5;
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let get = |xi: f32, yi: f32| {
        if xi < 0.0 || yi < 0.0 || xi >= wc as f32 || yi >= hc as f32 {
            0.0
        } else {
            plane[yi as usize * wc + xi as usize]
        }
    };
    (1.0 - ay) * ((1.0 - ax) * get(x0, y0) + ax * get(x0 + 1.0, y0))
        + ay * ((1.0 - ax) * get(x0, y0 + 1.0) + ax * get(x0 + 1.0, y0 + 1.0))
}

/// Detections inside `valid_w x valid_h` (the un-padded part), best first, at most `top_k`.
pub(crate) fn detect(
    raw: &RawOutputs<'_>,
    threshold: f32,
    top_k: usize,
    valid_w: usize,
    valid_h: usize,
) -> Vec<Detection> {
    let (h, w) = (raw.hc * 8, raw.wc * 8);
    let heat = heatmap(raw);
    const R: usize = 2; // 5x5 window
    let mut cands = Vec::new();
    for y in 0..h.min(valid_h) {
        for x in 0..w.min(valid_w) {
            let v = heat[y * w + x];
            if v <= threshold {
                continue;
            }
            let is_max = (y.saturating_sub(R)..(y + R + 1).min(h))
                .all(|yy| (x.saturating_sub(R)..(x + R + 1).min(w)).all(|xx| heat[yy * w + xx] <= v));
            if !is_max {
                continue;
            }
            let (xf, yf) = (x as f32, y as f32);
            let rel = bilinear(raw.reliability, raw.hc, raw.wc, xf, yf, w, h);
            cands.push((v * rel, x, y));
        }
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    cands.truncate(top_k);
    // Per-pixel L2-normalised descriptor planes (F.normalize(M1, dim=1)).
    let plane = raw.hc * raw.wc;
    let mut norms = vec![0f32; plane];
    for c in 0..raw.dim {
        norms.iter_mut().zip(&raw.desc[c * plane..(c + 1) * plane]).for_each(|(n, v)| *n += v * v);
    }
    norms.iter_mut().for_each(|n| *n = if *n > 0.0 { 1.0 / n.sqrt() } else { 0.0 });
    let normed: Vec<f32> = raw.desc.iter().enumerate().map(|(i, v)| v * norms[i % plane]).collect();
    cands
        .into_iter()
        .map(|(score, x, y)| {
            let (xf, yf) = (x as f32, y as f32);
            let mut desc: Vec<f32> = (0..raw.dim)
                .map(|c| bilinear(&normed[c * plane..(c + 1) * plane], raw.hc, raw.wc, xf, yf, w, h))
                .collect();
            crate::vlad::normalize(&mut desc);
            Detection { x: xf, y: yf, score, desc }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_shuffle_places_cells() {
        let (hc, wc) = (2, 2);
        let plane = hc * wc;
        let mut logits = vec![0f32; 65 * plane];
        // Cell (y=1, x=0), channel 8*3+5 -> pixel (row 8+3, col 0+5).
        logits[(8 * 3 + 5) * plane + wc] = 20.0;
        let desc = vec![1f32; 4 * plane];
        let rel = vec![1f32; plane];
        let raw = RawOutputs { desc: &desc, dim: 4, logits: &logits, reliability: &rel, hc, wc };
        let heat = heatmap(&raw);
        let (i, _) = heat.iter().enumerate().fold((0, 0f32), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        assert_eq!((i / 16, i % 16), (11, 5));
        let det = detect(&raw, 0.05, 10, 16, 16);
        assert_eq!(det.len(), 1);
        assert_eq!((det[0].x, det[0].y), (5.0, 11.0));
        assert!((det[0].desc.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-5);
    }
}
