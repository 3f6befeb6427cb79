//! Whether a measurement is one defect's size (issue 16: a mask spilled over a
//! wall measured 92 m² for a 0.63 m² defect, and nothing said so). Three checks
//! on a finished [`AreaMeasurement`]:
//! * **one surface patch**: the boundary's plane rms residual is at most
//!   [`RESIDUAL_GSD_FACTOR`] ground sample distances (a boundary pixel is good to
//!   about one GSD; a residual ten times larger means the points lie on
//!   different surfaces, e.g. wall and ground);
//! * **not the whole view**: the region covers at most [`VISIBLE_SHARE`] of the
//!   surface visible in the image, estimated on a [`GRID`] of pixel rays;
//! * **rays hit**: at most [`MISSED_SHARE`] of the boundary rays missed.

use nalgebra::Point2;
use sim_geometry::bvh::Bvh;

use crate::area::AreaMeasurement;
use crate::raycast::{self, PosedCamera};

/// Plane residual above this many ground sample distances: not one surface patch.
pub const RESIDUAL_GSD_FACTOR: f64 = 10.0;
/// Share of the visible surface above which a region is the view, not a defect.
pub const VISIBLE_SHARE: f64 = 0.5;
/// Share of missed boundary rays above which the boundary is not on the surface.
pub const MISSED_SHARE: f64 = 0.5;
/// Columns and rows of the ray grid that estimates the visible surface.
pub const GRID: (u32, u32) = (48, 36);

/// What [`check`] found; every flag false = plausible.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plausibility {
    /// Plane residual far above the GSD.
    pub not_one_surface: bool,
    /// The region covers most of the visible surface.
    pub covers_visible_surface: bool,
    /// Most boundary rays missed.
    pub rays_missed: bool,
    /// Share of the visible surface inside the boundary (grid estimate).
    pub visible_share: f64,
    /// Human-readable reasons, empty when plausible.
    pub detail: String,
}

impl Plausibility {
    /// True when no flag is set.
    pub fn plausible(&self) -> bool {
        !(self.not_one_surface || self.covers_visible_surface || self.rays_missed)
    }
}

/// Even-odd point-in-polygon test.
fn inside(p: &Point2<f64>, ring: &[Point2<f64>]) -> bool {
    let mut c = false;
    let n = ring.len();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + n - 1) % n]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            c = !c;
        }
    }
    c
}

/// Checks measurement `m` of the boundary `exterior_px` / `holes_px`
/// (camera-model pixels, as given to [`crate::measure_area`]) seen by `cam` on `bvh`.
pub fn check(
    bvh: &Bvh,
    cam: &PosedCamera,
    exterior_px: &[Point2<f64>],
    holes_px: &[Vec<Point2<f64>>],
    m: &AreaMeasurement,
) -> Plausibility {
    let mut out = Plausibility::default();
    let mut why = Vec::new();
    let limit = RESIDUAL_GSD_FACTOR * m.gsd_m_per_px;
    if m.plane_rms_residual_m > limit {
        out.not_one_surface = true;
        why.push(format!(
            "the boundary's plane residual {:.3} m is above {RESIDUAL_GSD_FACTOR} GSD ({:.3} m): not one surface patch",
            m.plane_rms_residual_m, limit
        ));
    }
    let (gw, gh) = GRID;
    let (w, h) = (f64::from(cam.camera.width), f64::from(cam.camera.height));
    let grid: Vec<Point2<f64>> = (0..gh)
        .flat_map(|j| (0..gw).map(move |i| (i, j)))
        .map(|(i, j)| {
            Point2::new((f64::from(i) + 0.5) * w / f64::from(gw) - 0.5, (f64::from(j) + 0.5) * h / f64::from(gh) - 0.5)
        })
        .collect();
    let hits = raycast::cast_pixels(bvh, cam, &grid);
    let (mut visible, mut covered) = (0usize, 0usize);
    for (p, hit) in grid.iter().zip(&hits) {
        if hit.is_some() {
            visible += 1;
            if inside(p, exterior_px) && !holes_px.iter().any(|hole| inside(p, hole)) {
                covered += 1;
            }
        }
    }
    out.visible_share = covered as f64 / visible.max(1) as f64;
    if out.visible_share > VISIBLE_SHARE {
        out.covers_visible_surface = true;
        why.push(format!(
            "the region covers {:.0} % of the surface visible in the image (above {:.0} %): a spilled mask, not a defect",
            100.0 * out.visible_share,
            100.0 * VISIBLE_SHARE
        ));
    }
    let missed = m.rays_missed as f64 / m.rays_total.max(1) as f64;
    if missed > MISSED_SHARE {
        out.rays_missed = true;
        why.push(format!("{} of {} boundary rays missed the surface", m.rays_missed, m.rays_total));
    }
    out.detail = why.join("; ");
    out
}
