//! `Segment` (thesis Ch. 3, §4.4) on a validated request: decode the image and
//! the previous mask, resolve the seeds (pixels, or 3D points projected by
//! Eq. 3.2), run the chosen backend, and return the mask PNG with its boundary
//! regions. CPU work only: the service runs [`compute`] on the blocking pool.

use std::sync::{Arc, Mutex};

use sim_proto::v1 as pb;
use sim_segment::boundary::extract_regions;
use sim_segment::{Image, SegmentInput, codec, seeds};

use crate::backends::Backends;
use crate::validate::{Encoded, Segment};
use crate::{Error, proto_conv};

/// Douglas-Peucker tolerance when the request leaves `simplify_tolerance_px` at 0.
const DEFAULT_SIMPLIFY_TOLERANCE_PX: f64 = 1.0;

/// Decoded images of recent requests. An interactive session sends the same
/// image every round; decoding a 640x480 PNG costs several milliseconds, so the
/// decoded pixels are kept keyed by a hash of the encoded bytes, and a hit is
/// confirmed by comparing the bytes themselves (a hash collision can never
/// hand one caller another caller's image).
#[derive(Debug)]
pub(crate) struct DecodedImages {
    capacity: usize,
    /// Most recently used last.
    entries: Mutex<Vec<Decoded>>,
}

/// (hash of the encoded bytes, the encoded bytes, the decoded image).
type Decoded = (u64, Vec<u8>, Arc<Image>);

impl DecodedImages {
    /// At most `capacity` images (0 disables the cache).
    pub(crate) fn new(capacity: usize) -> Self {
        Self { capacity, entries: Mutex::new(Vec::new()) }
    }

    /// The decoded image of `img` (decoded on a miss); `(image, was_cached)`.
    fn decode(&self, img: Encoded, max_pixels: u64) -> Result<(Arc<Image>, bool), Error> {
        let decode = |img: &Encoded| codec::decode_image("image", img.encoding, &img.data, max_pixels);
        if self.capacity == 0 {
            return Ok((Arc::new(decode(&img)?), false));
        }
        let key = sim_segment::types::fnv(img.encoding as u32, 0, &img.data) ^ img.data.len() as u64;
        {
            let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(i) = e.iter().position(|(k, bytes, im)| {
                *k == key && *bytes == img.data && u64::from(im.width()) * u64::from(im.height()) <= max_pixels
            }) {
                let entry = e.remove(i);
                let im = entry.2.clone();
                e.push(entry);
                return Ok((im, true));
            }
        }
        let decoded = Arc::new(decode(&img)?);
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if e.len() >= self.capacity {
            e.remove(0);
        }
        e.push((key, img.data, decoded.clone()));
        Ok((decoded, false))
    }
}

/// One `Segment` call; `max_pixels` caps the decoded image.
pub(crate) fn compute(
    backends: &Backends,
    images: &DecodedImages,
    r: Segment,
    max_pixels: u64,
) -> Result<pb::SegmentResponse, Error> {
    let seg = backends.select(&r.backend, r.mode)?;
    let (image, prev) = {
        let s = tracing::info_span!("segmentation.segment.decode", cached = tracing::field::Empty).entered();
        let (image, cached) = images.decode(r.image, max_pixels)?;
        s.record("cached", cached);
        let prev = r
            .previous_mask
            .map(|m| codec::decode_mask("previous_mask", m.encoding, &m.data, image.width(), image.height()))
            .transpose()?;
        (image, prev)
    };
    let (w, h) = (image.width(), image.height());
    let roi = seeds::check_roi(r.roi, w, h)?;
    let resolved = {
        let _s = tracing::info_span!("segmentation.segment.seeds", seeds = r.seeds.len()).entered();
        seeds::resolve(&r.seeds, r.projector.as_ref(), w, h, roi)?
    };
    let out = {
        let _s =
            tracing::info_span!("segmentation.segment.backend", backend = seg.name(), width = w, height = h).entered();
        let input = SegmentInput { image: &image, seeds: &resolved.seeds, prev_mask: prev.as_ref(), roi, mode: r.mode };
        let mut out = seg.segment(&input)?;
        // Every backend's answer honours every seed and says when it is implausible.
        sim_segment::work::impose_seeds(&mut out.mask, &resolved.seeds);
        out.quality = out.quality.min(sim_segment::quality::plausibility(&out.mask));
        out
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
        regions: regions.iter().map(proto_conv::region).collect(),
        rejected_seeds: resolved.rejected.iter().map(proto_conv::rejected).collect(),
        quality: f64::from(out.quality),
        backend: seg.name().to_string(),
        seed_pixels: resolved
            .seeds
            .iter()
            .map(|s| seeds::pixel_centre(s.x, s.y))
            .map(|p| pb::Point2 { x: p.x, y: p.y })
            .collect(),
    })
}
