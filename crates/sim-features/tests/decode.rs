//! Decoding: round trip, empty, corrupt, pixel budget.

use opencv::core::{CV_8UC3, Mat, Scalar, Vector};
use opencv::prelude::*;
use sim_features::{ColorMode, DEFAULT_MAX_PIXELS, DecodeError, ImageFormat, decode, probe};

fn encoded(ext: &str, w: i32, h: i32) -> Vec<u8> {
    let img = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::new(10.0, 120.0, 250.0, 0.0)).expect("mat");
    let mut buf = Vector::<u8>::new();
    opencv::imgcodecs::imencode(ext, &img, &mut buf, &Vector::new()).expect("encode");
    buf.to_vec()
}

#[test]
fn png_and_jpeg_round_trip() {
    for (ext, fmt) in [(".png", ImageFormat::Png), (".jpg", ImageFormat::Jpeg)] {
        let b = encoded(ext, 64, 48);
        assert_eq!(probe(&b), Ok((fmt, 64, 48)));
        let g = decode(&b, ColorMode::Grey, DEFAULT_MAX_PIXELS).expect("grey");
        assert_eq!((g.cols(), g.rows(), g.channels()), (64, 48, 1));
        let c = decode(&b, ColorMode::Bgr, DEFAULT_MAX_PIXELS).expect("bgr");
        assert_eq!(c.channels(), 3);
    }
}

#[test]
fn empty_and_garbage() {
    assert_eq!(decode(&[], ColorMode::Grey, DEFAULT_MAX_PIXELS).err(), Some(DecodeError::Empty));
    assert_eq!(decode(b"hello world", ColorMode::Grey, DEFAULT_MAX_PIXELS).err(), Some(DecodeError::UnsupportedFormat));
}

#[test]
fn truncated_and_corrupted_files_are_corrupt() {
    for ext in [".png", ".jpg"] {
        let b = encoded(ext, 64, 48);
        for cut in [10, 30, b.len() / 2] {
            let r = decode(&b[..cut], ColorMode::Grey, DEFAULT_MAX_PIXELS);
            assert!(matches!(r, Err(DecodeError::Corrupt(_))), "{ext} cut at {cut}: {r:?}");
        }
    }
    let mut b = encoded(".png", 64, 48);
    let n = b.len();
    b[40..n - 12].iter_mut().for_each(|v| *v = 0x5A);
    assert!(matches!(decode(&b, ColorMode::Grey, DEFAULT_MAX_PIXELS), Err(DecodeError::Corrupt(_))));
}

#[test]
fn pixel_budget_is_checked_before_decoding() {
    let b = encoded(".jpg", 64, 48);
    assert_eq!(
        decode(&b, ColorMode::Grey, 1000).err(),
        Some(DecodeError::TooManyPixels { width: 64, height: 48, max_pixels: 1000 })
    );
    // A PNG header declaring 100000 x 100000 pixels with no data behind it.
    let mut bomb = encoded(".png", 8, 8);
    bomb[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    bomb[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    assert!(matches!(decode(&bomb, ColorMode::Grey, DEFAULT_MAX_PIXELS), Err(DecodeError::TooManyPixels { .. })));
}
