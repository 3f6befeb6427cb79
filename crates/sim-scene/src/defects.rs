//! Rendered small-defect views (labelled synthetic) for segmentation tests and
//! `sim-bench segmentation --rendered-defects`: a painted spalling decal covering
//! 0.2-5 % of a 640x480 frame, seen from 1 m to 7.5 m, fronto-parallel or up to
//! ~25° oblique, placed anywhere in the frame. Every view carries its exact mask
//! (the decal's pixels in the id buffer), camera, pose and scene, so seeds can be
//! sent as pixels or as 3D points and masks measured against exact truth.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_geometry::area::shoelace_area;
use sim_geometry::camera::PinholeCamera;

use crate::error::SceneError;
use crate::library::{SpallingRegion, add_spalling, star_polygon};
use crate::procedural;
use crate::render::{RenderOptions, look_at, render_pinhole};
use crate::scene::{Quad, Scene, SceneBuilder};
use crate::texture::Texture;

/// Image size of the defect views.
pub const WIDTH: u32 = 640;
/// Image height of the defect views.
pub const HEIGHT: u32 = 480;
/// Focal length of the defect views, pixels (a Kinect-like 640x480 camera).
pub const FOCAL_PX: f64 = 525.0;

/// What to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefectSpec {
    /// Camera-to-defect distance, metres.
    pub distance_m: f64,
    /// Defect area as a fraction of the frame (fronto-parallel estimate).
    pub fraction: f64,
    /// Seed of the textures, the outline, the view angle and the defect's place in the frame.
    pub seed: u64,
}

/// One rendered view with its exact truth.
#[derive(Debug, Clone)]
pub struct DefectView {
    /// Short name (`d<distance>-f<fraction>-s<seed>`).
    pub name: String,
    /// What was rendered.
    pub spec: DefectSpec,
    /// RGB8 pixels, row-major.
    pub rgb: Vec<u8>,
    /// 0/1 per pixel: 1 where the decal is seen.
    pub mask: Vec<u8>,
    /// Intrinsics (OpenCV convention: integer coordinates at pixel centres).
    pub camera: PinholeCamera,
    /// Camera-to-world pose.
    pub world_from_camera: Isometry3<f64>,
    /// The painted region (exact outline and area).
    pub region: SpallingRegion,
    /// The scene (wall and ground), for ray casts and Measure.
    pub scene: Scene,
}

impl DefectView {
    /// Measured fraction of the frame covered by the defect.
    pub fn fraction(&self) -> f64 {
        self.mask.iter().map(|&m| f64::from(m)).sum::<f64>() / (f64::from(self.camera.width * self.camera.height))
    }
}

/// The standard small-defect set: 12 views, fractions 0.2-5 % crossed with
/// distances 1-7.5 m (every fraction at a near and a far distance).
pub fn small_defect_specs() -> Vec<DefectSpec> {
    let pairs = [
        (1.0, 0.002),
        (7.5, 0.002),
        (1.5, 0.005),
        (7.5, 0.005),
        (2.5, 0.01),
        (6.0, 0.01),
        (1.0, 0.02),
        (4.0, 0.02),
        (2.5, 0.03),
        (5.5, 0.03),
        (1.5, 0.05),
        (7.5, 0.05),
    ];
    pairs
        .iter()
        .enumerate()
        .map(|(i, &(d, f))| DefectSpec { distance_m: d, fraction: f, seed: 100 + i as u64 })
        .collect()
}

