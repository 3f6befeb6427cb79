//! How far a click's region may grow, and seeds that do not cross edges.
//!
//! A geodesic labelling from one click against the image border (Bai & Sapiro
//! 2007) assigns every pixel to the nearer source. On a small defect seen from
//! far away, crossing the defect's edge once is cheaper than the texture on the
//! long way from the border, so the click wins most of the wall: one click gave
//! a mask over 93 % of the frame (issue 16). [`contrast_threshold`] sizes the
//! region instead from the click's neighbourhood: grow it in geodesic order
//! from the seeds and keep the size at which the region differs most from the
//! ring of pixels that would join it next (a Fisher-like contrast of mean Lab
//! colours) — the size at which the growth crosses the strongest edge around
//! the click.
//!
//! [`paint_seed`] paints a seed's disk only over pixels of the seed's own
//! colour, so a click near a boundary never makes the other side a hard label
//! (two interior clicks of the same defect gave IoU 0.98 and 0.35 before).

use crate::work::WorkImage;

/// Smallest region (pixels) a contrast candidate may have.
const MIN_PIXELS: usize = 9;
/// Candidate sizes grow by this factor.
const STEP: f64 = 1.12;
/// A candidate within this share of the best contrast counts as nearly as distinct.
const NEAR_BEST: f64 = 0.7;
/// Lab distance (OpenCV 8-bit Lab units) within which a seed's disk is painted.
pub const SEED_COLOUR_TOL: f32 = 24.0;

/// Running sums of Lab colour over a prefix of pixels.
#[derive(Clone, Copy, Default)]
struct Sums {
    n: f64,
    s: [f64; 3],
    s2: f64,
}

impl Sums {
    fn add(&mut self, c: &[f32; 3]) {
        self.n += 1.0;
        for (s, v) in self.s.iter_mut().zip(c) {
            *s += f64::from(*v);
        }
        self.s2 += c.iter().map(|v| f64::from(*v) * f64::from(*v)).sum::<f64>();
    }
    fn sub(&self, o: &Sums) -> Sums {
        Sums { n: self.n - o.n, s: std::array::from_fn(|k| self.s[k] - o.s[k]), s2: self.s2 - o.s2 }
    }
    fn mean(&self) -> [f64; 3] {
        let n = self.n.max(1.0);
        self.s.map(|v| v / n)
    }
    /// Total variance (trace of the covariance).
    fn var(&self) -> f64 {
        let m = self.mean();
        (self.s2 / self.n.max(1.0) - m.iter().map(|v| v * v).sum::<f64>()).max(0.0)
    }
}

/// Contrast between a region and the ring that would join it next.
fn contrast(inside: &Sums, ring: &Sums) -> f64 {
    let (a, b) = (inside.mean(), ring.mean());
    let d2: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum();
    d2 / (inside.var() + ring.var() + 4.0)
}

/// The geodesic distance up to which the region grown from the sources of `d`
/// (0 at the seeds) is most distinct from the pixels just beyond it; candidates
/// are limited to pixels with `allowed` set and to `max_pixels` pixels. Returns
/// `None` when fewer than [`MIN_PIXELS`] pixels are allowed. `keep_all_ratio`:
/// the whole allowed region is kept when its own contrast is at least this
/// fraction of the best one (so a clean object region is not cut into parts).
pub fn contrast_threshold(
    d: &[f32],
    lab: &[[f32; 3]],
    allowed: &[bool],
    max_pixels: usize,
    keep_all_ratio: f64,
    background: Option<&[bool]>,
) -> Option<f32> {
    // What the surroundings look like (e.g. the image border band): a cut whose
    // outer ring looks unlike them is inside the object, not at its edge.
    let bg = background.map(|b| {
        let mut s = Sums::default();
        for (i, _) in b.iter().enumerate().filter(|(_, v)| **v) {
            s.add(&lab[i]);
        }
        s
    });
    let mut order: Vec<usize> = (0..d.len()).filter(|&i| d[i].is_finite()).collect();
    order.sort_unstable_by(|&a, &b| d[a].total_cmp(&d[b]));
    // Prefix sums over the full geodesic order (the ring may leave the allowed set).
    let mut prefix = Vec::with_capacity(order.len() + 1);
    let mut acc = Sums::default();
    prefix.push(acc);
    for &i in &order {
        acc.add(&lab[i]);
        prefix.push(acc);
    }
    let total_allowed = order.iter().filter(|&&i| allowed[i]).count();
    if total_allowed < MIN_PIXELS {
        return None;
    }
    // Position in `order` of the k-th allowed pixel, for candidate sizes.
    let mut pos_of_allowed = Vec::with_capacity(total_allowed);
    for (p, &i) in order.iter().enumerate() {
        if allowed[i] {
            pos_of_allowed.push(p);
        }
    }
    let score_at = |p: usize| -> f64 {
        // Inside: order[..=p]; ring: the next half as many pixels (at least MIN_PIXELS).
        let k = p + 1;
        let ring = (k / 2).max(MIN_PIXELS).min(order.len() - k);
        if ring < 3 {
            return 0.0;
        }
        let r = prefix[k + ring].sub(&prefix[k]);
        let c = contrast(&prefix[k], &r);
        match &bg {
            Some(b) if b.n > 0.0 => c / (1.0 + contrast(&r, b)),
            _ => c,
        }
    };
    let limit = total_allowed.min(max_pixels.max(MIN_PIXELS));
    let mut scores = Vec::new();
    let mut k = MIN_PIXELS as f64;
    loop {
        let ki = (k as usize).min(limit);
        let p = pos_of_allowed[ki - 1];
        scores.push((p, score_at(p)));
        if ki >= limit {
            break;
        }
        k *= STEP;
    }
    let best = scores.iter().map(|s| s.1).fold(0.0f64, f64::max);
    let last = pos_of_allowed[total_allowed - 1];
    if total_allowed <= max_pixels && score_at(last) >= keep_all_ratio * best {
        return Some(d[order[last]]);
    }
    // The largest candidate nearly as distinct as the best: a textured defect's own
    // boundary wins over a uniform blob inside it; ties go to the larger region
    // (a uniform area has no edge to stop at).
    let p = scores.iter().rev().find(|s| s.1 >= NEAR_BEST * best).map_or(pos_of_allowed[limit - 1], |s| s.0);
    Some(d[order[p]])
}

