//! Spatial index over a point cloud for ray picking (thesis §5.4: a VR user's
//! annotation ray on a panorama selects the map point nearest to the ray).
//!
//! The index is a bounding-box tree (k-d style median splits on the longest
//! axis, leaves of ≤ 16 points). A ray query visits nodes whose box, inflated by
//! the tolerance, the ray enters before the best hit so far: any point within
//! `tol` of the ray at along-ray distance `s` makes the ray pass through the
//! inflated box no later than `s`, so pruning on the entry distance is exact.

use nalgebra::{Point3, Vector3};

use crate::bvh::Ray;

const LEAF: usize = 16;

#[derive(Debug, Clone, Copy)]
struct PNode {
    min: [f64; 3],
    max: [f64; 3],
    /// Interior: index of the left child (right = left + 1). Leaf: first point slot.
    first: u32,
    /// 0 for interior nodes, otherwise number of points.
    count: u32,
}

/// Result of a ray pick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayPick {
    /// Index of the point in the original slice.
    pub index: usize,
    /// Distance along the (normalised) ray to the foot of the perpendicular, m (≥ 0).
    pub along: f64,
    /// Perpendicular distance from the point to the ray, m (≤ tolerance).
    pub perpendicular: f64,
}

/// Immutable spatial index over points (copied in, ~64 B/point incl. tree).
#[derive(Debug, Clone)]
pub struct PointIndex {
    nodes: Vec<PNode>,
    points: Vec<Point3<f64>>,
    ids: Vec<u32>,
}

impl PointIndex {
    /// Builds the index. Non-finite points are ignored (never returned).
    pub fn build(points: &[Point3<f64>]) -> Self {
        let mut items: Vec<(Point3<f64>, u32)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
            .map(|(i, p)| (*p, i as u32))
            .collect();
        let mut nodes = Vec::with_capacity(2 * items.len() / LEAF + 1);
        if !items.is_empty() {
            nodes.push(PNode { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 });
            let mut work = vec![(0usize, 0usize, items.len())];
            while let Some((ni, s, e)) = work.pop() {
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for (p, _) in &items[s..e] {
                    for a in 0..3 {
                        lo[a] = lo[a].min(p[a]);
                        hi[a] = hi[a].max(p[a]);
                    }
                }
                if e - s <= LEAF {
                    nodes[ni] = PNode { min: lo, max: hi, first: s as u32, count: (e - s) as u32 };
                    continue;
                }
                let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
                let axis = (0..3).max_by(|&a, &b| ext[a].total_cmp(&ext[b])).unwrap_or(0);
                let mid = (e - s) / 2;
                items[s..e].select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
                let left = nodes.len();
                nodes.push(PNode { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 });
                nodes.push(PNode { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 });
                nodes[ni] = PNode { min: lo, max: hi, first: left as u32, count: 0 };
                work.push((left, s, s + mid));
                work.push((left + 1, s + mid, e));
            }
        }
        let (points, ids) = items.into_iter().unzip();
        Self { nodes, points, ids }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True if no points are indexed.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Among points in front of the ray origin whose perpendicular distance to
    /// the ray is ≤ `tolerance_m`, returns the one nearest along the ray
    /// (ties: smaller perpendicular distance, then smaller index) as
    /// `(index, distance_along_ray, distance_to_ray)` in metres. `None` for a
    /// zero/non-finite direction or if no point qualifies.
    pub fn closest_point_to_ray(&self, ray: &Ray, tolerance_m: f64) -> Option<(usize, f64, f64)> {
        let n = ray.dir.norm();
        if n <= 0.0 || !n.is_finite() || self.nodes.is_empty() || tolerance_m.is_nan() || tolerance_m < 0.0 {
            return None;
        }
        let d = ray.dir / n;
        let inv = Vector3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let o = ray.origin;
        let entry = |nd: &PNode, best: f64| -> Option<f64> {
            let (mut t0, mut t1) = (0.0f64, best);
            for a in 0..3 {
                let ta = (nd.min[a] - tolerance_m - o[a]) * inv[a];
                let tb = (nd.max[a] + tolerance_m - o[a]) * inv[a];
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            (t0 <= t1).then_some(t0)
        };
        let mut best: Option<(f64, f64, u32)> = None; // (along, perp, id)
        let mut stack: Vec<(u32, f64)> = vec![(0, 0.0)];
        while let Some((ni, t_entry)) = stack.pop() {
            let bound = best.map_or(f64::INFINITY, |b| b.0);
            if t_entry > bound {
                continue;
            }
            let nd = &self.nodes[ni as usize];
            if nd.count > 0 {
                let s = nd.first as usize;
                for k in s..s + nd.count as usize {
                    let Some((along, perp)) = along_perp(&self.points[k], &o, &d, tolerance_m) else { continue };
                    let cand = (along, perp, self.ids[k]);
                    if best.is_none_or(|b| better(&cand, &b)) {
                        best = Some(cand);
                    }
                }
            } else {
                let bound = best.map_or(f64::INFINITY, |b| b.0);
                let l = entry(&self.nodes[nd.first as usize], bound);
                let r = entry(&self.nodes[nd.first as usize + 1], bound);
                // Push the farther child first so the nearer one is processed first.
                match (l, r) {
                    (Some(tl), Some(tr)) if tl <= tr => {
                        stack.push((nd.first + 1, tr));
                        stack.push((nd.first, tl));
                    }
                    (Some(tl), Some(tr)) => {
                        stack.push((nd.first, tl));
                        stack.push((nd.first + 1, tr));
                    }
                    (Some(tl), None) => stack.push((nd.first, tl)),
                    (None, Some(tr)) => stack.push((nd.first + 1, tr)),
                    (None, None) => {}
                }
            }
        }
        best.map(|(a, p, i)| (i as usize, a, p))
    }
}

fn along_perp(p: &Point3<f64>, o: &Point3<f64>, d: &Vector3<f64>, tol: f64) -> Option<(f64, f64)> {
    let w = p - o;
    let along = w.dot(d);
    if along < 0.0 {
        return None;
    }
    let perp = (w - d * along).norm();
    (perp <= tol).then_some((along, perp))
}

fn better(a: &(f64, f64, u32), b: &(f64, f64, u32)) -> bool {
    (a.0, a.1, a.2) < (b.0, b.1, b.2)
}

/// Brute-force reference for [`PointIndex::closest_point_to_ray`] (same
/// semantics and tie-breaking), O(n).
pub fn closest_point_to_ray_brute_force(
    points: &[Point3<f64>],
    ray: &Ray,
    tolerance_m: f64,
) -> Option<(usize, f64, f64)> {
    let n = ray.dir.norm();
    if n <= 0.0 || !n.is_finite() || tolerance_m.is_nan() || tolerance_m < 0.0 {
        return None;
    }
    let d = ray.dir / n;
    let mut best: Option<(f64, f64, u32)> = None;
    for (i, p) in points.iter().enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            continue;
        }
        let Some((along, perp)) = along_perp(p, &ray.origin, &d, tolerance_m) else { continue };
        let cand = (along, perp, i as u32);
        if best.is_none_or(|b| better(&cand, &b)) {
            best = Some(cand);
        }
    }
    best.map(|(a, p, i)| (i as usize, a, p))
}
