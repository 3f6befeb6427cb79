//! Scene description: textured surfaces (triangle meshes with per-vertex UVs)
//! and planar decals, merged into one [`TriMesh`] + [`Bvh`] for ray casting.

use nalgebra::{Point2, Point3, Vector3};
use sim_geometry::bvh::{Bvh, Hit, Ray};
use sim_geometry::mesh::TriMesh;

use crate::error::SceneError;
use crate::plane::{PlaneFrame, point_in_polygon, polygon_bounds};
pub use crate::shapes::{BoxSpec, Quad};
use crate::shapes::{box_faces, quad_grid};
use crate::texture::Texture;

/// Index of a texture in a scene (returned by [`SceneBuilder::add_texture`]).
pub type TextureId = usize;

/// Surface id written to [`crate::render::Frame::surface_id`] where nothing was hit.
pub const NO_SURFACE: u32 = u32::MAX;

/// What a surface is made of.
#[derive(Debug, Clone, PartialEq)]
pub enum SurfaceKind {
    /// Triangles in the scene mesh.
    Mesh,
    /// A planar polygon painted over a mesh surface (no geometry of its own).
    Decal(Decal),
}

/// A polygon painted on the plane of a parent surface. Texture coordinates are
/// `(p - uv_origin) / uv_size` for plane coordinates `p`.
#[derive(Debug, Clone, PartialEq)]
pub struct Decal {
    /// Surface id of the mesh surface it is painted on.
    pub parent: u32,
    /// Plane the polygon lives on (must coincide with the parent's face).
    pub frame: PlaneFrame,
    /// Polygon in plane coordinates (metres), simple, any orientation.
    pub polygon: Vec<Point2<f64>>,
    /// Plane coordinates of texture coordinate `(0, 0)`.
    pub uv_origin: Point2<f64>,
    /// Metres spanned by one texture repeat along each plane axis.
    pub uv_size: [f64; 2],
    bounds: (Point2<f64>, Point2<f64>),
}

/// A named surface: `id` equals its index in [`Scene::surfaces`].
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// Surface id (written to the id buffer of rendered frames).
    pub id: u32,
    /// Human-readable name.
    pub name: String,
    /// Texture used for shading.
    pub texture: TextureId,
    /// Mesh or decal.
    pub kind: SurfaceKind,
}

/// Result of tracing one ray: the geometric hit plus shading information.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Raw BVH hit (ray parameter, triangle, barycentrics).
    pub hit: Hit,
    /// World hit point.
    pub point: Point3<f64>,
    /// Surface id (a decal's id where one covers the point).
    pub surface_id: u32,
    /// Shaded colour, RGB in `[0, 255]`.
    pub rgb: [f32; 3],
}

/// Accumulates surfaces; [`SceneBuilder::build`] merges them into a [`Scene`].
#[derive(Debug, Default)]
pub struct SceneBuilder {
    textures: Vec<Texture>,
    surfaces: Vec<Surface>,
    mesh: TriMesh,
    tri_surface: Vec<u32>,
    tri_uv: Vec<[Point2<f64>; 3]>,
}

impl SceneBuilder {
    /// Empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers a texture and returns its id.
    pub fn add_texture(&mut self, texture: Texture) -> TextureId {
        self.textures.push(texture);
        self.textures.len() - 1
    }

    fn check_texture(&self, texture: TextureId) -> Result<(), SceneError> {
        if texture < self.textures.len() {
            Ok(())
        } else {
            Err(SceneError::invalid(format!("unknown texture {texture}")))
        }
    }

    fn new_surface(&mut self, name: &str, texture: TextureId, kind: SurfaceKind) -> Result<u32, SceneError> {
        self.check_texture(texture)?;
        let id = u32::try_from(self.surfaces.len()).map_err(|_| SceneError::invalid("too many surfaces"))?;
        self.surfaces.push(Surface { id, name: name.to_owned(), texture, kind });
        Ok(id)
    }

