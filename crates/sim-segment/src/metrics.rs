//! Mask metrics: IoU, area ratio and the boundary F-score with a pixel tolerance
//! (Csurka et al. 2013 "BF score"; the crack literature's tolerant precision/recall).

use sim_measure::{Outside, distance_transform};

use crate::types::Mask;

/// Intersection over union; 1.0 when both masks are empty.
pub fn iou(pred: &Mask, gt: &Mask) -> f64 {
    let (mut i, mut u) = (0u64, 0u64);
    for (&p, &g) in pred.data().iter().zip(gt.data()) {
        i += (p & g) as u64;
        u += (p | g) as u64;
    }
    if u == 0 { 1.0 } else { i as f64 / u as f64 }
}

/// Predicted area over true area (0 when the truth is empty).
pub fn area_ratio(pred: &Mask, gt: &Mask) -> f64 {
    let g = gt.area();
    if g == 0 { 0.0 } else { pred.area() as f64 / g as f64 }
}

/// Inner boundary pixels: object pixels with a 4-neighbour outside the object.
pub fn boundary_map(m: &Mask) -> Vec<u8> {
    let (w, h) = (m.width() as i64, m.height() as i64);
    let d = m.data();
    let mut b = vec![0u8; d.len()];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if d[i] == 0 {
                continue;
            }
            let out = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dy)| {
                let (nx, ny) = (x + dx, y + dy);
                nx >= 0 && ny >= 0 && nx < w && ny < h && d[(ny * w + nx) as usize] == 0
            });
            if out {
                b[i] = 1;
            }
        }
    }
    b
}

/// Boundary F-score with `tol` pixels tolerance; 1.0 when both boundaries are empty.
pub fn boundary_f(pred: &Mask, gt: &Mask, tol: f32) -> f64 {
    let (w, h) = (gt.width(), gt.height());
    let bp = boundary_map(pred);
    let bg = boundary_map(gt);
    let np = bp.iter().filter(|&&v| v != 0).count();
    let ng = bg.iter().filter(|&&v| v != 0).count();
    if np == 0 && ng == 0 {
        return 1.0;
    }
    if np == 0 || ng == 0 {
        return 0.0;
    }
    // Distance to the nearest boundary pixel: transform of the complement.
    let inv = |b: &[u8]| b.iter().map(|&v| if v != 0 { 0u8 } else { 255u8 }).collect::<Vec<u8>>();
    let dt = |b: &[u8]| distance_transform(w as usize, h as usize, |i| b[i] != 0, Outside::Ignored);
    let dg = dt(&inv(&bg));
    let dp = dt(&inv(&bp));
    // Compared as f32, as the tolerance is given.
    let prec = bp.iter().zip(&dg).filter(|(b, d)| **b != 0 && **d as f32 <= tol).count() as f64 / np as f64;
    let rec = bg.iter().zip(&dp).filter(|(b, d)| **b != 0 && **d as f32 <= tol).count() as f64 / ng as f64;
    if prec + rec == 0.0 { 0.0 } else { 2.0 * prec * rec / (prec + rec) }
}
