//! Crack size from a mask (inspection manuals grade cracks by width; thesis
//! §3.3.1 for the ray casting): Zhang-Suen centreline, ray-cast onto the mesh
//! (Eq. 3.3, Algorithm 1), length as the sum
//! of 3D segment lengths, and width per centreline pixel from the distance
//! transform.
//!
//! * **Length.** Each skeleton branch (between end points / junctions) is
//!   simplified with Douglas-Peucker at [`DP_TOLERANCE_PX`] (an 8-connected
//!   pixel chain overestimates oblique lines by up to 8%), its vertices are ray
//!   cast and the 3D distances between consecutive hits summed. Thinning erodes
//!   each free end by `d_edge` (the end pixel's distance to the mask edge), so
//!   `d_edge · GSD` is added back at every end point. Spurs shorter than the
//!   local half-width at a junction are thinning artefacts and are dropped.
//! * **Width.** At skeleton pixel `p` with distance transform `d(p)` (pixel
//!   centre to the nearest background pixel centre), the distance to the mask
//!   edge is `d_edge = d − ½` and the local width is `w = 2 · d_edge · GSD(p)`,
//!   with `GSD(p) = |X_p − C| / f` from the pixel's own ray; the **max** width
//!   is the largest of these. The digital `d` reads one pixel short on cracks
//!   an even number of pixels wide (−½ px on average), so the **mean** width is
//!   taken as area over length, `N_mask · ḡ² / L` (`ḡ` the mean centreline GSD),
//!   which has no such bias; it falls back to the mean of `w` if `L = 0`.
//!   Both assume the crack is seen roughly fronto-parallel across its width.

use std::io::Cursor;

use nalgebra::{Point2, Point3};
use sim_geometry::bvh::Bvh;

use crate::MeasureError;
use crate::raycast::{PosedCamera, cast_pixels};
use crate::skeleton::{Branch, Mask, Outside, distance_transform, douglas_peucker, trace, zhang_suen};

/// Douglas-Peucker tolerance of the centreline, pixels.
pub const DP_TOLERANCE_PX: f64 = 1.0;

/// Crack size: centreline length and widths.
#[derive(Debug, Clone, PartialEq)]
pub struct CrackMeasurement {
    pub length_m: f64,
    pub max_width_mm: f64,
    pub mean_width_mm: f64,
    /// Centreline pixels after thinning (and spur pruning).
    pub skeleton_pixels: usize,
    /// Rays cast (width rays + length vertices) and those that missed.
    pub rays_total: usize,
    pub rays_missed: usize,
}

/// Decodes a PNG mask (any colour type / bit depth; first channel ≥ 128 is
/// crack). The size must match `width x height`; at most `max_pixels` pixels
/// are decoded (the header is checked before any allocation).
pub fn decode_mask(png_bytes: &[u8], width: u32, height: u32, max_pixels: u64) -> Result<Mask, MeasureError> {
    let mut decoder = png::Decoder::new(Cursor::new(png_bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| MeasureError::Mask(format!("not a readable PNG: {e}")))?;
    let (w, h) = (reader.info().width, reader.info().height);
    let pixels = u64::from(w) * u64::from(h);
    if pixels > max_pixels {
        return Err(MeasureError::MaskTooLarge { pixels, max: max_pixels });
    }
    if (w, h) != (width, height) {
        return Err(MeasureError::Mask(format!("{w}x{h} does not match the camera's {width}x{height}")));
    }
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).map_err(|e| MeasureError::Mask(format!("corrupt PNG: {e}")))?;
    let channels = reader.output_color_type().0.samples();
    let (w, h) = (w as usize, h as usize);
    let mut mask = Mask::new(w, h);
    for y in 0..h {
        let row = buf.get(y * frame.line_size..(y + 1) * frame.line_size).unwrap_or(&[]);
        for x in 0..w {
            mask.data[y * w + x] = row.get(x * channels).is_some_and(|&v| v >= 128);
        }
    }
    Ok(mask)
}

fn px(i: usize, w: usize) -> Point2<f64> {
    Point2::new((i % w) as f64, (i / w) as f64)
}

