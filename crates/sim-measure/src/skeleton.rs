//! Binary-image operations for crack measurement: Zhang-Suen thinning,
//! the exact Euclidean distance transform (Felzenszwalb-Huttenlocher),
//! tracing of a skeleton into polylines and Douglas-Peucker simplification.

/// A binary mask, row-major, `true` = object.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<bool>,
}

impl Mask {
    /// All-background mask.
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![false; width * height] }
    }

    /// Pixel `(x, y)`; outside the image is background.
    pub fn get(&self, x: isize, y: isize) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.data[y as usize * self.width + x as usize]
    }

    /// Number of object pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }
}

/// Zhang-Suen thinning (Zhang & Suen 1984): two alternating sub-iterations
/// delete boundary pixels with 2..=6 object neighbours and exactly one 0→1
/// transition around them until nothing changes, leaving a one-pixel centreline.
pub fn zhang_suen(mask: &Mask) -> Mask {
    let mut m = mask.clone();
    let (w, h) = (m.width as isize, m.height as isize);
    let mut del = Vec::new();
    loop {
        let mut changed = false;
        for step in 0..2 {
            del.clear();
            for y in 0..h {
                for x in 0..w {
                    if !m.get(x, y) {
                        continue;
                    }
                    // P2..P9 clockwise from north.
                    let p = [
                        m.get(x, y - 1),
                        m.get(x + 1, y - 1),
                        m.get(x + 1, y),
                        m.get(x + 1, y + 1),
                        m.get(x, y + 1),
                        m.get(x - 1, y + 1),
                        m.get(x - 1, y),
                        m.get(x - 1, y - 1),
                    ];
                    let b = p.iter().filter(|&&v| v).count();
                    let a = (0..8).filter(|&i| !p[i] && p[(i + 1) % 8]).count();
                    let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                    // Zhang & Suen's conditions (c), (d): P2·P4·P6 = 0 and P4·P6·P8 = 0
                    // (first sub-iteration), P2·P4·P8 = 0 and P2·P6·P8 = 0 (second).
                    let zero = |a: bool, b: bool, c: bool| !(a && b && c);
                    let cond = if step == 0 {
                        zero(p2, p4, p6) && zero(p4, p6, p8)
                    } else {
                        zero(p2, p4, p8) && zero(p2, p6, p8)
                    };
                    if (2..=6).contains(&b) && a == 1 && cond {
                        del.push(y as usize * m.width + x as usize);
                    }
                }
            }
            for &i in &del {
                m.data[i] = false;
            }
            changed |= !del.is_empty();
        }
        if !changed {
            return m;
        }
    }
}

/// 1D squared distance transform of sampled function `f` (lower envelope of parabolas).
fn edt_1d(f: &[f64], out: &mut [f64]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates everywhere.
                v[0] = q;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

/// What lies beyond the image edge, for [`distance_transform`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outside {
    /// Background: no distance exceeds the distance to the edge (a crack cut
    /// by the image edge ends there).
    Background,
    /// Unknown: distances are to the nearest background pixel inside the image
    /// only (OpenCV's `distanceTransform`); where the image has no background
    /// at all the distances are huge (about 10⁶ px).
    Ignored,
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012, two
/// passes of 1D lower envelopes): the distance (pixels) from every object
/// pixel's centre to the nearest background pixel centre of a `width` x
/// `height` row-major image where `object(i)` says whether pixel `i` is object;
/// background pixels get 0. Squared distances are exact integers in `f64`, so
/// every value is the correctly rounded `sqrt` of an integer. The one distance
/// transform of the workspace (crack widths here, click simulation and the
/// boundary F-score of `sim-segment`).
pub fn distance_transform(width: usize, height: usize, object: impl Fn(usize) -> bool, outside: Outside) -> Vec<f64> {
    let (w, h) = (width, height);
    const BIG: f64 = 1e12; // > any squared distance in a 10⁵-px image, small enough to keep q² exact
    let border = |k: usize, n: usize| match outside {
        Outside::Background => {
            let b = ((k + 1).min(n - k)) as f64;
            b * b
        }
        Outside::Ignored => f64::INFINITY,
    };
    let mut g = vec![0.0; w * h];
    let mut col = vec![0.0; h];
    let mut out = vec![0.0; h.max(w)];
    for x in 0..w {
        for (y, c) in col.iter_mut().enumerate() {
            *c = if object(y * w + x) { BIG } else { 0.0 };
        }
        edt_1d(&col, &mut out[..h]);
        for y in 0..h {
            g[y * w + x] = out[y].min(border(y, h));
        }
    }
    let mut row = vec![0.0; w];
    for y in 0..h {
        row.copy_from_slice(&g[y * w..(y + 1) * w]);
        edt_1d(&row, &mut out[..w]);
        for x in 0..w {
            g[y * w + x] = out[x].min(border(x, w)).sqrt();
        }
    }
    g
}

/// Skeleton neighbours of pixel `i`: the 4-neighbours, plus a diagonal
/// neighbour only when neither pixel of its "elbow" is set (so staircases are
/// not counted twice as both the diagonal and the two orthogonal steps).
pub fn neighbours(s: &Mask, i: usize) -> Vec<usize> {
    let (x, y) = ((i % s.width) as isize, (i / s.width) as isize);
    let idx = |x: isize, y: isize| y as usize * s.width + x as usize;
    let mut out = Vec::with_capacity(4);
    for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
        if s.get(x + dx, y + dy) {
            out.push(idx(x + dx, y + dy));
        }
    }
    for (dx, dy) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
        if s.get(x + dx, y + dy) && !s.get(x + dx, y) && !s.get(x, y + dy) {
            out.push(idx(x + dx, y + dy));
        }
    }
    out
}