    /// Adds a general textured triangle mesh surface (`uvs[i]` belongs to `vertices[i]`).
    pub fn add_mesh(
        &mut self,
        name: &str,
        texture: TextureId,
        vertices: &[Point3<f64>],
        uvs: &[Point2<f64>],
        triangles: &[[u32; 3]],
    ) -> Result<u32, SceneError> {
        if vertices.len() != uvs.len() {
            return Err(SceneError::invalid("vertices and uvs differ in length"));
        }
        if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i as usize >= vertices.len())) {
            return Err(SceneError::invalid(format!("triangle {t:?} indexes past {} vertices", vertices.len())));
        }
        if !vertices.iter().all(|v| v.iter().all(|c| c.is_finite())) {
            return Err(SceneError::invalid("non-finite vertex"));
        }
        let id = self.new_surface(name, texture, SurfaceKind::Mesh)?;
        self.push_triangles(id, vertices, uvs, triangles)?;
        Ok(id)
    }

    fn push_triangles(
        &mut self,
        id: u32,
        vs: &[Point3<f64>],
        uvs: &[Point2<f64>],
        tris: &[[u32; 3]],
    ) -> Result<(), SceneError> {
        let base = u32::try_from(self.mesh.vertices.len()).map_err(|_| SceneError::invalid("too many vertices"))?;
        self.mesh.vertices.extend_from_slice(vs);
        for t in tris {
            self.mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
            self.tri_surface.push(id);
            self.tri_uv.push([uvs[t[0] as usize], uvs[t[1] as usize], uvs[t[2] as usize]]);
        }
        Ok(())
    }

    fn push_quad(&mut self, id: u32, q: &Quad) -> Result<(), SceneError> {
        let (vs, uvs, tris) = quad_grid(q)?;
        self.push_triangles(id, &vs, &uvs, &tris)
    }

    /// Adds a textured quad (plane patch) as one surface.
    pub fn add_quad(&mut self, name: &str, texture: TextureId, quad: &Quad) -> Result<u32, SceneError> {
        self.check_texture(texture)?;
        // Validate before allocating an id so failed calls leave no trace.
        let id = u32::try_from(self.surfaces.len()).map_err(|_| SceneError::invalid("too many surfaces"))?;
        let mut probe = Self::default();
        probe.push_quad(id, quad)?;
        let id = self.new_surface(name, texture, SurfaceKind::Mesh)?;
        self.push_quad(id, quad)?;
        Ok(id)
    }

    /// Adds a box as one surface of six outward-facing quads.
    pub fn add_box(&mut self, name: &str, texture: TextureId, spec: &BoxSpec) -> Result<u32, SceneError> {
        if !(spec.half_extents.iter().all(|h| h.is_finite() && *h > 0.0)) {
            return Err(SceneError::invalid("box half extents must be positive"));
        }
        let faces = box_faces(spec.center, spec.half_extents, spec.rotation, spec.tile_m, spec.subdivisions);
        let mut probe = Self::default();
        for f in &faces {
            probe.push_quad(0, f)?;
        }
        let id = self.new_surface(name, texture, SurfaceKind::Mesh)?;
        for f in &faces {
            self.push_quad(id, f)?;
        }
        Ok(id)
    }

    /// Paints `polygon` (plane coordinates of `frame`) over surface `parent`.
    /// `uv_origin` / `uv_size` map plane coordinates to texture coordinates.
    #[allow(clippy::too_many_arguments)]
    pub fn add_decal(
        &mut self,
        name: &str,
        texture: TextureId,
        parent: u32,
        frame: PlaneFrame,
        polygon: Vec<Point2<f64>>,
        uv_origin: Point2<f64>,
        uv_size: [f64; 2],
    ) -> Result<u32, SceneError> {
        if !matches!(self.surfaces.get(parent as usize).map(|s| &s.kind), Some(SurfaceKind::Mesh)) {
            return Err(SceneError::invalid(format!("decal parent {parent} is not a mesh surface")));
        }
        if polygon.len() < 3 || !polygon.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
            return Err(SceneError::invalid("decal polygon needs >= 3 finite points"));
        }
        if !uv_size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(SceneError::invalid("decal uv_size must be positive"));
        }
        let bounds = polygon_bounds(&polygon).ok_or_else(|| SceneError::invalid("empty polygon"))?;
        let decal = Decal { parent, frame, polygon, uv_origin, uv_size, bounds };
        self.new_surface(name, texture, SurfaceKind::Decal(decal))
    }

    /// Number of triangles added so far.
    pub fn triangle_count(&self) -> usize {
        self.mesh.triangles.len()
    }

    /// Merges everything into one mesh and builds the BVH.
    pub fn build(self) -> Scene {
        let light = Vector3::new(0.3, -0.5, 0.8).normalize();
        let tri_shade = (0..self.mesh.triangles.len())
            .map(|i| {
                let n = self
                    .mesh
                    .triangles
                    .get(i)
                    .and_then(|t| {
                        let [a, b, c] = t.map(|k| self.mesh.vertices.get(k as usize).copied());
                        Some((b? - a?).cross(&(c? - a?)))
                    })
                    .and_then(|n| n.try_normalize(0.0))
                    .unwrap_or_else(Vector3::z);
                0.65 + 0.35 * n.dot(&light).abs() as f32
            })
            .collect();
        let mut decals_of = vec![Vec::new(); self.surfaces.len()];
        for s in self.surfaces.iter().rev() {
            if let SurfaceKind::Decal(d) = &s.kind {
                decals_of[d.parent as usize].push(s.id);
            }
        }
        let bvh = Bvh::build(&self.mesh);
        Scene {
            textures: self.textures,
            surfaces: self.surfaces,
            tri_surface: self.tri_surface,
            tri_uv: self.tri_uv,
            tri_shade,
            decals_of,
            bvh,
        }
    }
}

