//! Compact, versioned byte encoding of a spatial anchor's features (thesis
//! Eq. 4.2: the anchor bundles the reference keypoints/descriptors `d^r` and
//! their 3D points `X^{c_r}` in the reference camera frame; the pose
//! `T^{m_r}_{c_r}` is stored next to the blob by the map store).
//!
//! Layout v1, little-endian:
//! ```text
//! 0  "SIMA"  4  magic
//! 4  u16        version = 1
//! 6  u8         FeatureKind
//! 7  u8         DescriptorEncoding
//! 8  u32 u32    image width, height
//! 16 u32        count n
//! 20 u16        descriptor dim (bytes for binary, values for float)
//! 22 u16        reserved = 0
//! 24 n x 24     keypoints: x y size angle response (f32), octave (i32)
//!    n x 12     points: x y z (f32, metres, reference camera frame)
//!    n x dim x s descriptors (s = 1 for Binary/I8, 4 for F32)
//!    u32        CRC-32 (IEEE) of everything before
//! ```

use crate::error::{BlobError, FeatureError};
use crate::types::{Descriptors, FeatureKind, Features, Keypoint};

const MAGIC: &[u8; 4] = b"SIMA";
const VERSION: u16 = 1;
const HEADER: usize = 24;

/// How descriptors are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum DescriptorEncoding {
    /// Raw bytes of binary descriptors.
    Binary = 0,
    /// Float32, lossless.
    F32 = 1,
    /// Float quantised to `i8` as `round(127 v)` (for unit-norm descriptors; 4x smaller).
    I8 = 2,
}

/// The features of one anchor: keypoints in the reference image, their 3D
/// points in the reference camera frame and descriptors.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorFeatures {
    /// Descriptor type.
    pub kind: FeatureKind,
    /// Reference image width, pixels.
    pub image_width: u32,
    /// Reference image height, pixels.
    pub image_height: u32,
    /// Keypoints (pixels, as detected).
    pub keypoints: Vec<Keypoint>,
    /// 3D point of each keypoint, metres, reference camera frame.
    pub points: Vec<[f32; 3]>,
    /// One descriptor per keypoint.
    pub descriptors: Descriptors,
}

impl AnchorFeatures {
    /// Builds and validates an anchor from features and their 3D points.
    pub fn new(
        features: Features,
        points: Vec<[f32; 3]>,
        image_width: u32,
        image_height: u32,
    ) -> Result<Self, FeatureError> {
        let a = Self {
            kind: features.kind,
            image_width,
            image_height,
            keypoints: features.keypoints,
            points,
            descriptors: features.descriptors,
        };
        a.validate().map_err(|e| FeatureError::InvalidArgument(e.to_string()))?;
        Ok(a)
    }

    /// The keypoints and descriptors as a [`Features`] set.
    pub fn features(&self) -> Features {
        Features { kind: self.kind, keypoints: self.keypoints.clone(), descriptors: self.descriptors.clone() }
    }

    fn validate(&self) -> Result<(), BlobError> {
        let n = self.keypoints.len();
        let inv = |m: String| Err(BlobError::Invalid(m));
        if self.points.len() != n || self.descriptors.len() != n {
            return inv(format!("{n} keypoints, {} points, {} descriptors", self.points.len(), self.descriptors.len()));
        }
        match (&self.descriptors, self.kind.is_binary()) {
            (Descriptors::Binary(_), true) => {}
            (Descriptors::Float(_, d), false) if *d == self.kind.descriptor_dim() => {}
            _ => return inv(format!("descriptors do not fit {:?}", self.kind)),
        }
        self.descriptors.validate().map_err(|e| BlobError::Invalid(e.to_string()))?;
        let finite = self.points.iter().flatten().all(|v| v.is_finite())
            && self.keypoints.iter().all(|k| k.x.is_finite() && k.y.is_finite() && k.size.is_finite());
        if !finite {
            return inv("non-finite keypoint or point".into());
        }
        Ok(())
    }

