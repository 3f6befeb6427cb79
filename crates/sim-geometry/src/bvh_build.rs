//! Binned SAH construction of [`Bvh`] (Wald 2007): 16 bins per axis over the
//! centroid bounds, surface-area cost `C_trav * A + C_isect * (n_L A_L + n_R A_R)`,
//! leaves of at most [`MAX_LEAF`] triangles (SAH may stop earlier).

#![allow(clippy::needless_range_loop)] // per-axis index loops mirror the math

use crate::bvh::{Bvh, MAX_DEPTH, Node, NodePair, TriData};
use crate::mesh::TriMesh;

const BINS: usize = 16;
/// Largest leaf the SAH may choose; bigger ranges are always split.
const MAX_LEAF: usize = 8;
/// Relative cost of one node traversal vs one triangle test.
const C_TRAV: f32 = 3.0;

#[derive(Clone, Copy)]
struct Aabb {
    min: [f32; 3],
    max: [f32; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb { min: [f32::INFINITY; 3], max: [f32::NEG_INFINITY; 3] };

    #[inline]
    fn grow(&mut self, o: &Aabb) {
        for a in 0..3 {
            self.min[a] = self.min[a].min(o.min[a]);
            self.max[a] = self.max[a].max(o.max[a]);
        }
    }

    #[inline]
    fn grow_point(&mut self, p: &[f32; 3]) {
        for a in 0..3 {
            self.min[a] = self.min[a].min(p[a]);
            self.max[a] = self.max[a].max(p[a]);
        }
    }

    /// Half surface area (constant factor irrelevant for SAH); 0 for empty boxes.
    #[inline]
    fn half_area(&self) -> f32 {
        let d = [self.max[0] - self.min[0], self.max[1] - self.min[1], self.max[2] - self.min[2]];
        if d[0] < 0.0 {
            return 0.0;
        }
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    }
}

/// Build-time primitive: conservative f32 bounds, centroid, original id (40 bytes).
#[derive(Clone, Copy)]
struct Prim {
    bb: Aabb,
    c: [f32; 3],
    id: u32,
}

/// Rounds an f64 down / up to the nearest f32 so boxes stay conservative.
fn f32_down(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x { f.next_down() } else { f }
}
fn f32_up(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x { f.next_up() } else { f }
}

pub(crate) fn build(mesh: TriMesh) -> Bvh {
    let mut prims: Vec<Prim> = Vec::with_capacity(mesh.triangles.len());
    for i in 0..mesh.triangles.len() {
        let Some(tri) = mesh.triangle(i) else { continue };
        if !tri.iter().all(|p| p.iter().all(|c| c.is_finite())) {
            continue;
        }
        let mut bb = Aabb::EMPTY;
        for p in &tri {
            for a in 0..3 {
                bb.min[a] = bb.min[a].min(f32_down(p[a]));
                bb.max[a] = bb.max[a].max(f32_up(p[a]));
            }
        }
        let c = [0.5 * (bb.min[0] + bb.max[0]), 0.5 * (bb.min[1] + bb.max[1]), 0.5 * (bb.min[2] + bb.max[2])];
        prims.push(Prim { bb, c, id: i as u32 });
    }

    let mut nodes: Vec<Node> = Vec::with_capacity((2 * prims.len() / 3).max(1));
    if prims.is_empty() {
        return Bvh { pairs: Vec::new(), node_count: 0, tris: Vec::new(), ids: Vec::new(), mesh };
    }
    // Root plus a padding slot so every sibling pair starts at an even index.
    nodes.push(Node::default());
    nodes.push(Node::default());
    // (node index, start, end, depth)
    let mut work: Vec<(usize, usize, usize, usize)> = vec![(0, 0, prims.len(), 0)];
    while let Some((ni, start, end, depth)) = work.pop() {
        let range = &mut prims[start..end];
        let mut bb = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for p in range.iter() {
            bb.grow(&p.bb);
            cb.grow_point(&p.c);
        }
        let n = end - start;
        let make_leaf = |nodes: &mut Vec<Node>| {
            nodes[ni] = Node { min: bb.min, first: start as u32, max: bb.max, count: n as u32 };
        };
        if n <= 2 || depth >= MAX_DEPTH {
            make_leaf(&mut nodes);
            continue;
        }
        let mid = match find_split(range, &bb, &cb) {
            Some((axis, k, cost)) => {
                let leaf_cost = n as f32 * bb.half_area();
                if cost >= leaf_cost && n <= MAX_LEAF {
                    make_leaf(&mut nodes);
                    continue;
                }
                let scale = BINS as f32 / (cb.max[axis] - cb.min[axis]);
                let lo = cb.min[axis];
                let m = partition(range, |p| bin_of(p.c[axis], lo, scale) < k);
                if m == 0 || m == n { n / 2 } else { m }
            }
            None => {
                if n <= MAX_LEAF {
                    make_leaf(&mut nodes);
                    continue;
                }
                // All centroids coincide on the binned axes: object-median split.
                n / 2
            }
        };
        let left = nodes.len();
        nodes.push(Node::default());
        nodes.push(Node::default());
        nodes[ni] = Node { min: bb.min, first: left as u32, max: bb.max, count: 0 };
        work.push((left + 1, start + mid, end, depth + 1));
        work.push((left, start, start + mid, depth + 1));
    }
    let node_count = nodes.len() - 1;
    let pairs: Vec<NodePair> =
        nodes.chunks(2).map(|c| NodePair([c[0], c.get(1).copied().unwrap_or_default()])).collect();
    drop(nodes);

    let mut tris = Vec::with_capacity(prims.len());
    let mut ids = Vec::with_capacity(prims.len());
    for p in &prims {
        if let Some([a, b, c]) = mesh.triangle(p.id as usize) {
            tris.push(TriData { v0: a.coords, e1: b - a, e2: c - a });
            ids.push(p.id);
        }
    }
    Bvh { pairs, node_count, tris, ids, mesh }
}

#[inline(always)]
fn bin_of(c: f32, lo: f32, scale: f32) -> usize {
    (((c - lo) * scale) as usize).min(BINS - 1)
}

/// Best `(axis, first bin of the right side, SAH cost)` or `None` if no axis has extent.
fn find_split(range: &[Prim], bb: &Aabb, cb: &Aabb) -> Option<(usize, usize, f32)> {
    let mut counts = [[0u32; BINS]; 3];
    let mut boxes = [[Aabb::EMPTY; BINS]; 3];
    let mut scale = [0.0f32; 3];
    let mut active = [false; 3];
    for a in 0..3 {
        let ext = cb.max[a] - cb.min[a];
        if ext > 0.0 && ext.is_finite() {
            scale[a] = BINS as f32 / ext;
            active[a] = true;
        }
    }
    if !active.iter().any(|&x| x) {
        return None;
    }
    for p in range {
        for a in 0..3 {
            if active[a] {
                let b = bin_of(p.c[a], cb.min[a], scale[a]);
                counts[a][b] += 1;
                boxes[a][b].grow(&p.bb);
            }
        }
    }
    let mut best: Option<(usize, usize, f32)> = None;
    for a in 0..3 {
        if !active[a] {
            continue;
        }
        let mut right_area = [0.0f32; BINS];
        let mut right_n = [0u32; BINS];
        let (mut acc, mut an) = (Aabb::EMPTY, 0u32);
        for b in (1..BINS).rev() {
            acc.grow(&boxes[a][b]);
            an += counts[a][b];
            right_area[b] = acc.half_area();
            right_n[b] = an;
        }
        let (mut lacc, mut ln) = (Aabb::EMPTY, 0u32);
        for k in 1..BINS {
            lacc.grow(&boxes[a][k - 1]);
            ln += counts[a][k - 1];
            if ln == 0 || right_n[k] == 0 {
                continue;
            }
            let cost = C_TRAV * bb.half_area() + ln as f32 * lacc.half_area() + right_n[k] as f32 * right_area[k];
            if best.is_none_or(|(_, _, c)| cost < c) {
                best = Some((a, k, cost));
            }
        }
    }
    best
}

/// In-place partition; returns the number of elements satisfying `pred` (moved to the front).
fn partition(v: &mut [Prim], pred: impl Fn(&Prim) -> bool) -> usize {
    let mut i = 0;
    let mut j = v.len();
    while i < j {
        if pred(&v[i]) {
            i += 1;
        } else {
            j -= 1;
            v.swap(i, j);
        }
    }
    i
}