/// An immutable scene ready for rendering: merged mesh, BVH and shading data.
#[derive(Debug, Clone)]
pub struct Scene {
    textures: Vec<Texture>,
    surfaces: Vec<Surface>,
    tri_surface: Vec<u32>,
    tri_uv: Vec<[Point2<f64>; 3]>,
    tri_shade: Vec<f32>,
    decals_of: Vec<Vec<u32>>,
    bvh: Bvh,
}

impl Scene {
    /// The BVH (its [`Bvh::mesh`] is the merged scene mesh).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// The merged scene mesh (world frame, metres).
    pub fn mesh(&self) -> &TriMesh {
        self.bvh.mesh()
    }

    /// All surfaces, indexed by id.
    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// Surface by id.
    pub fn surface(&self, id: u32) -> Option<&Surface> {
        self.surfaces.get(id as usize)
    }

    /// Mesh surface id of each triangle of [`Scene::mesh`].
    pub fn triangle_surfaces(&self) -> &[u32] {
        &self.tri_surface
    }

    /// All textures, indexed by [`TextureId`].
    pub fn textures(&self) -> &[Texture] {
        &self.textures
    }

    /// Nearest surface hit along `ray` with `0 < t < t_max`, shaded.
    pub fn trace(&self, ray: &Ray, t_max: f64, lighting: bool) -> Option<SurfaceHit> {
        self.bvh.intersect(ray, t_max).map(|h| self.shade(ray, h, lighting))
    }

    /// Shading of a BVH hit: texture (or decal texture) colour, optional fixed
    /// view-independent Lambert lighting, and the surface id.
    pub fn shade(&self, ray: &Ray, hit: Hit, lighting: bool) -> SurfaceHit {
        let point = hit.point(ray);
        let tri = hit.triangle as usize;
        let (mut surface_id, mut rgb) = (NO_SURFACE, [0.0f32; 3]);
        if let (Some(&sid), Some(uv)) = (self.tri_surface.get(tri), self.tri_uv.get(tri)) {
            surface_id = sid;
            let decal =
                self.decals_of.get(sid as usize).and_then(|ds| ds.iter().find_map(|&d| self.decal_uv(d, &point)));
            rgb = match decal {
                Some((did, u, v)) => {
                    surface_id = did;
                    self.sample_surface(did, u, v)
                }
                None => {
                    let w0 = 1.0 - hit.u - hit.v;
                    let p = uv[0].coords * w0 + uv[1].coords * hit.u + uv[2].coords * hit.v;
                    self.sample_surface(sid, p.x, p.y)
                }
            };
            if lighting {
                let k = self.tri_shade.get(tri).copied().unwrap_or(1.0);
                rgb = rgb.map(|c| c * k);
            }
        }
        SurfaceHit { hit, point, surface_id, rgb }
    }

    fn sample_surface(&self, id: u32, u: f64, v: f64) -> [f32; 3] {
        self.surfaces
            .get(id as usize)
            .and_then(|s| self.textures.get(s.texture))
            .map_or([255.0, 0.0, 255.0], |t| t.sample(u, v))
    }

