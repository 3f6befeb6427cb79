//! Input validation shared by all backends.

use crate::error::SegmentError;
use crate::types::SegmentInput;

/// Default pixel budget: 4096 x 4096 (16.7 MP).
pub const DEFAULT_PIXEL_BUDGET: u64 = 4096 * 4096;

/// Check seeds, previous mask and ROI against the image; `budget` caps width*height.
pub fn validate(input: &SegmentInput<'_>, budget: u64) -> Result<(), SegmentError> {
    let (w, h) = (input.image.width(), input.image.height());
    if w == 0 || h == 0 {
        return Err(SegmentError::BadImage(format!("{w}x{h}")));
    }
    let pixels = w as u64 * h as u64;
    if pixels > budget {
        return Err(SegmentError::TooLarge { pixels, budget });
    }
    if input.seeds.is_empty() {
        return Err(SegmentError::NoSeeds);
    }
    for s in input.seeds {
        if s.x >= w || s.y >= h {
            return Err(SegmentError::SeedOutOfRange { x: s.x, y: s.y, width: w, height: h });
        }
    }
    if !input.seeds.iter().any(|s| s.is_positive()) {
        return Err(SegmentError::NoPositiveSeed);
    }
    if let Some(m) = input.prev_mask
        && (m.width() != w || m.height() != h)
    {
        return Err(SegmentError::MaskSize { got_w: m.width(), got_h: m.height(), want_w: w, want_h: h });
    }
    if let Some(r) = input.roi {
        if r.width == 0 || r.height == 0 {
            return Err(SegmentError::BadRoi("empty".into()));
        }
        if r.x as u64 + r.width as u64 > w as u64 || r.y as u64 + r.height as u64 > h as u64 {
            return Err(SegmentError::BadRoi(format!("{r:?} exceeds {w}x{h}")));
        }
        if !input.seeds.iter().any(|s| s.is_positive() && r.contains(s.x, s.y)) {
            return Err(SegmentError::BadRoi("no positive seed inside".into()));
        }
    }
    Ok(())
}
