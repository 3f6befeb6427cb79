//! The images a caller sends: encoded colour images and registered depth
//! images, decoded under a pixel budget and checked against their camera.

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use sim_features::{ColorMode, ImageFormat};
use sim_geometry::camera::PinholeCamera;

use crate::Error;

/// An encoded (JPEG or PNG) image. Decoding reads the format from the bytes;
/// `format` is what the caller declared.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EncodedImage {
    pub format: ImageFormat,
    pub data: Vec<u8>,
}

/// How a depth image's bytes encode depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthEncoding {
    /// Little-endian `u16` per pixel, `units_per_metre` units per metre, 0 = none.
    RawU16Le,
    /// Little-endian `f32` metres per pixel; non-finite or <= 0 = none.
    RawF32Le,
    /// A 16-bit greyscale PNG in `units_per_metre` units, 0 = none.
    Png16,
}

/// A depth image registered to a colour image (same size, same camera).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub encoding: DepthEncoding,
    pub data: Vec<u8>,
    pub width: u32,
    pub height: u32,
    /// Units per metre of the 16-bit encodings.
    pub units_per_metre: f64,
}

impl DepthImage {
    /// What can be checked before decoding: a positive size, data of the
    /// length a raw encoding needs, and a positive scale for 16-bit depth.
    pub fn check(&self, field: &str) -> Result<(), Error> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid(field, "width and height must be positive"));
        }
        if self.data.is_empty() {
            return Err(Error::invalid(&format!("{field}.data"), "empty"));
        }
        let px = u64::from(self.width) * u64::from(self.height);
        let want = match self.encoding {
            DepthEncoding::RawU16Le => Some(px * 2),
            DepthEncoding::RawF32Le => Some(px * 4),
            DepthEncoding::Png16 => None,
        };
        if let Some(want) = want.filter(|w| *w != self.data.len() as u64) {
            return Err(Error::invalid(
                &format!("{field}.data"),
                format!("{}x{} raw depth needs {want} bytes, got {}", self.width, self.height, self.data.len()),
            ));
        }
        if self.encoding != DepthEncoding::RawF32Le && !(self.units_per_metre.is_finite() && self.units_per_metre > 0.0)
        {
            return Err(Error::invalid(&format!("{field}.units_per_metre"), "must be positive for 16-bit depth"));
        }
        Ok(())
    }
}

/// Accepted depth range of anchor points in the reference camera, metres.
pub const DEPTH_RANGE_M: (f64, f64) = (0.05, 150.0);

/// Decodes an encoded image to 8-bit grey under the pixel budget
/// ([`Error::TooLarge`] above it, [`Error::Invalid`] when corrupt).
pub(crate) fn decode_grey(field: &str, img: &EncodedImage, max_pixels: u64) -> Result<Mat, Error> {
    sim_features::decode(&img.data, ColorMode::Grey, max_pixels).map_err(|e| Error::decode(field, e))
}

/// `(width, height)` of a decoded image.
pub(crate) fn mat_size(m: &Mat) -> (u32, u32) {
    (m.cols().max(0) as u32, m.rows().max(0) as u32)
}

/// [`Error::Invalid`] unless the image has the camera's size.
pub(crate) fn check_size(field: &str, img: &Mat, cam: &PinholeCamera) -> Result<(), Error> {
    let (w, h) = mat_size(img);
    if (w, h) != (cam.width, cam.height) {
        return Err(Error::invalid(
            field,
            format!("image size {w}x{h} does not match camera {}x{}", cam.width, cam.height),
        ));
    }
    Ok(())
}

/// Decodes a depth image to metres (0 = no depth). Its size must equal the
/// colour image's `size`.
pub(crate) fn depth_metres(field: &str, d: &DepthImage, size: (u32, u32), max_pixels: u64) -> Result<Vec<f32>, Error> {
    if (d.width, d.height) != size {
        return Err(Error::invalid(
            field,
            format!("depth size {}x{} does not match image size {}x{}", d.width, d.height, size.0, size.1),
        ));
    }
    let n = size.0 as usize * size.1 as usize;
    let data = format!("{field}.data");
    let le16 = |b: &[u8]| b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect::<Vec<u16>>();
    let units = d.units_per_metre;
    let scale = |v: Vec<u16>| -> Vec<f32> {
        v.into_iter().map(|u| if u == 0 { 0.0 } else { (f64::from(u) / units) as f32 }).collect()
    };
    let out: Vec<f32> = match d.encoding {
        DepthEncoding::RawU16Le => scale(le16(&d.data)),
        DepthEncoding::RawF32Le => d
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
            .collect(),
        DepthEncoding::Png16 => {
            let (fmt, w, h) = sim_features::probe(&d.data).map_err(|e| Error::decode(&data, e))?;
            if u64::from(w) * u64::from(h) > max_pixels {
                return Err(Error::TooLarge(format!(
                    "{field}: depth {w}x{h} exceeds the pixel budget of {max_pixels}"
                )));
            }
            if fmt != ImageFormat::Png || (w, h) != size {
                return Err(Error::invalid(
                    &data,
                    format!("expected a {}x{} PNG, got {fmt:?} {w}x{h}", size.0, size.1),
                ));
            }
            let buf = Vector::<u8>::from_slice(&d.data);
            let m = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_ANYDEPTH)
                .map_err(|e| Error::invalid(&data, format!("corrupt PNG: {e}")))?;
            if m.empty() || m.typ() != opencv::core::CV_16UC1 {
                return Err(Error::invalid(&data, "not a 16-bit greyscale PNG"));
            }
            let v = m.data_typed::<u16>().map_err(|e| Error::invalid(&data, e))?.to_vec();
            scale(v)
        }
    };
    if out.len() != n {
        return Err(Error::invalid(&data, format!("{} depth values for {n} pixels", out.len())));
    }
    check_scale(field, d, &out)?;
    Ok(out)
}

/// [`Error::Invalid`] when the median valid depth lies outside [`DEPTH_RANGE_M`]:
/// the depth is in the wrong unit (e.g. `units_per_metre` 1 for a TUM PNG
/// stored at 5000 units per metre gives kilometres; millimetres sent as
/// float metres give hundreds of metres). An all-zero depth is left to the
/// anchor-point count ([`Error::TooFewAnchorPoints`]).
fn check_scale(field: &str, d: &DepthImage, depth: &[f32]) -> Result<(), Error> {
    let mut valid: Vec<f32> = depth.iter().step_by(7).copied().filter(|v| *v > 0.0).collect();
    if valid.is_empty() {
        return Ok(());
    }
    let mid = valid.len() / 2;
    let median = f64::from(*valid.select_nth_unstable_by(mid, f32::total_cmp).1);
    if (DEPTH_RANGE_M.0..DEPTH_RANGE_M.1).contains(&median) {
        return Ok(());
    }
    let hint = match d.encoding {
        DepthEncoding::RawF32Le => "float depth must be in metres".to_string(),
        _ => format!("check units_per_metre ({}; TUM-style PNGs use 5000, millimetre depth 1000)", d.units_per_metre),
    };
    Err(Error::invalid(
        field,
        format!(
            "median depth {median:.3} m is outside {}..{} m, so the depth scale is wrong: {hint}",
            DEPTH_RANGE_M.0, DEPTH_RANGE_M.1
        ),
    ))
}
