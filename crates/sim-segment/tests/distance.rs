//! The one distance transform (`sim_measure::distance_transform`, exact, f64)
//! gives what OpenCV's precise L2 `distanceTransform` gave the click
//! simulation and the boundary F-score before it replaced it: the same `f32`
//! values, bit for bit, on random masks (edges not background).

use opencv::core::{self, Mat, Scalar};
use opencv::imgproc;
use opencv::prelude::*;
use sim_measure::{Outside, distance_transform};

fn opencv_dt(w: usize, h: usize, bin: &[u8]) -> Vec<f32> {
    let mut src = Mat::new_rows_cols_with_default(h as i32, w as i32, core::CV_8UC1, Scalar::all(0.0)).expect("mat");
    src.data_bytes_mut().expect("bytes").copy_from_slice(bin);
    let mut dst = Mat::default();
    imgproc::distance_transform(&src, &mut dst, imgproc::DIST_L2, imgproc::DIST_MASK_PRECISE, core::CV_32F)
        .expect("distanceTransform");
    dst.data_typed::<f32>().expect("f32").to_vec()
}

#[test]
fn matches_opencv_precise_l2_bit_for_bit() {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    for (w, h, density) in [(64, 48, 2), (97, 31, 8), (200, 150, 60), (5, 300, 3), (320, 240, 400)] {
        let bin: Vec<u8> = (0..w * h)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                if (s >> 33).is_multiple_of(density) { 0 } else { 255 }
            })
            .collect();
        assert!(bin.contains(&0));
        let want = opencv_dt(w, h, &bin);
        let got = distance_transform(w, h, |i| bin[i] != 0, Outside::Ignored);
        for (i, (g, o)) in got.iter().zip(&want).enumerate() {
            assert_eq!((*g as f32).to_bits(), o.to_bits(), "{w}x{h} pixel {i}: {g} vs {o}");
        }
    }
}
