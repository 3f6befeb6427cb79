//! Ray casting of image pixels onto the surface mesh (thesis Eq. 3.3 and
//! Algorithm 1, accelerated by `sim_geometry::Bvh` — no per-ray loop over all
//! triangles), and a small LRU of BVHs keyed by a hash of the mesh bytes.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Point2, Point3};
use sim_geometry::bvh::Bvh;
use sim_geometry::camera::PinholeCamera;
use sim_geometry::frames::Transform;
use sim_geometry::mesh::TriMesh;

/// Rays stop after this many metres (far beyond any headset or robot sensor).
pub const MAX_RANGE_M: f64 = 1.0e4;

/// Marker type: the surface (mesh) frame, `camera_pose.to_frame`.
#[derive(Debug, Clone, Copy)]
pub struct SurfaceFrame;
/// Marker type: the camera frame, `camera_pose.from_frame`.
#[derive(Debug, Clone, Copy)]
pub struct CameraFrame;

/// A calibrated, posed camera: `K` with distortion plus `T_c^m` (camera -> surface frame).
#[derive(Debug, Clone, Copy)]
pub struct PosedCamera {
    /// Intrinsics with OpenCV distortion (Eq. 3.1).
    pub camera: PinholeCamera,
    /// `T_c^m`, maps camera-frame points into the surface frame.
    pub surface_from_camera: Transform<SurfaceFrame, CameraFrame>,
}

impl PosedCamera {
    /// Wraps intrinsics and a camera-to-surface isometry.
    pub fn new(camera: PinholeCamera, surface_from_camera: Isometry3<f64>) -> Self {
        Self { camera, surface_from_camera: Transform::from_isometry(surface_from_camera) }
    }

    /// Optical centre `C` in the surface frame.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.surface_from_camera.translation())
    }

    /// Mean focal length in pixels, `sqrt(fx fy)`.
    pub fn focal_px(&self) -> f64 {
        (self.camera.fx * self.camera.fy).sqrt()
    }
}

/// One cast pixel: the 3D hit `X_s` (surface frame) or `None` for a miss.
pub type CastPoint = Option<Point3<f64>>;

/// Pixel offset of the one retry of a missed ray (see [`cast_pixels`]).
pub const RETRY_NUDGE_PX: (f64, f64) = (1.3e-4, 0.7e-4);

/// Casts `X(λ) = C + λ V`, `V = P⁺ x` (Eq. 3.3, distortion removed) through every
/// pixel and keeps the nearest BVH hit (λ_min of Algorithm 1). Order is preserved.
///
/// Möller–Trumbore is not watertight: a ray exactly through the shared edge of
/// two steep triangles (a noisy mesh seen nearly edge-on per facet) can miss
/// both by rounding. Pixel contours put rays on exact half-integer corners,
/// which lie on the diagonals of pixel-grid meshes, so a missed ray is cast
/// once more `RETRY_NUDGE_PX` (≈10⁻⁴ px, far below any localisation error)
/// away; only if that misses too is it reported as a miss.
pub fn cast_pixels(bvh: &Bvh, cam: &PosedCamera, pixels: &[Point2<f64>]) -> Vec<CastPoint> {
    let cast = |px: &Point2<f64>| {
        let ray = cam.camera.ray_through_pixel(&cam.surface_from_camera, px);
        bvh.intersect(&ray, MAX_RANGE_M).map(|h| h.point(&ray))
    };
    pixels
        .iter()
        .map(|px| cast(px).or_else(|| cast(&Point2::new(px.x + RETRY_NUDGE_PX.0, px.y + RETRY_NUDGE_PX.1))))
        .collect()
}

/// Hash of the mesh's vertex and index bytes (cache key).
pub fn mesh_hash(mesh: &TriMesh) -> u64 {
    let mut h = DefaultHasher::new();
    mesh.vertices.len().hash(&mut h);
    mesh.triangles.len().hash(&mut h);
    for v in &mesh.vertices {
        for c in v.iter() {
            c.to_bits().hash(&mut h);
        }
    }
    for t in &mesh.triangles {
        t.hash(&mut h);
    }
    h.finish()
}

/// A tiny LRU of BVHs for meshes sent repeatedly (a headset resends its spatial
/// mesh with every measurement). Hits are confirmed by comparing the mesh itself,
/// so a hash collision can never return the wrong surface.
#[derive(Debug)]
pub struct BvhCache {
    capacity: usize,
    /// Most recently used last.
    entries: Mutex<Vec<(u64, Arc<Bvh>)>>,
}

impl BvhCache {
    /// A cache holding at most `capacity` BVHs (`0` disables caching).
    pub fn new(capacity: usize) -> Self {
        Self { capacity, entries: Mutex::new(Vec::new()) }
    }

    /// The BVH of `mesh`, built on a miss. Returns `(bvh, was_cached)`.
    pub fn get_or_build(&self, mesh: TriMesh) -> (Arc<Bvh>, bool) {
        let _span = tracing::debug_span!("segmentation.measure.bvh", triangles = mesh.len()).entered();
        if self.capacity == 0 {
            return (Arc::new(Bvh::build_owned(mesh)), false);
        }
        let key = mesh_hash(&mesh);
        {
            let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(i) = e.iter().position(|(k, b)| *k == key && *b.mesh() == mesh) {
                let entry = e.remove(i);
                let bvh = entry.1.clone();
                e.push(entry);
                return (bvh, true);
            }
        }
        let bvh = Arc::new(Bvh::build_owned(mesh));
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if e.len() >= self.capacity {
            e.remove(0);
        }
        e.push((key, bvh.clone()));
        (bvh, false)
    }

    /// Number of cached BVHs.
    pub fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }

    /// True if nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriMesh {
        let v = vec![
            Point3::new(-1.0, -1.0, 2.0),
            Point3::new(1.0, -1.0, 2.0),
            Point3::new(1.0, 1.0, 2.0),
            Point3::new(-1.0, 1.0, 2.0),
        ];
        TriMesh { vertices: v, triangles: vec![[0, 1, 2], [0, 2, 3]] }
    }

    #[test]
    fn cache_hits_and_evicts() {
        let c = BvhCache::new(2);
        assert!(!c.get_or_build(quad()).1);
        assert!(c.get_or_build(quad()).1);
        let mut other = quad();
        other.vertices[0].z = 2.5;
        assert!(!c.get_or_build(other.clone()).1);
        let mut third = quad();
        third.vertices[1].z = 2.5;
        assert!(!c.get_or_build(third).1);
        assert_eq!(c.len(), 2);
        assert!(!c.get_or_build(quad()).1, "oldest entry was evicted");
    }

    #[test]
    fn casts_centre_pixel_and_misses_outside() {
        let cam = PosedCamera::new(PinholeCamera::new(100.0, 100.0, 50.0, 50.0, 101, 101), Isometry3::identity());
        let bvh = Bvh::build(&quad());
        let hits = cast_pixels(&bvh, &cam, &[Point2::new(50.0, 50.0), Point2::new(150.0, 50.0)]);
        let p = hits[0].expect("centre ray hits");
        assert!((p - Point3::new(0.0, 0.0, 2.0)).norm() < 1e-12);
        assert!(hits[1].is_none(), "x = 2 m at z = 2 m is off the 2 m quad");
    }
}
