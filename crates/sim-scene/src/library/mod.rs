//! Ready-made scenes with exact ground truth, plus the placement helpers they
//! use: spalling regions of analytically known area and ArUco-like fiducials
//! with known corners (thesis Ch. 3, §4.6.3, §5.3.1). World frame: metres, z up.

mod bridge;

pub use bridge::{BridgeConfig, BridgeScene, WallScene, bridge_abutment, bridge_abutment_with, spalling_wall};

use nalgebra::{Isometry3, Point2, Point3, Unit, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_geometry::area::shoelace_area;

use crate::error::SceneError;
use crate::plane::PlaneFrame;
use crate::procedural::{MARKER_CELLS, marker};
use crate::render::look_at;
use crate::scene::{SceneBuilder, TextureId};

/// Ground truth of a painted spalling region.
#[derive(Debug, Clone, PartialEq)]
pub struct SpallingRegion {
    /// Surface id of the region (decal) in rendered id buffers.
    pub surface_id: u32,
    /// Surface id of the mesh surface it is painted on.
    pub parent_surface_id: u32,
    /// Plane frame of the polygon (origin = region centre).
    pub frame: PlaneFrame,
    /// Boundary in plane coordinates (metres), counter-clockwise in `(u, v)`.
    pub polygon: Vec<Point2<f64>>,
    /// The same boundary in world coordinates.
    pub boundary_world: Vec<Point3<f64>>,
    /// Exact area (shoelace of `polygon`), square metres.
    pub area_m2: f64,
    /// Outward normal of the surface (towards viewers).
    pub normal: Unit<Vector3<f64>>,
}

/// Ground truth of a square fiducial marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Fiducial {
    /// Marker id (pattern of [`crate::procedural::marker_bits`]).
    pub marker_id: u32,
    /// Surface id of the marker decal (includes its white quiet zone).
    pub surface_id: u32,
    /// Surface id of the mesh surface it is placed on.
    pub parent_surface_id: u32,
    /// Side of the black square, metres.
    pub size_m: f64,
    /// Centre of the square in world coordinates.
    pub center_world: Point3<f64>,
    /// Black-square corners in world coordinates, ArUco order as seen from the
    /// front: top-left, top-right, bottom-right, bottom-left.
    pub corners_world: [Point3<f64>; 4],
    /// Outward normal of the surface.
    pub normal: Unit<Vector3<f64>>,
}

/// Frame for a decal seen from the front: `axis_u` = right, `axis_v` = down as
/// seen by a viewer facing the surface (so textures are not mirrored), origin at
/// `center`. `outward` is the surface normal towards viewers, `up` the world up.
pub fn decal_frame(center: Point3<f64>, outward: &Vector3<f64>, up: &Vector3<f64>) -> Result<PlaneFrame, SceneError> {
    let n = outward.try_normalize(1e-12).ok_or_else(|| SceneError::invalid("zero outward normal"))?;
    let down = -(up - n * n.dot(up));
    let down = down.try_normalize(1e-12).ok_or_else(|| SceneError::invalid("up is parallel to the normal"))?;
    let right = down.cross(&(-n));
    PlaneFrame::new(center, right, down)
}