    /// `(decal id, u, v)` if decal `id` covers world point `p`.
    fn decal_uv(&self, id: u32, p: &Point3<f64>) -> Option<(u32, f64, f64)> {
        let SurfaceKind::Decal(d) = &self.surfaces.get(id as usize)?.kind else { return None };
        let (q, h) = d.frame.to_local(p);
        let (lo, hi) = d.bounds;
        let scale = 1e-6 * (1.0 + (p - d.frame.origin).norm());
        if h.abs() > scale || q.x < lo.x || q.y < lo.y || q.x > hi.x || q.y > hi.y || !point_in_polygon(&d.polygon, &q)
        {
            return None;
        }
        Some((id, (q.x - d.uv_origin.x) / d.uv_size[0], (q.y - d.uv_origin.y) / d.uv_size[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn quad() -> Quad {
        Quad { origin: Point3::origin(), edge_u: Vector3::x(), edge_v: Vector3::y(), tile_m: 1.0, subdivisions: 2 }
    }

    #[test]
    fn rejects_bad_input_without_side_effects() {
        let mut b = SceneBuilder::new();
        let t = b.add_texture(Texture::solid([1, 2, 3]));
        assert!(b.add_quad("q", 5, &quad()).is_err());
        assert!(b.add_quad("q", t, &Quad { tile_m: 0.0, ..quad() }).is_err());
        assert!(b.add_quad("q", t, &Quad { edge_v: Vector3::x(), ..quad() }).is_err());
        let bad = BoxSpec {
            half_extents: Vector3::new(1.0, -1.0, 1.0),
            ..BoxSpec::from_min_max(Point3::origin(), Point3::new(1.0, 1.0, 1.0), 1.0, 1)
        };
        assert!(b.add_box("b", t, &bad).is_err());
        assert!(b.add_mesh("m", t, &[Point3::origin()], &[], &[]).is_err());
        assert!(b.add_mesh("m", t, &[Point3::origin()], &[Point2::origin()], &[[0, 0, 1]]).is_err());
        assert_eq!((b.surfaces.len(), b.triangle_count()), (0, 0));
        let q = b.add_quad("q", t, &quad()).expect("quad");
        assert_eq!((q, b.triangle_count()), (0, 8));
        let frame = PlaneFrame::new(Point3::origin(), Vector3::x(), Vector3::y()).expect("frame");
        let tri = vec![Point2::new(0.1, 0.1), Point2::new(0.5, 0.1), Point2::new(0.1, 0.5)];
        let d = b.add_decal("d", t, q, frame, tri.clone(), Point2::origin(), [1.0, 1.0]).expect("decal");
        assert!(b.add_decal("d2", t, d, frame, tri.clone(), Point2::origin(), [1.0, 1.0]).is_err(), "decal on decal");
        assert!(b.add_decal("d3", t, 99, frame, tri.clone(), Point2::origin(), [1.0, 1.0]).is_err());
        assert!(b.add_decal("d4", t, q, frame, tri[..2].to_vec(), Point2::origin(), [1.0, 1.0]).is_err());
        assert!(b.add_decal("d5", t, q, frame, tri, Point2::origin(), [0.0, 1.0]).is_err());
        assert_eq!(b.surfaces.len(), 2);
    }

    #[test]
    fn box_faces_point_outwards_and_decals_shade() {
        let mut b = SceneBuilder::new();
        let t = b.add_texture(Texture::solid([100, 100, 100]));
        let r = UnitQuaternion::from_euler_angles(0.2, 0.4, -0.3);
        let c = Point3::new(1.0, 2.0, 3.0);
        let spec =
            BoxSpec { center: c, half_extents: Vector3::new(1.0, 2.0, 0.5), rotation: r, tile_m: 1.0, subdivisions: 3 };
        let id = b.add_box("box", t, &spec).expect("box");
        let red = b.add_texture(Texture::solid([255, 0, 0]));
        // Decal on the rotated +z face.
        let n = r * Vector3::z();
        let frame = PlaneFrame::new(c + n * 0.5, r * Vector3::x(), r * Vector3::y()).expect("frame");
        let sq = vec![Point2::new(-0.2, -0.2), Point2::new(0.2, -0.2), Point2::new(0.2, 0.2), Point2::new(-0.2, 0.2)];
        let did = b.add_decal("red", red, id, frame, sq, Point2::origin(), [1.0, 1.0]).expect("decal");
        let scene = b.build();
        assert_eq!(scene.mesh().len(), 6 * 2 * 9);
        for i in 0..scene.mesh().len() {
            let [a, p, q] = scene.mesh().triangle(i).expect("tri");
            let normal = (p - a).cross(&(q - a));
            let centroid = Point3::from((a.coords + p.coords + q.coords) / 3.0);
            assert!(normal.dot(&(centroid - c)) > 0.0, "triangle {i} faces inwards");
        }
        let ray = Ray::new(c + n * 5.0 + r * Vector3::x() * 0.1, -n);
        let hit = scene.trace(&ray, 100.0, false).expect("hit");
        assert_eq!((hit.surface_id, hit.rgb), (did, [255.0, 0.0, 0.0]));
        assert!((hit.hit.t - 4.5).abs() < 1e-12);
        let miss_decal = Ray::new(c + n * 5.0 + r * Vector3::x() * 0.3, -n);
        assert_eq!(scene.trace(&miss_decal, 100.0, false).expect("hit").surface_id, id);
        assert!(scene.trace(&miss_decal, 4.0, false).is_none(), "t_max respected");
    }
}
