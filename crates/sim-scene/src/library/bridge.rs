//! The bridge-abutment scene and a small single-wall scene.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{Fiducial, SpallingRegion, add_fiducial, add_spalling, orbit_trajectory, star_polygon};
use crate::error::SceneError;
use crate::procedural;
use crate::scene::{BoxSpec, Quad, Scene, SceneBuilder};
use crate::texture::{Texture, TextureSource};

/// Options of [`bridge_abutment_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeConfig {
    /// Seed of procedural textures and of the spalling outline.
    pub seed: u64,
    /// Grid cells per quad edge; the scene has `50 * n^2` triangles
    /// (8 → 3 200, 14 → 9 800).
    pub subdivisions: u32,
    /// Use real photos from the data directory when available (else procedural).
    pub use_photos: bool,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self { seed: 7, subdivisions: 8, use_photos: true }
    }
}

/// A bridge abutment site with exact ground truth. World frame: metres, z up,
/// x along the 20 m span, ground at z = 0.
///
/// Layout: near abutment wall `x in [-2, 0]`, `y in [-7, 7]`, 4 m high, front
/// face `x = 0` facing +x; pier `x in [9.4, 10.6]`, `y in [-1.5, 1.5]`, 4 m; far
/// abutment `x in [20, 22]`; deck `x in [-2, 22]`, `y in [-4, 4]`, `z in [4, 4.8]`.
#[derive(Debug, Clone)]
pub struct BridgeScene {
    /// The renderable scene.
    pub scene: Scene,
    /// Surface id of the ground plane.
    pub ground_id: u32,
    /// Surface id of the near abutment wall (box).
    pub abutment_id: u32,
    /// Surface id of the far abutment wall (box).
    pub far_abutment_id: u32,
    /// Surface id of the pier (box).
    pub pier_id: u32,
    /// Surface id of the deck (box).
    pub deck_id: u32,
    /// Spalling region on the near abutment's front face.
    pub spalling: SpallingRegion,
    /// 0.2 m fiducials: abutment near the spalling, pier -x face, pier +y face, far abutment.
    pub fiducials: Vec<Fiducial>,
    /// Centre of the pier (look-at target of [`BridgeScene::trajectory`]).
    pub pier_center: Point3<f64>,
    /// Where each concrete/ground texture came from (abutment, pier, deck, ground).
    pub texture_sources: Vec<TextureSource>,
}

impl BridgeScene {
    /// `n` poses on a full circle of radius 5 m around the pier at 1.6 m eye
    /// height, looking at the pier (camera-to-world, OpenCV camera frame).
    pub fn trajectory(&self, n: usize) -> Vec<Isometry3<f64>> {
        let target = Point3::new(self.pier_center.x, self.pier_center.y, 1.6);
        orbit_trajectory(&target, 5.0, 1.6, n, std::f64::consts::PI, std::f64::consts::TAU)
    }
}

fn concrete(b: &mut SceneBuilder, use_photos: bool, index: usize, seed: u64) -> (usize, TextureSource) {
    let (t, src) = if use_photos {
        Texture::photo_or_procedural(index, seed)
    } else {
        (Texture::procedural(seed), TextureSource::Procedural { seed })
    };
    (b.add_texture(t), src)
}

fn axis_box(
    b: &mut SceneBuilder,
    name: &str,
    tex: usize,
    min: [f64; 3],
    max: [f64; 3],
    n: u32,
) -> Result<u32, SceneError> {
    b.add_box(name, tex, &BoxSpec::from_min_max(Point3::from(min), Point3::from(max), 2.0, n))
}

/// [`bridge_abutment_with`] with [`BridgeConfig::default`].
pub fn bridge_abutment() -> Result<BridgeScene, SceneError> {
    bridge_abutment_with(&BridgeConfig::default())
}