    /// Encodes the anchor; `encoding` applies to float descriptors (binary ones are always raw).
    pub fn to_bytes(&self, encoding: DescriptorEncoding) -> Vec<u8> {
        let enc = match &self.descriptors {
            Descriptors::Binary(_) => DescriptorEncoding::Binary,
            Descriptors::Float(..) if encoding == DescriptorEncoding::Binary => DescriptorEncoding::F32,
            Descriptors::Float(..) => encoding,
        };
        let dim = match &self.descriptors {
            Descriptors::Binary(_) => 32,
            Descriptors::Float(_, d) => *d,
        };
        let n = self.keypoints.len();
        let mut b = Vec::with_capacity(HEADER + n * (36 + dim * 4) + 4);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.push(self.kind as u8);
        b.push(enc as u8);
        b.extend_from_slice(&self.image_width.to_le_bytes());
        b.extend_from_slice(&self.image_height.to_le_bytes());
        b.extend_from_slice(&(n as u32).to_le_bytes());
        b.extend_from_slice(&(dim as u16).to_le_bytes());
        b.extend_from_slice(&0u16.to_le_bytes());
        for k in &self.keypoints {
            for v in [k.x, k.y, k.size, k.angle, k.response] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&k.octave.to_le_bytes());
        }
        for p in &self.points {
            p.iter().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        }
        match (&self.descriptors, enc) {
            (Descriptors::Binary(v), _) => v.iter().for_each(|d| b.extend_from_slice(d)),
            (Descriptors::Float(v, _), DescriptorEncoding::I8) => {
                b.extend(v.iter().map(|x| ((x * 127.0).round().clamp(-127.0, 127.0) as i8) as u8));
            }
            (Descriptors::Float(v, _), _) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
        }
        let crc = crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes and validates a blob produced by [`AnchorFeatures::to_bytes`].
    pub fn from_bytes(b: &[u8]) -> Result<Self, BlobError> {
        let mut r = Reader::new(b);
        if r.take(4)? != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let version = r.u16()?;
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion(version));
        }
        let kind_tag = r.u8()?;
        let enc_tag = r.u8()?;
        let (w, h, n, dim) = (r.u32()?, r.u32()?, r.u32()? as usize, r.u16()? as usize);
        let _reserved = r.u16()?;
        let kind =
            FeatureKind::from_u8(kind_tag).ok_or_else(|| BlobError::Invalid(format!("feature kind {kind_tag}")))?;
        let elem = match enc_tag {
            0 | 2 => 1,
            1 => 4,
            t => return Err(BlobError::Invalid(format!("descriptor encoding {t}"))),
        };
        let need = n
            .checked_mul(36 + dim * elem)
            .and_then(|v| v.checked_add(HEADER + 4))
            .ok_or_else(|| BlobError::Invalid("size overflow".into()))?;
        if b.len() < need {
            return Err(BlobError::Truncated { need, have: b.len() });
        }
        if b.len() > need {
            return Err(BlobError::Invalid(format!("{} trailing bytes", b.len() - need)));
        }
        let stored = u32::from_le_bytes([b[need - 4], b[need - 3], b[need - 2], b[need - 1]]);
        if crc32(&b[..need - 4]) != stored {
            return Err(BlobError::Checksum);
        }
        let mut keypoints = Vec::with_capacity(n);
        for _ in 0..n {
            let (x, y, size, angle, response) = (r.f32()?, r.f32()?, r.f32()?, r.f32()?, r.f32()?);
            let octave = r.u32()? as i32;
            keypoints.push(Keypoint { x, y, size, angle, response, octave });
        }
        let mut points = Vec::with_capacity(n);
        for _ in 0..n {
            points.push([r.f32()?, r.f32()?, r.f32()?]);
        }
        let raw = r.take(n * dim * elem)?;
        let descriptors = match enc_tag {
            0 if dim == 32 => Descriptors::Binary(
                raw.chunks_exact(32)
                    .map(|c| {
                        let mut d = [0u8; 32];
                        d.copy_from_slice(c);
                        d
                    })
                    .collect(),
            ),
            0 => return Err(BlobError::Invalid(format!("binary descriptor of {dim} bytes"))),
            2 => Descriptors::Float(raw.iter().map(|&v| f32::from(v as i8) / 127.0).collect(), dim),
            _ => Descriptors::Float(
                raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
                dim,
            ),
        };
        let a = Self { kind, image_width: w, image_height: h, keypoints, points, descriptors };
        a.validate()?;
        Ok(a)
    }
}

/// Bounds-checked little-endian cursor.
pub(crate) struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(b: &'a [u8]) -> Self {
        Self { b, at: 0 }
    }
    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], BlobError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len());
        let end = end.ok_or(BlobError::Truncated { need: self.at.saturating_add(n), have: self.b.len() })?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    pub(crate) fn u8(&mut self) -> Result<u8, BlobError> {
        Ok(self.take(1)?[0])
    }
    pub(crate) fn u16(&mut self) -> Result<u16, BlobError> {
        let s = self.take(2)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }
    pub(crate) fn u32(&mut self) -> Result<u32, BlobError> {
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    pub(crate) fn f32(&mut self) -> Result<f32, BlobError> {
        Ok(f32::from_bits(self.u32()?))
    }
}

const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-32 (IEEE 802.3, as zlib).
pub fn crc32(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| CRC_TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8))
}

#[cfg(test)]
mod tests {
    use super::crc32;

    #[test]
    fn crc_matches_zlib() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }
}
