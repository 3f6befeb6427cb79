//! `Segment` (thesis Ch. 3, §4.4): decode the image and the previous mask,
//! resolve the seeds (pixels, or 3D points projected by Eq. 3.2), run the
//! chosen backend, and return the mask PNG with its boundary regions.
//!
//! Everything here is CPU work; the service runs [`compute`] on the blocking pool.

pub mod backends;
pub mod codec;
pub mod seeds;

use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_segment::boundary::{Region, extract_regions};
use std::sync::{Arc, Mutex};

use sim_segment::{Image, Mode, SegmentInput};

pub use backends::Backends;

use crate::Error;

/// Douglas-Peucker tolerance when the request leaves `simplify_tolerance_px` at 0.
pub const DEFAULT_SIMPLIFY_TOLERANCE_PX: f64 = 1.0;

fn polygon(points: &[(f64, f64)]) -> pb::Polygon2 {
    pb::Polygon2 { points: points.iter().map(|&(x, y)| pb::Point2 { x, y }).collect() }
}

fn region(r: &Region) -> pb::Region {
    pb::Region {
        exterior: Some(polygon(&r.exterior)),
        holes: r.holes.iter().map(|h| polygon(h)).collect(),
        pixel_area: i64::try_from(r.pixel_area).unwrap_or(i64::MAX),
    }
}

fn mode(r: &pb::SegmentRequest) -> Result<Mode, Error> {
    Ok(match convert::enum_value::<pb::SegmentationMode>("mode", r.mode, true)? {
        pb::SegmentationMode::ThinStructure => Mode::ThinStructure,
        pb::SegmentationMode::Region | pb::SegmentationMode::Unspecified => Mode::Region,
    })
}

/// Decoded images of recent requests. An interactive session sends the same
/// image every round; decoding a 640x480 PNG costs several milliseconds, so the
/// decoded pixels are kept keyed by a hash of the encoded bytes, and a hit is
/// confirmed by comparing the bytes themselves (a hash collision can never
/// hand one caller another caller's image).
#[derive(Debug)]
pub struct DecodedImages {
    capacity: usize,
    /// Most recently used last: (hash, encoded bytes, decoded image).
    entries: Mutex<Vec<(u64, Arc<Vec<u8>>, Arc<Image>)>>,
}

impl DecodedImages {
    /// At most `capacity` images (0 disables the cache).
    pub fn new(capacity: usize) -> Self {
        Self { capacity, entries: Mutex::new(Vec::new()) }
    }

    /// The decoded image of `msg` (decoded on a miss); `(image, was_cached)`.
    pub fn decode(&self, msg: &pb::EncodedImage, max_pixels: u64) -> Result<(Arc<Image>, bool), Error> {
        if self.capacity == 0 {
            return Ok((Arc::new(codec::decode_image("image", msg, max_pixels)?), false));
        }
        let key = sim_segment::types::fnv(msg.encoding as u32, 0, &msg.data) ^ msg.data.len() as u64;
        {
            let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(i) = e.iter().position(|(k, bytes, img)| {
                *k == key && **bytes == msg.data && u64::from(img.width()) * u64::from(img.height()) <= max_pixels
            }) {
                let entry = e.remove(i);
                let img = entry.2.clone();
                e.push(entry);
                return Ok((img, true));
            }
        }
        let img = Arc::new(codec::decode_image("image", msg, max_pixels)?);
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if e.len() >= self.capacity {
            e.remove(0);
        }
        e.push((key, Arc::new(msg.data.clone()), img.clone()));
        Ok((img, false))
    }
}

/// One `Segment` call on an already validated request; `max_pixels` caps the
/// decoded image.
pub fn compute(
    backends: &Backends,
    images: &DecodedImages,
    r: &pb::SegmentRequest,
    max_pixels: u64,
) -> Result<pb::SegmentResponse, Error> {
    let mode = mode(r)?;
    let seg = backends.select(&r.backend, mode)?;
    let image_msg =
        r.image.as_ref().ok_or_else(|| Error::from(convert::ConvertError::Missing { field: "image".into() }))?;
    let (image, prev) = {
        let s = tracing::info_span!("segmentation.segment.decode", cached = tracing::field::Empty).entered();
        let (image, cached) = images.decode(image_msg, max_pixels)?;
        s.record("cached", cached);
        let prev = r
            .previous_mask
            .as_ref()
            .map(|m| codec::decode_mask("previous_mask", m, image.width(), image.height()))
            .transpose()?;
        (image, prev)
    };
    let (w, h) = (image.width(), image.height());
    let roi = seeds::roi(r.region_of_interest.as_ref(), w, h)?;
    let resolved = {
        let _s = tracing::info_span!("segmentation.segment.seeds", seeds = r.seeds.len()).entered();
        seeds::resolve(r, w, h, roi)?
    };
    let out = {
        let _s =
            tracing::info_span!("segmentation.segment.backend", backend = seg.name(), width = w, height = h).entered();
        seg.segment(&SegmentInput { image: &image, seeds: &resolved.seeds, prev_mask: prev.as_ref(), roi, mode })?
    };
    let tol = if r.simplify_tolerance_px > 0.0 { r.simplify_tolerance_px } else { DEFAULT_SIMPLIFY_TOLERANCE_PX };
    let regions = {
        let _s = tracing::info_span!("segmentation.segment.boundary", tolerance_px = tol).entered();
        extract_regions(&out.mask, tol)?
    };
    let png = {
        let _s = tracing::info_span!("segmentation.segment.encode").entered();
        codec::encode_mask(&out.mask)?
    };
    Ok(pb::SegmentResponse {
        mask: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: png }),
        regions: regions.iter().map(region).collect(),
        rejected_seeds: resolved.rejected,
        quality: f64::from(out.quality),
        backend: seg.name().to_string(),
        seed_pixels: resolved.pixels,
    })
}
