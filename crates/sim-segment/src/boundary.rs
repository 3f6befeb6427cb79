//! Boundary extraction (thesis §3.3: `findContours`, Suzuki & Abe 1985 border following)
//! with holes, simplified by Douglas-Peucker (`approxPolyDP`), returned as plain Rust types.

use opencv::core::{Point, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::cvutil;
use crate::error::SegmentError;
use crate::types::Mask;

/// One connected object region: outer boundary, its holes and its pixel area.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Region {
    /// Exterior polygon (pixel coordinates, not closed: last != first).
    pub exterior: Vec<(f64, f64)>,
    /// Hole polygons.
    pub holes: Vec<Vec<(f64, f64)>>,
    /// Object pixels of this region (holes excluded), counted on the mask.
    pub pixel_area: u64,
}

fn simplify(c: &Vector<Point>, tol: f64) -> Result<Vec<(f64, f64)>, SegmentError> {
    let pts = if tol > 0.0 {
        let mut out = Vector::<Point>::new();
        imgproc::approx_poly_dp(c, &mut out, tol, true)?;
        out
    } else {
        c.clone()
    };
    Ok(pts.iter().map(|p| (p.x as f64, p.y as f64)).collect())
}

/// Extract regions of `mask` with `RETR_CCOMP` (two-level hierarchy: exteriors and holes);
/// polygons simplified with tolerance `tol` px (0 = keep every boundary pixel).
/// Regions are sorted by decreasing pixel area.
pub fn extract_regions(mask: &Mask, tol: f64) -> Result<Vec<Region>, SegmentError> {
    let m = cvutil::mask_to_mat(mask)?;
    let mut contours = Vector::<Vector<Point>>::new();
    let mut hier = Vector::<opencv::core::Vec4i>::new();
    imgproc::find_contours_with_hierarchy(
        &m,
        &mut contours,
        &mut hier,
        imgproc::RETR_CCOMP,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(0, 0),
    )?;
    // Pixel area per outer contour: label the mask's 8-connected components
    // (findContours traces 8-connected objects) and attribute each component to the
    // outer contour whose first point lies in it.
    let mut labels = opencv::core::Mat::default();
    imgproc::connected_components(&m, &mut labels, 8, opencv::core::CV_32S)?;
    let lab = labels.data_typed::<i32>()?;
    let mut comp_area = std::collections::HashMap::<i32, u64>::new();
    for &l in lab {
        if l > 0 {
            *comp_area.entry(l).or_default() += 1;
        }
    }
    let w = mask.width() as usize;
    let mut regions = Vec::new();
    for i in 0..contours.len() {
        let hi = hier.get(i)?;
        if hi[3] >= 0 {
            continue; // a hole; attached to its parent below
        }
        let c = contours.get(i)?;
        let first = c.get(0)?;
        let l = lab[first.y as usize * w + first.x as usize];
        let mut holes = Vec::new();
        let mut child = hi[2];
        while child >= 0 {
            holes.push(simplify(&contours.get(child as usize)?, tol)?);
            child = hier.get(child as usize)?[0];
        }
        regions.push(Region {
            exterior: simplify(&c, tol)?,
            holes,
            pixel_area: comp_area.get(&l).copied().unwrap_or(0),
        });
    }
    regions.sort_by_key(|r| std::cmp::Reverse(r.pixel_area));
    Ok(regions)
}
