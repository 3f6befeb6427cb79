//! Bounding-volume hierarchy for ray casting against a [`TriMesh`].
//!
//! Replaces the exhaustive per-triangle loop of thesis Algorithm 1
//! ([`brute_force_intersect`]) with a binned-SAH BVH (Wald, "On fast
//! construction of SAH-based bounding volume hierarchies", 2007) traversed
//! front-to-back, and the Möller–Trumbore ray/triangle test (Möller & Trumbore,
//! 1997). Node boxes are stored as `f32` rounded outwards (conservative) while
//! the slab and triangle tests run in `f64`, so results are bit-identical to the
//! brute-force baseline (same `t`, same triangle up to exact ties).

use nalgebra::{Point3, Vector3};

use crate::mesh::TriMesh;

/// A ray `X(t) = origin + t * dir` (thesis Eq. 3.3 with `C = origin`, `V = dir`).
/// `dir` need not be unit length; `t` is measured in units of `dir`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Ray origin `C`.
    pub origin: Point3<f64>,
    /// Ray direction `V` (not necessarily normalised).
    pub dir: Vector3<f64>,
}

impl Ray {
    /// Creates a ray from an origin and a direction.
    pub fn new(origin: Point3<f64>, dir: Vector3<f64>) -> Self {
        Self { origin, dir }
    }

    /// The point `origin + t * dir`.
    pub fn at(&self, t: f64) -> Point3<f64> {
        self.origin + self.dir * t
    }
}

/// The nearest intersection of a ray with a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit (units of `Ray::dir`), `0 < t < t_max`.
    pub t: f64,
    /// Index of the hit triangle in [`TriMesh::triangles`].
    pub triangle: u32,
    /// Barycentric weight of the triangle's second vertex.
    pub u: f64,
    /// Barycentric weight of the triangle's third vertex
    /// (the hit point is `(1-u-v) a + u b + v c`).
    pub v: f64,
}

impl Hit {
    /// The hit point `ray.origin + t * ray.dir` (thesis Algorithm 1, line 18).
    pub fn point(&self, ray: &Ray) -> Point3<f64> {
        ray.at(self.t)
    }
}

