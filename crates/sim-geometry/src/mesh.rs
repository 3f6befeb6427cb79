//! Triangle meshes (the thesis' spatial mesh `M_s`, §3.3.1) and synthetic
//! mesh generators used by tests and benchmarks.

use nalgebra::{Point3, Vector3};

use crate::error::MeshError;

/// An indexed triangle mesh: `triangles[i]` holds three indices into `vertices`.
///
/// Fields are public; call [`TriMesh::validate`] (or construct through
/// [`TriMesh::new`]) before trusting data from outside the process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (metres, in the mesh's frame).
    pub vertices: Vec<Point3<f64>>,
    /// Vertex index triples, counter-clockwise for the front face.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Builds a mesh and validates it (indices in range, finite coordinates).
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        let m = Self { vertices, triangles };
        m.validate()?;
        Ok(m)
    }

    /// Checks that every index is in range and every vertex coordinate is finite.
    pub fn validate(&self) -> Result<(), MeshError> {
        if let Some(index) = self.vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFiniteVertex { index });
        }
        let n = self.vertices.len();
        for (triangle, tri) in self.triangles.iter().enumerate() {
            for &index in tri {
                if index as usize >= n {
                    return Err(MeshError::IndexOutOfRange { triangle, index, vertex_count: n });
                }
            }
        }
        Ok(())
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True if the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The three corner positions of triangle `i`, or `None` if `i` or one of its
    /// indices is out of range.
    pub fn triangle(&self, i: usize) -> Option<[Point3<f64>; 3]> {
        let t = self.triangles.get(i)?;
        Some([
            *self.vertices.get(t[0] as usize)?,
            *self.vertices.get(t[1] as usize)?,
            *self.vertices.get(t[2] as usize)?,
        ])
    }

    /// Unnormalised normal `(b - a) x (c - a)` of triangle `i` (length = 2 * area).
    pub fn triangle_normal(&self, i: usize) -> Option<Vector3<f64>> {
        let [a, b, c] = self.triangle(i)?;
        Some((b - a).cross(&(c - a)))
    }

    /// Area of triangle `i` in square metres.
    pub fn triangle_area(&self, i: usize) -> Option<f64> {
        self.triangle_normal(i).map(|n| 0.5 * n.norm())
    }

    /// Total surface area (sum of triangle areas; invalid triangles are skipped).
    pub fn surface_area(&self) -> f64 {
        (0..self.triangles.len()).filter_map(|i| self.triangle_area(i)).sum()
    }

    /// Axis-aligned bounds `(min, max)` of the vertices, `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let first = *self.vertices.first()?;
        Some(self.vertices.iter().fold((first, first), |(lo, hi), v| (lo.inf(v), hi.sup(v))))
    }
}

/// Synthetic terrain: an `n x n` grid of quads over `[0, n] x [0, n]` metres in
/// the x-y plane with a smooth pseudo-random height `z = h(x, y)` (sum of a few
/// sinusoids), giving `2 n^2` triangles. `grid_terrain(708)` ≈ 1.0 M triangles.
///
/// Used by the ray-casting benchmarks (`benches/raycast.rs`) and by other
/// crates' benches as a reproducible large mesh.
pub fn grid_terrain(n: u32) -> TriMesh {
    let n = n.max(1);
    let side = n + 1;
    let mut vertices = Vec::with_capacity((side as usize) * (side as usize));
    for j in 0..side {
        for i in 0..side {
            let (x, y) = (f64::from(i), f64::from(j));
            let z = 2.0 * (0.05 * x).sin() * (0.07 * y).cos()
                + 0.5 * (0.31 * x + 0.17 * y).sin()
                + 0.15 * (1.3 * x).cos() * (1.7 * y).sin();
            vertices.push(Point3::new(x, y, z));
        }
    }
    let mut triangles = Vec::with_capacity(2 * (n as usize) * (n as usize));
    for j in 0..n {
        for i in 0..n {
            let a = j * side + i;
            let b = a + 1;
            let c = a + side;
            let d = c + 1;
            triangles.push([a, b, d]);
            triangles.push([a, d, c]);
        }
    }
    TriMesh { vertices, triangles }
}

/// Axis-aligned box `[min, max]` as 12 outward-facing triangles (a closed "room").
pub fn box_mesh(min: Point3<f64>, max: Point3<f64>) -> TriMesh {
    let v = |x: bool, y: bool, z: bool| {
        Point3::new(if x { max.x } else { min.x }, if y { max.y } else { min.y }, if z { max.z } else { min.z })
    };
    let vertices = vec![
        v(false, false, false),
        v(true, false, false),
        v(true, true, false),
        v(false, true, false),
        v(false, false, true),
        v(true, false, true),
        v(true, true, true),
        v(false, true, true),
    ];
    let triangles = vec![
        [0, 2, 1],
        [0, 3, 2], // z = min
        [4, 5, 6],
        [4, 6, 7], // z = max
        [0, 1, 5],
        [0, 5, 4], // y = min
        [3, 7, 6],
        [3, 6, 2], // y = max
        [0, 4, 7],
        [0, 7, 3], // x = min
        [1, 2, 6],
        [1, 6, 5], // x = max
    ];
    TriMesh { vertices, triangles }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn terrain_counts_and_validity() {
        let m = grid_terrain(10);
        assert_eq!(m.len(), 200);
        assert_eq!(m.vertices.len(), 121);
        assert!(m.validate().is_ok());
    }

    #[test]
    fn validation_rejects_bad_input() {
        let bad = TriMesh { vertices: vec![Point3::origin(); 2], triangles: vec![[0, 1, 2]] };
        assert!(matches!(bad.validate(), Err(MeshError::IndexOutOfRange { index: 2, .. })));
        let nan = TriMesh { vertices: vec![Point3::new(f64::NAN, 0.0, 0.0)], triangles: vec![] };
        assert!(matches!(nan.validate(), Err(MeshError::NonFiniteVertex { index: 0 })));
        assert!(bad.triangle(0).is_none());
    }

    #[test]
    fn box_area() {
        let m = box_mesh(Point3::origin(), Point3::new(1.0, 2.0, 3.0));
        assert_relative_eq!(m.surface_area(), 2.0 * (2.0 + 3.0 + 6.0), epsilon = 1e-12);
    }
}