/// A traced skeleton branch: pixel indices in order and the degree of its ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    pub pixels: Vec<usize>,
    pub end_degrees: [usize; 2],
}

/// Splits a skeleton into branches between end points / junctions (pixels of
/// degree ≠ 2); closed loops become one branch; isolated pixels a 1-pixel branch.
pub fn trace(s: &Mask) -> Vec<Branch> {
    use std::collections::HashSet;
    let on: Vec<usize> = (0..s.data.len()).filter(|&i| s.data[i]).collect();
    let nb: std::collections::HashMap<usize, Vec<usize>> = on.iter().map(|&i| (i, neighbours(s, i))).collect();
    let deg = |i: usize| nb.get(&i).map_or(0, Vec::len);
    let key = |a: usize, b: usize| (a.min(b), a.max(b));
    let mut seen: HashSet<(usize, usize)> = HashSet::new();
    let mut out = Vec::new();
    let walk = |start: usize, first: usize, seen: &mut HashSet<(usize, usize)>| -> Branch {
        let mut path = vec![start, first];
        seen.insert(key(start, first));
        let (mut prev, mut cur) = (start, first);
        while deg(cur) == 2 {
            let Some(&next) = nb[&cur].iter().find(|&&n| n != prev) else { break };
            if !seen.insert(key(cur, next)) {
                break;
            }
            path.push(next);
            prev = cur;
            cur = next;
        }
        Branch { end_degrees: [deg(start), deg(cur)], pixels: path }
    };
    for &i in &on {
        match deg(i) {
            0 => out.push(Branch { pixels: vec![i], end_degrees: [0, 0] }),
            2 => {}
            _ => {
                for &j in &nb[&i] {
                    if !seen.contains(&key(i, j)) {
                        out.push(walk(i, j, &mut seen));
                    }
                }
            }
        }
    }
    for &i in &on {
        if deg(i) == 2
            && let Some(&j) = nb[&i].iter().find(|&&j| !seen.contains(&key(i, j)))
        {
            out.push(walk(i, j, &mut seen));
        }
    }
    out
}

/// Douglas-Peucker simplification of a pixel polyline (indices into `pts`
/// that are kept, first and last always).
pub fn douglas_peucker(pts: &[(f64, f64)], tol: f64) -> Vec<usize> {
    if pts.len() <= 2 {
        return (0..pts.len()).collect();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0usize, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (ax, ay) = pts[a];
        let (bx, by) = pts[b];
        let (dx, dy) = (bx - ax, by - ay);
        let len = dx.hypot(dy);
        let mut best = (0.0, a);
        for (k, &(px, py)) in pts.iter().enumerate().take(b).skip(a + 1) {
            let d = if len > 0.0 { ((px - ax) * dy - (py - ay) * dx).abs() / len } else { (px - ax).hypot(py - ay) };
            if d > best.0 {
                best = (d, k);
            }
        }
        if best.0 > tol {
            keep[best.1] = true;
            stack.push((a, best.1));
            stack.push((best.1, b));
        }
    }
    (0..pts.len()).filter(|&i| keep[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bar(w: usize, h: usize, x0: usize, x1: usize, y0: usize, y1: usize) -> Mask {
        let mut m = Mask::new(w, h);
        for y in y0..y1 {
            for x in x0..x1 {
                m.data[y * w + x] = true;
            }
        }
        m
    }

    #[test]
    fn thinning_a_bar_leaves_one_branch() {
        let m = bar(60, 20, 5, 55, 8, 13); // 50 x 5 px
        let s = zhang_suen(&m);
        let b = trace(&s);
        let longest = b.iter().map(|b| b.pixels.len()).max().unwrap_or(0);
        assert!(longest >= 40, "centreline of {longest} px");
        assert!(s.count() < 70);
    }

    #[test]
    fn distance_transform_is_exact() {
        let m = bar(20, 20, 5, 15, 5, 15);
        let d = distance_transform(20, 20, |i| m.data[i], Outside::Background);
        assert_eq!(d[0], 0.0);
        assert!((d[5 * 20 + 5] - 1.0).abs() < 1e-12);
        assert!((d[9 * 20 + 9] - 5.0).abs() < 1e-12);
        let full = bar(5, 5, 0, 5, 0, 5);
        let d = distance_transform(5, 5, |i| full.data[i], Outside::Background);
        assert!((d[2 * 5 + 2] - 3.0).abs() < 1e-12, "border counts as background");
        let inner = bar(5, 5, 0, 5, 0, 4); // background only in the last row
        let d = distance_transform(5, 5, |i| inner.data[i], Outside::Ignored);
        assert!((d[0] - 4.0).abs() < 1e-12, "the edge is not background");
        assert_eq!(d[4 * 5 + 2], 0.0);
    }

    #[test]
    fn dp_keeps_ends_of_a_line() {
        let pts: Vec<(f64, f64)> = (0..10).map(|i| (f64::from(i), 0.5 * f64::from(i))).collect();
        assert_eq!(douglas_peucker(&pts, 1.0), vec![0, 9]);
    }
}
