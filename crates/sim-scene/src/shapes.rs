//! Primitive shapes: textured quads (plane patches) and boxes.

use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};

use crate::error::SceneError;

/// Grid geometry of a quad: vertices, per-vertex UVs, triangles.
pub(crate) type QuadGrid = (Vec<Point3<f64>>, Vec<Point2<f64>>, Vec<[u32; 3]>);

/// A textured quad `origin + s * edge_u + t * edge_v`, `s, t in [0, 1]`, front face along `edge_u x edge_v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quad {
    /// Corner at `(s, t) = (0, 0)`.
    pub origin: Point3<f64>,
    /// First edge (texture `u` direction).
    pub edge_u: Vector3<f64>,
    /// Second edge (texture `v` direction).
    pub edge_v: Vector3<f64>,
    /// Metres per texture repeat (UV scaling), same along both edges.
    pub tile_m: f64,
    /// Grid cells per edge (`n x n x 2` triangles); 1 gives two triangles.
    pub subdivisions: u32,
}

/// A box: centre, half extents along its local axes, rotation (local to world),
/// texture tiling and per-face grid subdivisions (`6 * 2 * n^2` triangles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSpec {
    /// Centre of the box (world).
    pub center: Point3<f64>,
    /// Half extents along the box's local x, y, z axes (positive).
    pub half_extents: Vector3<f64>,
    /// Rotation from box-local to world axes.
    pub rotation: UnitQuaternion<f64>,
    /// Metres per texture repeat.
    pub tile_m: f64,
    /// Grid cells per face edge.
    pub subdivisions: u32,
}

impl BoxSpec {
    /// Axis-aligned box spanning `[min, max]`.
    pub fn from_min_max(min: Point3<f64>, max: Point3<f64>, tile_m: f64, subdivisions: u32) -> Self {
        Self {
            center: nalgebra::center(&min, &max),
            half_extents: (max - min) * 0.5,
            rotation: UnitQuaternion::identity(),
            tile_m,
            subdivisions,
        }
    }
}

/// Vertices, UVs and triangles of a quad's `n x n` grid (UV = metres / `tile_m`).
pub(crate) fn quad_grid(q: &Quad) -> Result<QuadGrid, SceneError> {
    let finite = q.origin.iter().chain(q.edge_u.iter()).chain(q.edge_v.iter()).all(|c| c.is_finite());
    if !(finite && q.tile_m.is_finite() && q.tile_m > 0.0) || q.edge_u.cross(&q.edge_v).norm() == 0.0 {
        return Err(SceneError::invalid("degenerate quad or non-positive tile size"));
    }
    let n = q.subdivisions.clamp(1, 1024);
    let (lu, lv) = (q.edge_u.norm(), q.edge_v.norm());
    let mut vs = Vec::with_capacity(((n + 1) * (n + 1)) as usize);
    let mut uvs = Vec::with_capacity(vs.capacity());
    for j in 0..=n {
        for i in 0..=n {
            let (s, t) = (f64::from(i) / f64::from(n), f64::from(j) / f64::from(n));
            vs.push(q.origin + q.edge_u * s + q.edge_v * t);
            uvs.push(Point2::new(s * lu / q.tile_m, t * lv / q.tile_m));
        }
    }
    let mut tris = Vec::with_capacity((2 * n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            let (b, c, d) = (a + 1, a + n + 1, a + n + 2);
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    Ok((vs, uvs, tris))
}

pub(crate) fn box_faces(
    c: Point3<f64>,
    h: Vector3<f64>,
    r: UnitQuaternion<f64>,
    tile_m: f64,
    subdivisions: u32,
) -> [Quad; 6] {
    let ax = [r * Vector3::x() * h.x, r * Vector3::y() * h.y, r * Vector3::z() * h.z];
    let face = |n: usize, sign: f64| {
        // Face normal sign * ax[n]; edges along the other two axes, ordered so edge_u x edge_v points outwards.
        let (a, b) = ((n + 1) % 3, (n + 2) % 3);
        let (eu, ev) = if sign > 0.0 { (ax[a] * 2.0, ax[b] * 2.0) } else { (ax[b] * 2.0, ax[a] * 2.0) };
        let origin = c + ax[n] * sign - eu * 0.5 - ev * 0.5;
        Quad { origin, edge_u: eu, edge_v: ev, tile_m, subdivisions }
    };
    [face(0, 1.0), face(0, -1.0), face(1, 1.0), face(1, -1.0), face(2, 1.0), face(2, -1.0)]
}