/// Builds the bridge-abutment scene (see [`BridgeScene`]).
pub fn bridge_abutment_with(cfg: &BridgeConfig) -> Result<BridgeScene, SceneError> {
    let n = cfg.subdivisions.clamp(1, 256);
    let mut b = SceneBuilder::new();
    let (t_abut, s0) = concrete(&mut b, cfg.use_photos, 0, cfg.seed);
    let (t_pier, s1) = concrete(&mut b, cfg.use_photos, 1, cfg.seed + 1);
    let (t_deck, s2) = concrete(&mut b, cfg.use_photos, 2, cfg.seed + 2);
    let (t_ground, s3) = concrete(&mut b, cfg.use_photos, 3, cfg.seed + 3);
    let t_spall = b.add_texture(procedural::spalling(cfg.seed, 512));
    let ground = Quad {
        origin: Point3::new(-15.0, -15.0, 0.0),
        edge_u: Vector3::new(45.0, 0.0, 0.0),
        edge_v: Vector3::new(0.0, 30.0, 0.0),
        tile_m: 3.0,
        subdivisions: n,
    };
    let ground_id = b.add_quad("ground", t_ground, &ground)?;
    let abutment_id = axis_box(&mut b, "abutment", t_abut, [-2.0, -7.0, 0.0], [0.0, 7.0, 4.0], n)?;
    let pier_id = axis_box(&mut b, "pier", t_pier, [9.4, -1.5, 0.0], [10.6, 1.5, 4.0], n)?;
    let far_abutment_id = axis_box(&mut b, "far-abutment", t_abut, [20.0, -7.0, 0.0], [22.0, 7.0, 4.0], n)?;
    let deck_id = axis_box(&mut b, "deck", t_deck, [-2.0, -4.0, 4.0], [22.0, 4.0, 4.8], n)?;

    let spall_center = Point3::new(0.0, -2.5, 1.4);
    let spalling =
        add_spalling(&mut b, abutment_id, t_spall, spall_center, &Vector3::x(), star_polygon(0.5, 24, cfg.seed))?;
    let fiducials = vec![
        add_fiducial(&mut b, abutment_id, 0, Point3::new(0.0, -1.5, 1.4), &Vector3::x(), 0.2)?,
        add_fiducial(&mut b, pier_id, 1, Point3::new(9.4, 0.0, 1.5), &(-Vector3::x()), 0.2)?,
        add_fiducial(&mut b, pier_id, 2, Point3::new(10.0, 1.5, 1.5), &Vector3::y(), 0.2)?,
        add_fiducial(&mut b, far_abutment_id, 3, Point3::new(20.0, 1.0, 1.6), &(-Vector3::x()), 0.2)?,
    ];
    Ok(BridgeScene {
        scene: b.build(),
        ground_id,
        abutment_id,
        far_abutment_id,
        pier_id,
        deck_id,
        spalling,
        fiducials,
        pier_center: Point3::new(10.0, 0.0, 2.0),
        texture_sources: vec![s0, s1, s2, s3],
    })
}

/// A small, cheap scene: a 6 m x 3 m wall in the plane `x = 0` facing +x
/// (`y in [-3, 3]`, `z in [0, 3]`) over a ground plane, with a spalling region
/// centred at `(0, -1, 1.5)` and two 0.2 m fiducials at `(0, 1, 1.8)` and `(0, 1, 0.9)`.
#[derive(Debug, Clone)]
pub struct WallScene {
    /// The renderable scene.
    pub scene: Scene,
    /// Surface id of the wall.
    pub wall_id: u32,
    /// Surface id of the ground.
    pub ground_id: u32,
    /// The spalling region on the wall.
    pub spalling: SpallingRegion,
    /// The fiducials on the wall.
    pub fiducials: Vec<Fiducial>,
    /// Where the wall texture came from.
    pub wall_texture: TextureSource,
}

/// Builds the [`WallScene`]; `use_photos` picks a real photo for the wall when available.
pub fn spalling_wall(seed: u64, use_photos: bool) -> Result<WallScene, SceneError> {
    let mut b = SceneBuilder::new();
    let (t_wall, wall_texture) = concrete(&mut b, use_photos, 0, seed);
    let t_ground = b.add_texture(Texture::procedural(seed + 3));
    let t_spall = b.add_texture(procedural::spalling(seed, 512));
    let wall = Quad {
        origin: Point3::new(0.0, -3.0, 0.0),
        edge_u: Vector3::new(0.0, 6.0, 0.0),
        edge_v: Vector3::new(0.0, 0.0, 3.0),
        tile_m: 1.5,
        subdivisions: 4,
    };
    let wall_id = b.add_quad("wall", t_wall, &wall)?;
    let ground = Quad {
        origin: Point3::new(-1.0, -10.0, 0.0),
        edge_u: Vector3::new(20.0, 0.0, 0.0),
        edge_v: Vector3::new(0.0, 20.0, 0.0),
        tile_m: 2.0,
        subdivisions: 4,
    };
    let ground_id = b.add_quad("ground", t_ground, &ground)?;
    let spalling = add_spalling(
        &mut b,
        wall_id,
        t_spall,
        Point3::new(0.0, -1.0, 1.5),
        &Vector3::x(),
        star_polygon(0.6, 20, seed),
    )?;
    let fiducials = vec![
        add_fiducial(&mut b, wall_id, 10, Point3::new(0.0, 1.0, 1.8), &Vector3::x(), 0.2)?,
        add_fiducial(&mut b, wall_id, 11, Point3::new(0.0, 1.0, 0.9), &Vector3::x(), 0.2)?,
    ];
    Ok(WallScene { scene: b.build(), wall_id, ground_id, spalling, fiducials, wall_texture })
}