/// Measures the crack in `mask` on the mesh of `bvh` (see the module docs).
pub fn measure_crack(bvh: &Bvh, cam: &PosedCamera, mask: &Mask) -> Result<CrackMeasurement, MeasureError> {
    let _span = tracing::debug_span!("segmentation.measure.crack", pixels = mask.count()).entered();
    if mask.count() == 0 {
        return Err(MeasureError::Mask("the crack mask is empty".into()));
    }
    let w = mask.width;
    let dist = distance_transform(mask.width, mask.height, |i| mask.data[i], Outside::Background);
    let mut skel = zhang_suen(mask);
    let mut branches = trace(&skel);
    // Prune thinning spurs: end-to-junction branches no longer than the junction's half-width.
    if branches.len() > 1 {
        let spur = |b: &Branch| {
            let (end, junction) = match b.end_degrees {
                [1, j] if j >= 3 => (b.pixels.len(), b.pixels[b.pixels.len() - 1]),
                [j, 1] if j >= 3 => (b.pixels.len(), b.pixels[0]),
                _ => return false,
            };
            (end as f64) <= dist[junction] + 1.0
        };
        let (spurs, kept): (Vec<_>, Vec<_>) = branches.into_iter().partition(spur);
        for b in &spurs {
            for &i in &b.pixels[1..b.pixels.len() - 1] {
                skel.data[i] = false;
            }
            let end = if b.end_degrees[0] == 1 { b.pixels[0] } else { b.pixels[b.pixels.len() - 1] };
            skel.data[end] = false;
        }
        branches = if spurs.is_empty() { kept } else { trace(&skel) };
    }
    let f = cam.focal_px();
    let centre = cam.center();
    let (mut rays_total, mut rays_missed) = (0usize, 0usize);

    // Widths at every centreline pixel.
    let on: Vec<usize> = (0..skel.data.len()).filter(|&i| skel.data[i]).collect();
    let hits = cast_pixels(bvh, cam, &on.iter().map(|&i| px(i, w)).collect::<Vec<_>>());
    rays_total += on.len();
    let mut widths = Vec::with_capacity(on.len());
    let mut gsd_at = std::collections::HashMap::with_capacity(on.len());
    for (&i, hit) in on.iter().zip(&hits) {
        match hit {
            Some(p) => {
                let gsd = (p - centre).norm() / f;
                gsd_at.insert(i, gsd);
                widths.push(2.0 * (dist[i] - 0.5).max(0.5) * gsd);
            }
            None => rays_missed += 1,
        }
    }
    if widths.is_empty() {
        return Err(MeasureError::SurfaceNotCovered { hits: 0, total: on.len() });
    }

    // Length along simplified branches.
    let mut length_m = 0.0;
    for b in &branches {
        let pts: Vec<(f64, f64)> = b.pixels.iter().map(|&i| ((i % w) as f64, (i / w) as f64)).collect();
        let keep = douglas_peucker(&pts, DP_TOLERANCE_PX);
        let verts: Vec<Point2<f64>> = keep.iter().map(|&k| Point2::new(pts[k].0, pts[k].1)).collect();
        let cast = cast_pixels(bvh, cam, &verts);
        rays_total += cast.len();
        rays_missed += cast.iter().filter(|c| c.is_none()).count();
        let hit_pts: Vec<Point3<f64>> = cast.into_iter().flatten().collect();
        length_m += hit_pts.windows(2).map(|s| (s[1] - s[0]).norm()).sum::<f64>();
        for (end, &deg) in [b.pixels[0], b.pixels[b.pixels.len() - 1]].iter().zip(&b.end_degrees) {
            if deg <= 1 {
                length_m += (dist[*end] - 0.5).max(0.0) * gsd_at.get(end).copied().unwrap_or(0.0);
            }
        }
    }
    let max_w = widths.iter().copied().fold(0.0, f64::max);
    let mean_gsd = gsd_at.values().sum::<f64>() / gsd_at.len().max(1) as f64;
    let mean_w = if length_m > 0.0 {
        mask.count() as f64 * mean_gsd * mean_gsd / length_m
    } else {
        widths.iter().sum::<f64>() / widths.len() as f64
    };
    Ok(CrackMeasurement {
        length_m,
        max_width_mm: max_w * 1e3,
        mean_width_mm: mean_w * 1e3,
        skeleton_pixels: on.len(),
        rays_total,
        rays_missed,
    })
}