/// Renders one view: a 16 m x 8 m concrete wall (plane `x = 0`, facing +x) over
/// a ground plane, a star-shaped spalling decal sized to `spec.fraction` of the
/// frame at `spec.distance_m`, the camera at that distance, its view direction
/// turned by up to 25° and aimed so the defect lands away from the image centre.
pub fn render_defect(spec: &DefectSpec) -> Result<DefectView, SceneError> {
    if !(spec.distance_m > 0.2 && spec.fraction > 0.0 && spec.fraction < 0.5) {
        return Err(SceneError::invalid("defect spec: distance > 0.2 m and fraction in (0, 0.5)"));
    }
    let mut rng = StdRng::seed_from_u64(spec.seed ^ 0x00DE_FEC7);
    let mut b = SceneBuilder::new();
    let t_wall = b.add_texture(procedural::concrete(spec.seed, 512));
    let t_ground = b.add_texture(Texture::procedural(spec.seed + 3));
    let t_spall = b.add_texture(procedural::spalling(spec.seed, 512));
    let wall = Quad {
        origin: Point3::new(0.0, -8.0, 0.0),
        edge_u: Vector3::new(0.0, 16.0, 0.0),
        edge_v: Vector3::new(0.0, 0.0, 8.0),
        tile_m: 1.5,
        subdivisions: 4,
    };
    let wall_id = b.add_quad("wall", t_wall, &wall)?;
    let ground = Quad {
        origin: Point3::new(-1.0, -30.0, 0.0),
        edge_u: Vector3::new(40.0, 0.0, 0.0),
        edge_v: Vector3::new(0.0, 60.0, 0.0),
        tile_m: 2.0,
        subdivisions: 4,
    };
    b.add_quad("ground", t_ground, &ground)?;
    // Star polygon scaled to the wanted pixel area at this distance.
    let unit = star_polygon(1.0, 20, spec.seed);
    let unit_area = shoelace_area(&unit).abs();
    let gsd = spec.distance_m / FOCAL_PX;
    let want_m2 = spec.fraction * f64::from(WIDTH * HEIGHT) * gsd * gsd;
    let radius = (want_m2 / unit_area).sqrt();
    let polygon: Vec<Point2<f64>> = unit.iter().map(|p| p * radius).collect();
    let centre = Point3::new(0.0, rng.random_range(-1.0..1.0), 2.0 + rng.random_range(-0.3..0.3));
    let region = add_spalling(&mut b, wall_id, t_spall, centre, &Vector3::x(), polygon)?;
    let scene = b.build();

    // Eye on a sphere around the defect, within 25° of the normal, at the distance.
    let (yaw, pitch) = (rng.random_range(-25f64..25.0).to_radians(), rng.random_range(-10f64..10.0).to_radians());
    let dir = Vector3::new(yaw.cos() * pitch.cos(), yaw.sin() * pitch.cos(), pitch.sin());
    let eye = centre + dir * spec.distance_m;
    // Aim off the defect so it lands in a random place (kept ~2 defect radii from the border).
    let r_px = radius / gsd;
    let (mx, my) = ((f64::from(WIDTH) / 2.0 - 2.0 * r_px).max(0.0), (f64::from(HEIGHT) / 2.0 - 2.0 * r_px).max(0.0));
    let (ox, oy) = (rng.random_range(-0.8..=0.8) * mx * gsd, rng.random_range(-0.8..=0.8) * my * gsd);
    let right = Vector3::z().cross(&dir).normalize();
    let target = centre + right * ox + Vector3::z() * oy;
    let pose = look_at(&eye, &target, &Vector3::z()).ok_or_else(|| SceneError::invalid("degenerate view"))?;
    let camera = PinholeCamera::new(
        FOCAL_PX,
        FOCAL_PX,
        f64::from(WIDTH) / 2.0 - 0.5,
        f64::from(HEIGHT) / 2.0 - 0.5,
        WIDTH,
        HEIGHT,
    );
    let frame = render_pinhole(&scene, &camera, &pose, &RenderOptions::default());
    let mask = frame.surface_id.iter().map(|&s| u8::from(s == region.surface_id)).collect();
    let name = format!("d{:.1}-f{:.3}-s{}", spec.distance_m, spec.fraction, spec.seed);
    Ok(DefectView { name, spec: *spec, rgb: frame.rgb, mask, camera, world_from_camera: pose, region, scene })
}