/// Möller–Trumbore ray/triangle test with precomputed edges `e1 = b - a`,
/// `e2 = c - a`. Returns `(t, u, v)` for `0 < t < t_max`, edges inclusive.
#[inline(always)]
fn moller_trumbore(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    v0: &Vector3<f64>,
    e1: &Vector3<f64>,
    e2: &Vector3<f64>,
    t_max: f64,
) -> Option<(f64, f64, f64)> {
    let p = d.cross(e2);
    let det = e1.dot(&p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = o - v0;
    let u = s.dot(&p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(&q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv_det;
    (t > 0.0 && t < t_max).then_some((t, u, v))
}

/// Thesis Algorithm 1: tests **every** triangle of `mesh` and keeps the hit with
/// the smallest `t` in `(0, t_max)` (the λ_min of the algorithm). The
/// point-in-triangle test uses Möller–Trumbore (equivalent to the algorithm's
/// ray-plane + barycentric solve, and bit-identical to [`Bvh::intersect`]).
/// O(m) per ray; used as the reference/baseline. Out-of-range triangles are skipped.
pub fn brute_force_intersect(mesh: &TriMesh, ray: &Ray, t_max: f64) -> Option<Hit> {
    let o = ray.origin.coords;
    let mut best: Option<Hit> = None;
    let mut t_best = t_max;
    for i in 0..mesh.triangles.len() {
        let Some([a, b, c]) = mesh.triangle(i) else { continue };
        let (v0, e1, e2) = (a.coords, b - a, c - a);
        if let Some((t, u, v)) = moller_trumbore(&o, &ray.dir, &v0, &e1, &e2, t_best) {
            t_best = t;
            best = Some(Hit { t, triangle: i as u32, u, v });
        }
    }
    best
}

/// Literal transcription of thesis Algorithm 1 (ray-plane intersection
/// `λ = (A - C)·N / (V·N)` followed by the 2x2 barycentric solve of line 8).
/// Returns `(λ_min, triangle)`; kept to document and test the algorithm itself.
pub fn algorithm1_ray_cast(mesh: &TriMesh, ray: &Ray) -> Option<(f64, u32)> {
    let mut best: Option<(f64, u32)> = None;
    for i in 0..mesh.triangles.len() {
        let Some([a, b, c]) = mesh.triangle(i) else { continue };
        let n = (b - a).cross(&(c - a));
        let vn = ray.dir.dot(&n);
        if vn == 0.0 {
            continue;
        }
        // Sign convention: the thesis prints (C - A)·N / (V·N); solving
        // (C + λV - A)·N = 0 gives (A - C)·N / (V·N), used here.
        let lambda = (a - ray.origin).dot(&n) / vn;
        if lambda <= 0.0 {
            continue;
        }
        let x = ray.at(lambda);
        let (v0, v1, v2) = (c - a, b - a, x - a);
        let (d00, d01, d11) = (v0.dot(&v0), v1.dot(&v0), v1.dot(&v1));
        let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
        let den = d00 * d11 - d01 * d01;
        if den == 0.0 {
            continue;
        }
        let alpha = (d11 * d20 - d01 * d21) / den;
        let beta = (d00 * d21 - d01 * d20) / den;
        let inside = (0.0..=1.0).contains(&alpha) && (0.0..=1.0).contains(&beta) && alpha + beta <= 1.0;
        if inside && best.is_none_or(|(l, _)| lambda < l) {
            best = Some((lambda, i as u32));
        }
    }
    best
}

/// Flattened BVH node (32 bytes). Interior nodes have `count == 0` and children
/// at `first` and `first + 1`; leaves reference `tris[first .. first + count]`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Node {
    pub(crate) min: [f32; 3],
    pub(crate) first: u32,
    pub(crate) max: [f32; 3],
    pub(crate) count: u32,
}

/// Two sibling nodes sharing one 64-byte cache line (children are always
/// allocated as a pair at an even index, so one load fetches both).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub(crate) struct NodePair(pub(crate) [Node; 2]);

/// Triangle in leaf order with precomputed edges (72 bytes).
#[derive(Debug, Clone, Copy)]
pub(crate) struct TriData {
    pub(crate) v0: Vector3<f64>,
    pub(crate) e1: Vector3<f64>,
    pub(crate) e2: Vector3<f64>,
}

/// Maximum tree depth; the traversal stack is sized from it.
pub(crate) const MAX_DEPTH: usize = 60;

/// A binned-SAH bounding volume hierarchy over a [`TriMesh`] (owns a copy of the mesh).
#[derive(Debug, Clone)]
pub struct Bvh {
    pub(crate) pairs: Vec<NodePair>,
    pub(crate) node_count: usize,
    pub(crate) tris: Vec<TriData>,
    pub(crate) ids: Vec<u32>,
    pub(crate) mesh: TriMesh,
}

/// Per-ray constants for the slab test.
struct RayPre {
    o: [f64; 3],
    inv: [f64; 3],
    /// Axes along which the direction is exactly zero (handled by a containment test,
    /// since `0 * inf = NaN` would corrupt the slab interval for rays in a box plane).
    parallel: [bool; 3],
}

impl RayPre {
    fn new(r: &Ray) -> Self {
        let d = [r.dir.x, r.dir.y, r.dir.z];
        let parallel = [d[0] == 0.0, d[1] == 0.0, d[2] == 0.0];
        let recip = |x: f64| if x == 0.0 { 0.0 } else { 1.0 / x };
        Self { o: [r.origin.x, r.origin.y, r.origin.z], inv: [recip(d[0]), recip(d[1]), recip(d[2])], parallel }
    }

    /// Entry distance into the node box, or `f64::INFINITY` if missed within `t_max`.
    #[inline(always)]
    fn slab(&self, n: &Node, t_max: f64) -> f64 {
        // Plain comparisons (not f64::min/max) compile to branch-free minsd/maxsd.
        let mut t0 = 0.0f64;
        let mut t1 = t_max;
        for a in 0..3 {
            let (lo_b, hi_b) = (f64::from(n.min[a]), f64::from(n.max[a]));
            if self.parallel[a] {
                if self.o[a] < lo_b || self.o[a] > hi_b {
                    return f64::INFINITY;
                }
                continue;
            }
            let ta = (lo_b - self.o[a]) * self.inv[a];
            let tb = (hi_b - self.o[a]) * self.inv[a];
            let (lo, hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
            t0 = if lo > t0 { lo } else { t0 };
            t1 = if hi < t1 { hi } else { t1 };
        }
        if t0 <= t1 { t0 } else { f64::INFINITY }
    }
}

impl Bvh {
    /// Builds the hierarchy with a binned SAH (see `bvh_build.rs`). Triangles
    /// with out-of-range indices or non-finite vertices are silently skipped
    /// (they can never be hit); use [`TriMesh::validate`] to reject them instead.
    pub fn build(mesh: &TriMesh) -> Bvh {
        crate::bvh_build::build(mesh.clone())
    }

    /// Like [`Bvh::build`] but takes ownership of the mesh (avoids a copy).
    pub fn build_owned(mesh: TriMesh) -> Bvh {
        crate::bvh_build::build(mesh)
    }

    /// The mesh this BVH was built over (triangle ids in [`Hit`] index into it).
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// Number of BVH nodes.
    pub fn node_count(&self) -> usize {
        self.node_count
    }

    #[inline(always)]
    fn node(&self, i: usize) -> &Node {
        &self.pairs[i >> 1].0[i & 1]
    }

    /// Heap bytes of the acceleration structure alone (nodes + leaf triangles + id map).
    pub fn acceleration_bytes(&self) -> usize {
        self.pairs.capacity() * size_of::<NodePair>()
            + self.tris.capacity() * size_of::<TriData>()
            + self.ids.capacity() * size_of::<u32>()
    }

    /// Total heap bytes owned: acceleration structure plus the mesh copy.
    pub fn memory_bytes(&self) -> usize {
        self.acceleration_bytes()
            + self.mesh.vertices.capacity() * size_of::<Point3<f64>>()
            + self.mesh.triangles.capacity() * size_of::<[u32; 3]>()
    }

    /// Nearest hit with `0 < t < t_max` (front-to-back traversal, Möller–Trumbore).
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let root = self.pairs.first().map(|p| &p.0[0])?;
        let pre = RayPre::new(ray);
        let o = ray.origin.coords;
        let d = ray.dir;
        let mut t_best = t_max;
        let mut best: Option<(f64, u32, f64, f64)> = None;
        if pre.slab(root, t_best) == f64::INFINITY {
            return None;
        }
        let mut stack = [0u32; MAX_DEPTH + 4];
        let mut sp = 0usize;
        let mut node = root;
        let mut touch = 0u32;
        loop {
            if node.count > 0 {
                let start = node.first as usize;
                let end = start + node.count as usize;
                for (k, tri) in self.tris[start..end].iter().enumerate() {
                    if let Some((t, u, v)) = moller_trumbore(&o, &d, &tri.v0, &tri.e1, &tri.e2, t_best) {
                        t_best = t;
                        best = Some((t, (start + k) as u32, u, v));
                    }
                }
            } else {
                let (ia, ib) = (node.first as usize, node.first as usize + 1);
                let pair = &self.pairs[ia >> 1].0;
                let (na, nb) = (&pair[0], &pair[1]);
                let (ta, tb) = (pre.slab(na, t_best), pre.slab(nb, t_best));
                let (near, far, tn, tf) = if ta <= tb { (na, ib, ta, tb) } else { (nb, ia, tb, ta) };
                if tn != f64::INFINITY {
                    if tf != f64::INFINITY && sp < stack.len() {
                        stack[sp] = far as u32;
                        sp += 1;
                        // Safe "prefetch": an independent load of the far child's
                        // children so the miss overlaps with the near subtree's work.
                        let f = self.node(far);
                        if f.count == 0 {
                            touch ^= self.pairs[(f.first >> 1) as usize].0[0].count;
                        }
                    }
                    node = near;
                    continue;
                }
            }
            // Pop the next node that can still contain a closer hit.
            loop {
                if sp == 0 {
                    std::hint::black_box(touch);
                    return best.map(|(t, slot, u, v)| Hit { t, triangle: self.ids[slot as usize], u, v });
                }
                sp -= 1;
                let cand = self.node(stack[sp] as usize);
                if pre.slab(cand, t_best) != f64::INFINITY {
                    node = cand;
                    break;
                }
            }
        }
    }

    /// True if any triangle is hit with `0 < t < t_max` (early exit; shadow/occlusion rays).
    pub fn intersect_any(&self, ray: &Ray, t_max: f64) -> bool {
        let Some(root) = self.pairs.first().map(|p| &p.0[0]) else { return false };
        let pre = RayPre::new(ray);
        let o = ray.origin.coords;
        let mut stack = [0u32; MAX_DEPTH + 4];
        let mut sp = 0usize;
        if pre.slab(root, t_max) == f64::INFINITY {
            return false;
        }
        stack[sp] = 0;
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let node = self.node(stack[sp] as usize);
            if node.count > 0 {
                let start = node.first as usize;
                let end = start + node.count as usize;
                if self.tris[start..end]
                    .iter()
                    .any(|t| moller_trumbore(&o, &ray.dir, &t.v0, &t.e1, &t.e2, t_max).is_some())
                {
                    return true;
                }
            } else {
                for c in [node.first, node.first + 1] {
                    if pre.slab(self.node(c as usize), t_max) != f64::INFINITY && sp < stack.len() {
                        stack[sp] = c;
                        sp += 1;
                    }
                }
            }
        }
        false
    }

    /// [`Bvh::intersect`] for every ray, results in input order (single thread).
    /// Throughput is best when consecutive rays are coherent (e.g. image tiles):
    /// for a 1M-triangle mesh, incoherent rays are memory-latency bound.
    pub fn intersect_batch(&self, rays: &[Ray], t_max: f64) -> Vec<Option<Hit>> {
        rays.iter().map(|r| self.intersect(r, t_max)).collect()
    }

    /// [`Bvh::intersect_batch`] split over `threads` scoped OS threads
    /// (`threads <= 1` runs inline). Output order matches `rays`.
    pub fn intersect_batch_par(&self, rays: &[Ray], t_max: f64, threads: usize) -> Vec<Option<Hit>> {
        if threads <= 1 || rays.len() < 1024 {
            return self.intersect_batch(rays, t_max);
        }
        let mut out = vec![None; rays.len()];
        let chunk = rays.len().div_ceil(threads);
        std::thread::scope(|s| {
            for (rs, os) in rays.chunks(chunk).zip(out.chunks_mut(chunk)) {
                s.spawn(move || {
                    for (r, o) in rs.iter().zip(os.iter_mut()) {
                        *o = self.intersect(r, t_max);
                    }
                });
            }
        });
        out
    }
}
