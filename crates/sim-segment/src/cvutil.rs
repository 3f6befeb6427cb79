//! Conversions between the crate's owned buffers and `opencv::core::Mat`, plus image I/O.

use opencv::core::{self, Mat, Scalar};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use std::path::Path;

use crate::error::SegmentError;
use crate::types::{Image, Mask};

/// Copy a `CV_8UC3` (BGR) or `CV_8UC1` (grey, replicated) Mat into an owned [`Image`].
pub fn image_from_mat(m: &Mat) -> Result<Image, SegmentError> {
    if m.empty() {
        return Err(SegmentError::BadImage("empty Mat".into()));
    }
    let src = match m.typ() {
        t if t == core::CV_8UC3 => m.try_clone()?,
        t if t == core::CV_8UC1 => {
            let mut o = Mat::default();
            imgproc::cvt_color_def(m, &mut o, imgproc::COLOR_GRAY2BGR)?;
            o
        }
        t if t == core::CV_8UC4 => {
            let mut o = Mat::default();
            imgproc::cvt_color_def(m, &mut o, imgproc::COLOR_BGRA2BGR)?;
            o
        }
        t => return Err(SegmentError::BadImage(format!("unsupported Mat type {t}"))),
    };
    let src = if src.is_continuous() { src } else { src.try_clone()? };
    Image::from_bgr(src.cols() as u32, src.rows() as u32, src.data_bytes()?.to_vec())
}

/// Copy an [`Image`] into a new `CV_8UC3` Mat.
pub fn image_to_mat(img: &Image) -> Result<Mat, SegmentError> {
    let mut m =
        Mat::new_rows_cols_with_default(img.height() as i32, img.width() as i32, core::CV_8UC3, Scalar::all(0.0))?;
    m.data_bytes_mut()?.copy_from_slice(img.data());
    Ok(m)
}

/// Copy raw single-channel bytes into a new `CV_8UC1` Mat.
pub fn gray_to_mat(w: u32, h: u32, data: &[u8]) -> Result<Mat, SegmentError> {
    let mut m = Mat::new_rows_cols_with_default(h as i32, w as i32, core::CV_8UC1, Scalar::all(0.0))?;
    m.data_bytes_mut()?.copy_from_slice(data);
    Ok(m)
}

/// Copy a `CV_8UC1` Mat out as (w, h, bytes).
pub fn gray_from_mat(m: &Mat) -> Result<(u32, u32, Vec<u8>), SegmentError> {
    if m.typ() != core::CV_8UC1 {
        return Err(SegmentError::BadImage(format!("want CV_8UC1, got type {}", m.typ())));
    }
    let m = m.try_clone()?; // a continuous copy
    Ok((m.cols() as u32, m.rows() as u32, m.data_bytes()?.to_vec()))
}

/// Convert a mask to a 0/255 `CV_8UC1` Mat.
pub fn mask_to_mat(mask: &Mask) -> Result<Mat, SegmentError> {
    gray_to_mat(mask.width(), mask.height(), &mask.to_u8_255())
}

/// Read a colour image from disk (any format OpenCV decodes).
pub fn load_image(path: &Path) -> Result<Image, SegmentError> {
    let m = imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_COLOR)?;
    if m.empty() {
        return Err(SegmentError::BadImage(format!("cannot read {}", path.display())));
    }
    image_from_mat(&m)
}

/// Read a mask from disk; pixels > 127 are object.
pub fn load_mask(path: &Path) -> Result<Mask, SegmentError> {
    let m = imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_GRAYSCALE)?;
    if m.empty() {
        return Err(SegmentError::BadImage(format!("cannot read {}", path.display())));
    }
    let (w, h, d) = gray_from_mat(&m)?;
    Mask::from_bytes(w, h, d.into_iter().map(|v| u8::from(v > 127)).collect())
}

/// Resize a single-channel byte map with the given OpenCV interpolation.
pub fn resize_gray(w: u32, h: u32, data: &[u8], nw: u32, nh: u32, interp: i32) -> Result<Vec<u8>, SegmentError> {
    if (w, h) == (nw, nh) {
        return Ok(data.to_vec());
    }
    let src = gray_to_mat(w, h, data)?;
    let mut dst = Mat::default();
    imgproc::resize(&src, &mut dst, core::Size::new(nw as i32, nh as i32), 0.0, 0.0, interp)?;
    Ok(gray_from_mat(&dst)?.2)
}

/// Resize a float map (bilinear).
pub fn resize_f32(w: u32, h: u32, data: &[f32], nw: u32, nh: u32) -> Result<Vec<f32>, SegmentError> {
    if (w, h) == (nw, nh) {
        return Ok(data.to_vec());
    }
    let mut src = Mat::new_rows_cols_with_default(h as i32, w as i32, core::CV_32FC1, Scalar::all(0.0))?;
    src.data_typed_mut::<f32>()?.copy_from_slice(data);
    let mut dst = Mat::default();
    imgproc::resize(&src, &mut dst, core::Size::new(nw as i32, nh as i32), 0.0, 0.0, imgproc::INTER_LINEAR)?;
    Ok(dst.data_typed::<f32>()?.to_vec())
}