/// Width (working pixels) of the inner and outer rings of [`boundary_contrast`].
const RING_PX: u32 = 2;

/// How distinct the colours just inside and just outside the boundary of the 0/1
/// map `m` (working resolution of `wi`) are: the Fisher-like contrast of the two
/// rings of [`RING_PX`]. 0 for an empty or full map.
pub fn boundary_contrast(m: &[u8], wi: &WorkImage) -> f64 {
    let set: Vec<bool> = m.iter().map(|&v| v != 0).collect();
    let unset: Vec<bool> = set.iter().map(|&v| !v).collect();
    let outer = within(&set, wi.w, wi.h, RING_PX);
    let inner = within(&unset, wi.w, wi.h, RING_PX);
    let (mut a, mut b) = (Sums::default(), Sums::default());
    for i in 0..set.len() {
        if set[i] && inner[i] {
            a.add(&wi.lab[i]);
        } else if !set[i] && outer[i] {
            b.add(&wi.lab[i]);
        }
    }
    if a.n < 1.0 || b.n < 1.0 { 0.0 } else { contrast(&a, &b) }
}

/// Pixels within chessboard distance `r` of a set pixel of `m` (a `w` x `h` grid).
pub fn within(m: &[bool], w: u32, h: u32, r: u32) -> Vec<bool> {
    let (w, h) = (w as usize, h as usize);
    let big = u32::MAX / 2;
    let mut d: Vec<u32> = m.iter().map(|&v| if v { 0 } else { big }).collect();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + 1);
            }
            if y > 0 {
                v = v.min(d[i - w] + 1);
                if x > 0 {
                    v = v.min(d[i - w - 1] + 1);
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1] + 1);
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
                v = v.min(d[i + 1] + 1);
            }
            if y + 1 < h {
                v = v.min(d[i + w] + 1);
                if x + 1 < w {
                    v = v.min(d[i + w + 1] + 1);
                }
                if x > 0 {
                    v = v.min(d[i + w - 1] + 1);
                }
            }
            d[i] = v;
        }
    }
    d.into_iter().map(|v| v <= r).collect()
}

/// Paints `value` into the disk of radius `r` around working pixel (cx, cy),
/// only over pixels whose Lab colour is within [`SEED_COLOUR_TOL`] of the
/// centre's (the centre pixel itself always).
pub fn paint_seed(map: &mut [u8], wi: &WorkImage, cx: u32, cy: u32, r: f32, value: u8) {
    let (w, h) = (wi.w, wi.h);
    let c = wi.lab[(cy * w + cx) as usize];
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f32 > r * r + 0.25 {
                continue;
            }
            let (x, y) = (cx as i64 + dx, cy as i64 + dy);
            if x < 0 || y < 0 || x >= i64::from(w) || y >= i64::from(h) {
                continue;
            }
            let i = (y as u32 * w + x as u32) as usize;
            let p = wi.lab[i];
            let d2: f32 = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum();
            if d2 <= SEED_COLOUR_TOL * SEED_COLOUR_TOL || (dx == 0 && dy == 0) {
                map[i] = value;
            }
        }
    }
}
