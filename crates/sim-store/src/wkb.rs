//! Minimal ISO WKB encoding/decoding of the 3D geometries the store keeps
//! (PointZ, PolygonZ, PolyhedralSurfaceZ). Geometry goes to PostGIS as a bound
//! `bytea` (`ST_GeomFromWKB($n, 0)`) and comes back via `ST_AsBinary`, so
//! coordinates round-trip bit-exactly.

use crate::error::{Error, Result};

const POINT_Z: u32 = 1001;
const POLYGON_Z: u32 = 1003;
const POLYHEDRAL_SURFACE_Z: u32 = 1015;

/// A 3D point.
pub type P3 = [f64; 3];

fn header(out: &mut Vec<u8>, ty: u32) {
    out.push(1); // little endian
    out.extend_from_slice(&ty.to_le_bytes());
}

fn len_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

fn push_point(out: &mut Vec<u8>, p: &P3) {
    for c in p {
        out.extend_from_slice(&c.to_le_bytes());
    }
}

/// WKB of a PointZ.
pub(crate) fn point(p: P3) -> Vec<u8> {
    let mut out = Vec::with_capacity(29);
    header(&mut out, POINT_Z);
    push_point(&mut out, &p);
    out
}

fn polygon_into(out: &mut Vec<u8>, rings: &[Vec<P3>]) {
    header(out, POLYGON_Z);
    out.extend_from_slice(&len_u32(rings.len()).to_le_bytes());
    for ring in rings {
        let closed = ring.first() != ring.last();
        out.extend_from_slice(&len_u32(ring.len() + usize::from(closed)).to_le_bytes());
        for p in ring {
            push_point(out, p);
        }
        if closed && let Some(first) = ring.first() {
            push_point(out, first);
        }
    }
}

/// WKB of a PolygonZ. Rings are given open (last point != first); they are
/// closed here.
pub(crate) fn polygon(rings: &[Vec<P3>]) -> Vec<u8> {
    let mut out = Vec::new();
    polygon_into(&mut out, rings);
    out
}

/// WKB of the six faces of the axis-aligned box `[min, max]` as a
/// PolyhedralSurfaceZ (its bounding box is the box itself).
pub(crate) fn box_surface(min: P3, max: P3) -> Vec<u8> {
    let [x0, y0, z0] = min;
    let [x1, y1, z1] = max;
    let faces: [[P3; 4]; 6] = [
        [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
        [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
        [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
        [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
        [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
        [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
    ];
    let mut out = Vec::new();
    header(&mut out, POLYHEDRAL_SURFACE_Z);
    out.extend_from_slice(&len_u32(faces.len()).to_le_bytes());
    for f in &faces {
        polygon_into(&mut out, &[f.to_vec()]);
    }
    out
}

struct Reader<'a> {
    buf: &'a [u8],
    le: bool,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        if self.buf.len() < N {
            return Err(Error::Corrupt("truncated WKB".into()));
        }
        let (head, rest) = self.buf.split_at(N);
        self.buf = rest;
        let mut a = [0u8; N];
        a.copy_from_slice(head);
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32> {
        let b = self.take::<4>()?;
        Ok(if self.le { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }
    fn f64(&mut self) -> Result<f64> {
        let b = self.take::<8>()?;
        Ok(if self.le { f64::from_le_bytes(b) } else { f64::from_be_bytes(b) })
    }
    fn header(&mut self) -> Result<u32> {
        let [order] = self.take::<1>()?;
        self.le = order == 1;
        let ty = self.u32()?;
        // EWKB Z flag (0x80000000) -> ISO code.
        Ok(if ty & 0x8000_0000 != 0 { (ty & 0xFFFF) + 1000 } else { ty })
    }
    fn p3(&mut self) -> Result<P3> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }
}

/// A decoded geometry.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Geometry {
    Point(P3),
    /// Rings, each open (closing point removed).
    Polygon(Vec<Vec<P3>>),
}

/// Decodes a PointZ or PolygonZ from WKB.
pub(crate) fn decode(wkb: &[u8]) -> Result<Geometry> {
    let mut r = Reader { buf: wkb, le: true };
    match r.header()? {
        POINT_Z => Ok(Geometry::Point(r.p3()?)),
        POLYGON_Z => {
            let n = r.u32()?;
            let mut rings = Vec::new();
            for _ in 0..n {
                let m = r.u32()?;
                let mut ring = Vec::new();
                for _ in 0..m {
                    ring.push(r.p3()?);
                }
                if ring.len() > 1 && ring.first() == ring.last() {
                    ring.pop();
                }
                rings.push(ring);
            }
            Ok(Geometry::Polygon(rings))
        }
        other => Err(Error::Corrupt(format!("unexpected WKB geometry type {other}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        assert_eq!(decode(&point([1.0, 2.0, 3.0])).expect("point"), Geometry::Point([1.0, 2.0, 3.0]));
        let rings = vec![vec![[0.0, 0.0, 0.1], [1.0, 0.0, 0.2], [0.0, 1.0, 0.3]]];
        assert_eq!(decode(&polygon(&rings)).expect("polygon"), Geometry::Polygon(rings));
        assert!(decode(&box_surface([0.0; 3], [1.0; 3])).is_err());
        assert!(decode(&[1, 2]).is_err());
    }
}