/// Deterministic star-shaped (hence simple) irregular polygon around the origin:
/// `n` vertices at jittered angles with radii in `[0.55, 1] * radius`,
/// counter-clockwise in plane coordinates.
pub fn star_polygon(radius: f64, n: usize, seed: u64) -> Vec<Point2<f64>> {
    let n = n.max(3);
    let mut rng = StdRng::seed_from_u64(seed);
    let step = std::f64::consts::TAU / n as f64;
    (0..n)
        .map(|i| {
            let a = step * (i as f64 + 0.5 + rng.random_range(-0.3..0.3)); // in (0, 2π), increasing
            let r = radius * rng.random_range(0.55..1.0);
            Point2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}

/// Paints a spalling `polygon` (plane coordinates around `center`) on surface
/// `parent`, whose face through `center` has normal `outward`.
pub fn add_spalling(
    b: &mut SceneBuilder,
    parent: u32,
    texture: TextureId,
    center: Point3<f64>,
    outward: &Vector3<f64>,
    polygon: Vec<Point2<f64>>,
) -> Result<SpallingRegion, SceneError> {
    let frame = decal_frame(center, outward, &Vector3::z())?;
    let area_m2 = shoelace_area(&polygon).abs();
    if area_m2.is_nan() || area_m2 <= 0.0 {
        return Err(SceneError::invalid("spalling polygon has zero area"));
    }
    let boundary_world = polygon.iter().map(|p| frame.to_world(p)).collect();
    let surface_id = b.add_decal("spalling", texture, parent, frame, polygon.clone(), Point2::origin(), [0.5, 0.5])?;
    let normal = Unit::new_normalize(*outward);
    Ok(SpallingRegion { surface_id, parent_surface_id: parent, frame, polygon, boundary_world, area_m2, normal })
}

/// Places marker `marker_id` (black square of side `size_m`, plus a white quiet
/// zone of one cell) centred at `center` on surface `parent`.
pub fn add_fiducial(
    b: &mut SceneBuilder,
    parent: u32,
    marker_id: u32,
    center: Point3<f64>,
    outward: &Vector3<f64>,
    size_m: f64,
) -> Result<Fiducial, SceneError> {
    if !(size_m.is_finite() && size_m > 0.0) {
        return Err(SceneError::invalid("fiducial size must be positive"));
    }
    let frame = decal_frame(center, outward, &Vector3::z())?;
    let tex = b.add_texture(marker(marker_id, 16));
    let half_total = 0.5 * size_m * f64::from(MARKER_CELLS) / f64::from(MARKER_CELLS - 2);
    let h = half_total;
    let square = vec![Point2::new(-h, -h), Point2::new(h, -h), Point2::new(h, h), Point2::new(-h, h)];
    let name = format!("fiducial-{marker_id}");
    let surface_id = b.add_decal(&name, tex, parent, frame, square, Point2::new(-h, -h), [2.0 * h, 2.0 * h])?;
    let s = 0.5 * size_m;
    let corners_world = [(-s, -s), (s, -s), (s, s), (-s, s)].map(|(u, v)| frame.to_world(&Point2::new(u, v)));
    let normal = Unit::new_normalize(*outward);
    Ok(Fiducial {
        marker_id,
        surface_id,
        parent_surface_id: parent,
        size_m,
        center_world: center,
        corners_world,
        normal,
    })
}

/// Pose at `distance` metres in front of `center` along `outward`, looking
/// straight at it (fronto-parallel), image up = world z where possible.
pub fn fronto_parallel_pose(center: &Point3<f64>, outward: &Vector3<f64>, distance: f64) -> Option<Isometry3<f64>> {
    let n = outward.try_normalize(1e-12)?;
    let up = if n.z.abs() > 0.99 { Vector3::y() } else { Vector3::z() };
    look_at(&(center + n * distance), center, &up)
}

/// `n` poses on a horizontal circle of `radius` around `target` at height
/// `eye_z`, from angle `start_rad` over `arc_rad` (counter-clockwise seen from
/// above), all looking at `target`. World z is up.
pub fn orbit_trajectory(
    target: &Point3<f64>,
    radius: f64,
    eye_z: f64,
    n: usize,
    start_rad: f64,
    arc_rad: f64,
) -> Vec<Isometry3<f64>> {
    let full = (arc_rad.abs() - std::f64::consts::TAU).abs() < 1e-9;
    let denom = if full || n < 2 { n.max(1) as f64 } else { (n - 1) as f64 };
    (0..n)
        .filter_map(|i| {
            let a = start_rad + arc_rad * i as f64 / denom;
            let eye = Point3::new(target.x + radius * a.cos(), target.y + radius * a.sin(), eye_z);
            look_at(&eye, target, &Vector3::z())
        })
        .collect()
}
