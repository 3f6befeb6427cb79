//! Owned image / mask buffers and the request / response types of [`crate::Segmenter`].

use crate::error::SegmentError;

/// An owned 8-bit BGR image, rows packed, 3 bytes per pixel (OpenCV's `CV_8UC3` order).
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Image({}x{} BGR8)", self.width, self.height)
    }
}

impl Image {
    /// Wrap a packed BGR8 buffer; fails when `data.len() != w*h*3` or a side is zero.
    pub fn from_bgr(width: u32, height: u32, data: Vec<u8>) -> Result<Self, SegmentError> {
        if width == 0 || height == 0 {
            return Err(SegmentError::BadImage(format!("{width}x{height}")));
        }
        let want = width as usize * height as usize * 3;
        if data.len() != want {
            return Err(SegmentError::BadImage(format!("buffer has {} bytes, want {want}", data.len())));
        }
        Ok(Self { width, height, data })
    }
    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Packed BGR bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// BGR triple at (x, y); caller guarantees bounds.
    #[inline]
    pub fn px(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width as usize + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
    /// 64-bit FNV-1a hash of size + bytes; the key of per-image caches.
    pub fn content_hash(&self) -> u64 {
        fnv(self.width, self.height, &self.data)
    }
}

/// FNV-1a over (size, bytes), 8 bytes at a time for speed, then the tail.
pub fn fnv(width: u32, height: u32, data: &[u8]) -> u64 {
    const P: u64 = 0x0100_0000_01b3;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    h = (h ^ ((width as u64) << 32 | height as u64)).wrapping_mul(P);
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        let mut a = [0u8; 8];
        a.copy_from_slice(c);
        h = (h ^ u64::from_le_bytes(a)).wrapping_mul(P);
    }
    for &b in chunks.remainder() {
        h = (h ^ b as u64).wrapping_mul(P);
    }
    h
}

/// An owned binary mask, one byte per pixel, 0 = background, 1 = object.
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Mask({}x{}, area {})", self.width, self.height, self.area())
    }
}

impl Mask {
    /// All-background mask.
    pub fn zeros(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize] }
    }
    /// Build from bytes; any non-zero byte is object (accepts 0/1 and 0/255 masks).
    pub fn from_bytes(width: u32, height: u32, data: Vec<u8>) -> Result<Self, SegmentError> {
        if data.len() != width as usize * height as usize || width == 0 || height == 0 {
            return Err(SegmentError::BadImage(format!("mask buffer {} for {width}x{height}", data.len())));
        }
        let data = data.into_iter().map(|v| u8::from(v != 0)).collect();
        Ok(Self { width, height, data })
    }
    /// Internal constructor from already-binary data of the right length.
    pub(crate) fn from_binary_unchecked(width: u32, height: u32, data: Vec<u8>) -> Self {
        debug_assert_eq!(data.len(), width as usize * height as usize);
        Self { width, height, data }
    }
    /// Mask width.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Mask height.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// 0/1 bytes, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// Mutable 0/1 bytes, row-major (keep values in {0, 1}).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    /// Value at (x, y) as bool; out-of-range reads are `false`.
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.data[(y * self.width + x) as usize] != 0
    }
    /// Number of object pixels.
    pub fn area(&self) -> u64 {
        self.data.iter().map(|&v| v as u64).sum()
    }
    /// 64-bit FNV-1a hash of size + bytes (keys per-round caches: a round's
    /// previous mask is the mask the last round returned).
    pub fn content_hash(&self) -> u64 {
        fnv(self.width, self.height, &self.data)
    }
    /// The mask as 0/255 bytes (PNG convention of the datasets).
    pub fn to_u8_255(&self) -> Vec<u8> {
        self.data.iter().map(|&v| v * 255).collect()
    }
}

/// Which side of the boundary a seed marks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Polarity {
    /// Inside the object.
    Positive,
    /// Outside the object.
    Negative,
}

/// A user click in pixel coordinates of the full image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Seed {
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
    /// Positive or negative.
    pub polarity: Polarity,
}

impl Seed {
    /// A positive seed.
    pub fn pos(x: u32, y: u32) -> Self {
        Self { x, y, polarity: Polarity::Positive }
    }
    /// A negative seed.
    pub fn neg(x: u32, y: u32) -> Self {
        Self { x, y, polarity: Polarity::Negative }
    }
    /// True for positive seeds.
    pub fn is_positive(&self) -> bool {
        self.polarity == Polarity::Positive
    }
}

/// Axis-aligned region of interest in full-image pixels; nothing outside it is labelled object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Roi {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Roi {
    /// True if (x, y) lies inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && y >= self.y && x - self.x < self.width && y - self.y < self.height
    }
}

/// What kind of structure is being segmented.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Mode {
    /// Compact regions (spalling, objects): colour-model based backends.
    #[default]
    Region,
    /// Thin, elongated dark structures (cracks): ridge-guided propagation.
    ThinStructure,
}

/// One segmentation request: an image, all clicks so far, the previous mask.
#[derive(Clone, Copy, Debug)]
pub struct SegmentInput<'a> {
    /// The image (BGR8).
    pub image: &'a Image,
    /// All seeds of the session so far (f-BRS style: many seeds in one batch).
    pub seeds: &'a [Seed],
    /// Mask returned by the previous round, if any.
    pub prev_mask: Option<&'a Mask>,
    /// Optional region of interest.
    pub roi: Option<Roi>,
    /// Region or thin-structure segmentation.
    pub mode: Mode,
}

impl<'a> SegmentInput<'a> {
    /// A region-mode request without previous mask or ROI.
    pub fn new(image: &'a Image, seeds: &'a [Seed]) -> Self {
        Self { image, seeds, prev_mask: None, roi: None, mode: Mode::Region }
    }
}

/// Result of one round.
#[derive(Clone, Debug)]
pub struct SegmentOutput {
    /// Binary object mask at full image resolution.
    pub mask: Mask,
    /// Backend's confidence in 0..1 (1 = very sure); a hint for UIs, not a calibrated probability.
    pub quality: f32,
}
