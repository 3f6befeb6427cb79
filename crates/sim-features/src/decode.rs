//! JPEG/PNG decoding with a pixel budget.
//!
//! The image size is read from the PNG `IHDR` chunk or the JPEG `SOFn`
//! segment *before* decompression, so a small malicious file that declares a
//! huge canvas (decompression bomb) is rejected without allocating it. EXIF
//! orientation is ignored on purpose: the camera intrinsics sent with a
//! localization request describe the raw sensor raster.

use crate::error::DecodeError;
use opencv::core::{Mat, MatTraitConst, Vector};
use opencv::imgcodecs;

/// Default budget: 16 megapixels.
pub const DEFAULT_MAX_PIXELS: u64 = 16_000_000;

/// Container format recognised from the magic bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// JPEG (JFIF/EXIF).
    Jpeg,
    /// PNG.
    Png,
}

/// Colour layout of the decoded image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorMode {
    /// 8-bit single channel (`CV_8UC1`), what the extractors take.
    Grey,
    /// 8-bit BGR (`CV_8UC3`).
    Bgr,
}

const PNG_SIG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

/// Reads format and `(width, height)` from the header without decoding pixels.
pub fn probe(bytes: &[u8]) -> Result<(ImageFormat, u32, u32), DecodeError> {
    if bytes.is_empty() {
        return Err(DecodeError::Empty);
    }
    if bytes.starts_with(&PNG_SIG) {
        let (w, h) = png_size(bytes)?;
        Ok((ImageFormat::Png, w, h))
    } else if bytes.starts_with(&[0xFF, 0xD8]) {
        let (w, h) = jpeg_size(bytes)?;
        Ok((ImageFormat::Jpeg, w, h))
    } else {
        Err(DecodeError::UnsupportedFormat)
    }
}

fn be32(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at + 4)?;
    Some(u32::from_be_bytes([s[0], s[1], s[2], s[3]]))
}

fn be16(b: &[u8], at: usize) -> Option<u16> {
    let s = b.get(at..at + 2)?;
    Some(u16::from_be_bytes([s[0], s[1]]))
}

fn png_size(b: &[u8]) -> Result<(u32, u32), DecodeError> {
    if b.get(12..16) != Some(b"IHDR".as_slice()) {
        return Err(DecodeError::Corrupt("PNG without IHDR".into()));
    }
    match (be32(b, 16), be32(b, 20)) {
        (Some(w), Some(h)) if w > 0 && h > 0 => Ok((w, h)),
        (Some(_), Some(_)) => Err(DecodeError::Corrupt("PNG with zero size".into())),
        _ => Err(DecodeError::Corrupt("truncated PNG header".into())),
    }
}

fn jpeg_size(b: &[u8]) -> Result<(u32, u32), DecodeError> {
    let corrupt = |m: &str| DecodeError::Corrupt(m.to_string());
    let mut i = 2;
    loop {
        // Skip to the next marker (0xFF, possibly padded with fill bytes).
        if *b.get(i).ok_or_else(|| corrupt("JPEG without frame header"))? != 0xFF {
            return Err(corrupt("JPEG marker expected"));
        }
        while b.get(i) == Some(&0xFF) {
            i += 1;
        }
        let marker = *b.get(i).ok_or_else(|| corrupt("truncated JPEG marker"))?;
        i += 1;
        match marker {
            0x01 | 0xD0..=0xD7 => continue, // standalone markers
            0xD9 | 0xDA => return Err(corrupt("JPEG scan before frame header")),
            _ => {}
        }
        let len = be16(b, i).ok_or_else(|| corrupt("truncated JPEG segment"))? as usize;
        if len < 2 {
            return Err(corrupt("bad JPEG segment length"));
        }
        let is_sof = matches!(marker, 0xC0..=0xCF) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            let h = be16(b, i + 3).ok_or_else(|| corrupt("truncated SOF"))?;
            let w = be16(b, i + 5).ok_or_else(|| corrupt("truncated SOF"))?;
            if w == 0 || h == 0 {
                return Err(corrupt("JPEG with zero size (DNL not supported)"));
            }
            return Ok((u32::from(w), u32::from(h)));
        }
        i += len;
    }
}

/// Decodes JPEG/PNG `bytes` into an 8-bit grey or BGR [`Mat`], refusing
/// images with more than `max_pixels` pixels.
pub fn decode(bytes: &[u8], mode: ColorMode, max_pixels: u64) -> Result<Mat, DecodeError> {
    let (_, w, h) = probe(bytes)?;
    if u64::from(w) * u64::from(h) > max_pixels {
        return Err(DecodeError::TooManyPixels { width: w, height: h, max_pixels });
    }
    let flags = imgcodecs::IMREAD_IGNORE_ORIENTATION
        | match mode {
            ColorMode::Grey => imgcodecs::IMREAD_GRAYSCALE,
            ColorMode::Bgr => imgcodecs::IMREAD_COLOR,
        };
    let buf = Vector::<u8>::from_slice(bytes);
    let mat = imgcodecs::imdecode(&buf, flags).map_err(|e| DecodeError::Corrupt(e.message.clone()))?;
    if mat.empty() {
        return Err(DecodeError::Corrupt("decoder returned no image".into()));
    }
    if mat.cols() as i64 != i64::from(w) || mat.rows() as i64 != i64::from(h) {
        return Err(DecodeError::Corrupt(format!("header says {w}x{h}, decoded {}x{}", mat.cols(), mat.rows())));
    }
    Ok(mat)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_empty_and_unknown() {
        assert_eq!(probe(&[]), Err(DecodeError::Empty));
        assert_eq!(probe(b"GIF89a..."), Err(DecodeError::UnsupportedFormat));
    }

    #[test]
    fn truncated_headers_are_corrupt() {
        assert!(matches!(probe(&PNG_SIG), Err(DecodeError::Corrupt(_))));
        assert!(matches!(probe(&[0xFF, 0xD8, 0xFF]), Err(DecodeError::Corrupt(_))));
    }
}
