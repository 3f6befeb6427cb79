//! Plausibility of a mask as a defect: the ceiling the service puts on every
//! backend's `quality`. A mask that covers most of the frame, or runs along most
//! of the image border, is almost never a defect (issue 16: one click returned
//! a mask over 93 % of a frame whose defect covered 0.5 %); such a mask gets a
//! quality near 0, so a UI can say "this did not work" instead of showing it.

use crate::types::Mask;

/// Frame coverage from which quality starts to drop, and at which it is 0.
pub const COVERAGE_RANGE: (f64, f64) = (0.35, 0.6);
/// Share of border pixels in the mask from which quality starts to drop, and at which it is 0.
pub const BORDER_RANGE: (f64, f64) = (0.25, 0.5);

fn ramp(v: f64, (lo, hi): (f64, f64)) -> f64 {
    ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// Share of the frame the mask covers and share of the image border it touches.
pub fn coverage(mask: &Mask) -> (f64, f64) {
    let (w, h) = (mask.width(), mask.height());
    let n = f64::from(w) * f64::from(h);
    let area = mask.area() as f64 / n.max(1.0);
    let mut border = 0u64;
    let mut total = 0u64;
    for x in 0..w {
        for y in [0, h - 1] {
            border += u64::from(mask.get(x, y));
            total += 1;
        }
    }
    for y in 1..h.saturating_sub(1) {
        for x in [0, w - 1] {
            border += u64::from(mask.get(x, y));
            total += 1;
        }
    }
    (area, border as f64 / total.max(1) as f64)
}

/// 1 for a compact mask inside the frame, falling to 0 as it covers most of the
/// frame ([`COVERAGE_RANGE`]) or most of the border ([`BORDER_RANGE`]).
pub fn plausibility(mask: &Mask) -> f32 {
    let (area, border) = coverage(mask);
    ((1.0 - ramp(area, COVERAGE_RANGE)) * (1.0 - ramp(border, BORDER_RANGE))) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_filling_masks_are_implausible() {
        let full = Mask::from_bytes(40, 30, vec![1; 1200]).expect("mask");
        assert_eq!(plausibility(&full), 0.0);
        let mut small = Mask::zeros(40, 30);
        for y in 10..20 {
            for x in 10..20 {
                small.data_mut()[y * 40 + x] = 1;
            }
        }
        assert_eq!(plausibility(&small), 1.0);
        assert_eq!(coverage(&small), (100.0 / 1200.0, 0.0));
    }
}
