//! Image and mask codecs of a `Segment` call. Sizes are read from the PNG /
//! JPEG header before any pixel is decoded, so an over-budget image costs no
//! memory. Error messages name the request field they are about.

use opencv::core::Vector;
use opencv::imgcodecs;
use opencv::prelude::*;

use crate::cvutil;
use crate::error::SegmentError;
use crate::types::{Image, Mask};

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The encoding a message declares for its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Png,
    Jpeg,
}

/// Why encoded bytes cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Not an image, the wrong format, or corrupt (the message names the field).
    #[error("{0}")]
    Invalid(String),
    /// The decoded image would exceed the pixel budget.
    #[error("{field}: {width}x{height} = {pixels} pixels exceeds the budget of {budget}")]
    TooLarge { field: &'static str, width: u32, height: u32, pixels: u64, budget: u64 },
    /// Converting the decoded pixels failed.
    #[error(transparent)]
    Segment(#[from] SegmentError),
}

fn sniff(data: &[u8]) -> Option<Encoding> {
    if data.starts_with(PNG_MAGIC) {
        Some(Encoding::Png)
    } else if data.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some(Encoding::Jpeg)
    } else {
        None
    }
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(d: &[u8]) -> Option<(u32, u32)> {
    let ihdr = d.get(8..24)?;
    if &ihdr[4..8] != b"IHDR" {
        return None;
    }
    let be = |s: &[u8]| u32::from_be_bytes([s[0], s[1], s[2], s[3]]);
    Some((be(&ihdr[8..12]), be(&ihdr[12..16])))
}

/// Width and height from a JPEG's first SOFn segment.
fn jpeg_size(d: &[u8]) -> Option<(u32, u32)> {
    let mut i = 2;
    while i + 4 <= d.len() {
        if d[i] != 0xFF {
            return None;
        }
        let m = d[i + 1];
        if m == 0xFF {
            i += 1; // fill byte
            continue;
        }
        if m == 0x01 || (0xD0..=0xD8).contains(&m) {
            i += 2; // markers without a length
            continue;
        }
        let len = usize::from(u16::from_be_bytes([d[i + 2], d[i + 3]]));
        if len < 2 || m == 0xDA {
            return None; // malformed, or scan data before any frame header
        }
        if (0xC0..=0xCF).contains(&m) && !matches!(m, 0xC4 | 0xC8 | 0xCC) {
            let s = d.get(i + 5..i + 9)?; // after the precision byte: height, width
            return Some((u32::from(u16::from_be_bytes([s[2], s[3]])), u32::from(u16::from_be_bytes([s[0], s[1]]))));
        }
        i += 2 + len;
    }
    None
}

/// The format and size the bytes declare, checked against the declared encoding.
fn header(field: &str, declared: Encoding, data: &[u8]) -> Result<(Encoding, u32, u32), CodecError> {
    let fmt = sniff(data).ok_or_else(|| CodecError::Invalid(format!("{field}.data: not a PNG or JPEG image")))?;
    if fmt != declared {
        return Err(CodecError::Invalid(format!("{field}: encoding says {declared:?} but the data is {fmt:?}")));
    }
    let size = match fmt {
        Encoding::Png => png_size(data),
        Encoding::Jpeg => jpeg_size(data),
    };
    match size {
        Some((w, h)) if w > 0 && h > 0 => Ok((fmt, w, h)),
        _ => Err(CodecError::Invalid(format!("{field}.data: corrupt {fmt:?} header"))),
    }
}

fn imdecode(field: &str, data: &[u8], flags: i32, w: u32, h: u32) -> Result<opencv::core::Mat, CodecError> {
    let buf = Vector::<u8>::from_slice(data);
    // A corrupt body makes OpenCV return an empty Mat (or, for some codecs, an error).
    let m = imgcodecs::imdecode(&buf, flags | imgcodecs::IMREAD_IGNORE_ORIENTATION)
        .map_err(|e| CodecError::Invalid(format!("{field}.data: cannot decode: {}", e.message)))?;
    if m.empty() || m.cols() as u32 != w || m.rows() as u32 != h {
        return Err(CodecError::Invalid(format!("{field}.data: corrupt image (cannot decode the {w}x{h} pixels)")));
    }
    Ok(m)
}

/// Decodes a PNG / JPEG colour image (EXIF orientation ignored: pixels as
/// stored, matching the camera intrinsics); more than `budget` pixels is
/// [`CodecError::TooLarge`].
pub fn decode_image(field: &'static str, encoding: Encoding, data: &[u8], budget: u64) -> Result<Image, CodecError> {
    let (_, w, h) = header(field, encoding, data)?;
    let pixels = u64::from(w) * u64::from(h);
    if pixels > budget {
        return Err(CodecError::TooLarge { field, width: w, height: h, pixels, budget });
    }
    let m = imdecode(field, data, imgcodecs::IMREAD_COLOR, w, h)?;
    Ok(cvutil::image_from_mat(&m)?)
}

/// Decodes a PNG mask of exactly `w` x `h` pixels; any non-zero value is
/// object (0/255 and 0/1 masks both work).
pub fn decode_mask(field: &str, encoding: Encoding, data: &[u8], w: u32, h: u32) -> Result<Mask, CodecError> {
    let (fmt, mw, mh) = header(field, encoding, data)?;
    if fmt != Encoding::Png {
        return Err(CodecError::Invalid(format!("{field}.encoding: masks must be PNG")));
    }
    if (mw, mh) != (w, h) {
        return Err(CodecError::Invalid(format!("{field}: mask is {mw}x{mh}, the image is {w}x{h}")));
    }
    let m = imdecode(field, data, imgcodecs::IMREAD_GRAYSCALE, w, h)?;
    let (_, _, data) = cvutil::gray_from_mat(&m)?;
    Ok(Mask::from_bytes(w, h, data)?)
}

/// Decodes a 0/255 mask PNG (as returned in `SegmentResponse.mask`) of any size.
pub fn decode_mask_png(data: &[u8]) -> Result<Mask, CodecError> {
    let (_, w, h) = header("mask", Encoding::Png, data)?;
    decode_mask("mask", Encoding::Png, data, w, h)
}

fn encode_png(m: &opencv::core::Mat) -> Result<Vec<u8>, SegmentError> {
    let mut buf = Vector::<u8>::new();
    if !imgcodecs::imencode(".png", m, &mut buf, &Vector::new())? {
        return Err(SegmentError::BadImage("PNG encoding failed".into()));
    }
    Ok(buf.to_vec())
}

/// Encodes a mask as an 8-bit grey PNG, 0 background and 255 object.
pub fn encode_mask(mask: &Mask) -> Result<Vec<u8>, SegmentError> {
    encode_png(&cvutil::mask_to_mat(mask)?)
}

/// Encodes a BGR image as a colour PNG (for clients such as `sim-bench`).
pub fn encode_image(img: &Image) -> Result<Vec<u8>, SegmentError> {
    encode_png(&cvutil::image_to_mat(img)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_sizes() {
        let mask = Mask::from_bytes(7, 5, vec![1; 35]).expect("mask");
        let png = encode_mask(&mask).expect("png");
        assert_eq!(png_size(&png), Some((7, 5)));
        assert_eq!(decode_mask_png(&png).expect("decode"), mask);
        let m = cvutil::mask_to_mat(&mask).expect("mat");
        let mut jpg = Vector::<u8>::new();
        imgcodecs::imencode(".jpg", &m, &mut jpg, &Vector::new()).expect("jpg");
        assert_eq!(jpeg_size(&jpg.to_vec()), Some((7, 5)));
        assert_eq!(jpeg_size(&[0xFF, 0xD8, 0xFF, 0xDA, 0, 2]), None);
        assert_eq!(png_size(&png[..12]), None);
        assert!(matches!(decode_image("image", Encoding::Jpeg, &png, 100), Err(CodecError::Invalid(_))));
        assert!(matches!(decode_image("image", Encoding::Png, &png, 34), Err(CodecError::TooLarge { pixels: 35, .. })));
    }
}
