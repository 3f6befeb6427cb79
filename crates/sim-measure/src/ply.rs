//! A small PLY reader for site-map mesh assets (`surface = map` in `Measure`).
//!
//! Format (Turk's PLY, as written by Open3D, MeshLab, CloudCompare, Blender):
//! a text header, then `ascii`, `binary_little_endian` or `binary_big_endian`
//! bodies. The reader needs an element `vertex` with scalar properties `x`, `y`,
//! `z` (any numeric type; metres, in the map's frame) and an element `face`
//! with a list property `vertex_indices` (or `vertex_index`) of any integer
//! types. Polygons with more than three corners are fan-triangulated; other
//! elements and properties (normals, colours, edges) are parsed and ignored.
//! The project's writer ([`write_binary_ply`]) emits the canonical form:
//! `float x, y, z` and `list uchar int vertex_indices`.

use nalgebra::Point3;
use sim_geometry::mesh::TriMesh;

/// Why a PLY asset cannot be used as a surface.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlyError {
    #[error("not a PLY file (the first line must be \"ply\")")]
    NotPly,
    #[error("PLY header: {0}")]
    Header(String),
    #[error("PLY body: {0}")]
    Body(String),
    #[error("PLY mesh: {0}")]
    Mesh(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    Le,
    Be,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn is_int(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Self::Scalar(n, _) | Self::List(n, _, _) => n,
        }
    }
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

fn header_err<T>(m: impl Into<String>) -> Result<T, PlyError> {
    Err(PlyError::Header(m.into()))
}

/// Parses the header; returns the format, elements and the body's byte offset.
fn header(data: &[u8]) -> Result<(Format, Vec<Element>, usize), PlyError> {
    if !data.starts_with(b"ply\n") && !data.starts_with(b"ply\r\n") {
        return Err(PlyError::NotPly);
    }
    let end = data
        .windows(11)
        .position(|w| w == b"end_header\n")
        .map(|p| p + 11)
        .or_else(|| data.windows(12).position(|w| w == b"end_header\r\n").map(|p| p + 12))
        .ok_or_else(|| PlyError::Header("no end_header line".into()))?;
    let text = std::str::from_utf8(&data[..end]).map_err(|_| PlyError::Header("header is not UTF-8 text".into()))?;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in text.lines().skip(1) {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] | ["end_header"] => {}
            ["format", f, v] => {
                if *v != "1.0" {
                    return header_err(format!("unsupported version {v}"));
                }
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Le,
                    "binary_big_endian" => Format::Be,
                    _ => return header_err(format!("unknown format {f:?}")),
                });
            }
            ["element", name, count] => {
                let count =
                    count.parse().map_err(|_| PlyError::Header(format!("element {name}: bad count {count:?}")))?;
                elements.push(Element { name: (*name).to_string(), count, props: Vec::new() });
            }
            ["property", "list", c, i, name] => {
                let (Some(c), Some(i)) = (Scalar::parse(c), Scalar::parse(i)) else {
                    return header_err(format!("property {name}: unknown list types {c} {i}"));
                };
                if !c.is_int() || !i.is_int() {
                    return header_err(format!("property {name}: list count and index types must be integers"));
                }
                let Some(e) = elements.last_mut() else { return header_err("property before any element") };
                e.props.push(Property::List((*name).to_string(), c, i));
            }
            ["property", t, name] => {
                let Some(t) = Scalar::parse(t) else { return header_err(format!("property {name}: unknown type {t}")) };
                let Some(e) = elements.last_mut() else { return header_err("property before any element") };
                e.props.push(Property::Scalar((*name).to_string(), t));
            }
            _ => return header_err(format!("cannot parse line {line:?}")),
        }
    }
    let format = format.ok_or_else(|| PlyError::Header("no format line".into()))?;
    Ok((format, elements, end))
}

/// Reads numbers from a binary or ASCII body.
struct Body<'a> {
    data: &'a [u8],
    pos: usize,
    format: Format,
}

impl Body<'_> {
    fn ascii_token(&mut self) -> Result<&str, PlyError> {
        while self.pos < self.data.len() && self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.data.len() && !self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(PlyError::Body("unexpected end of data".into()));
        }
        std::str::from_utf8(&self.data[start..self.pos]).map_err(|_| PlyError::Body("non-ASCII number".into()))
    }

    fn read(&mut self, t: Scalar) -> Result<f64, PlyError> {
        if self.format == Format::Ascii {
            let tok = self.ascii_token()?;
            return tok.parse::<f64>().map_err(|_| PlyError::Body(format!("bad number {tok:?}")));
        }
        let n = t.size();
        let b = self
            .data
            .get(self.pos..self.pos + n)
            .ok_or_else(|| PlyError::Body("unexpected end of data (truncated file?)".into()))?;
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.format == Format::Be {
            a[..n].reverse();
        }
        Ok(match t {
            Scalar::I8 => f64::from(a[0] as i8),
            Scalar::U8 => f64::from(a[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([a[0], a[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([a[0], a[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }
}

/// Parses a PLY mesh into a validated [`TriMesh`] (indices in range, finite
/// coordinates, at least one triangle).
pub fn parse_ply(data: &[u8]) -> Result<TriMesh, PlyError> {
    let (format, elements, start) = header(data)?;
    let vi =
        elements.iter().position(|e| e.name == "vertex").ok_or_else(|| PlyError::Header("no vertex element".into()))?;
    let fi = elements
        .iter()
        .position(|e| e.name == "face")
        .ok_or_else(|| PlyError::Header("no face element (a point cloud is not a surface)".into()))?;
    let coord = |n: &str| elements[vi].props.iter().position(|p| matches!(p, Property::Scalar(name, _) if name == n));
    let (Some(px), Some(py), Some(pz)) = (coord("x"), coord("y"), coord("z")) else {
        return header_err("vertex element needs scalar properties x, y and z");
    };
    let pidx = elements[fi]
        .props
        .iter()
        .position(|p| matches!(p, Property::List(n, _, _) if n == "vertex_indices" || n == "vertex_index"))
        .ok_or_else(|| PlyError::Header("face element needs a list property vertex_indices".into()))?;
    // Cheap sanity bound before allocating: every binary vertex and face takes bytes.
    let body_len = data.len() - start;
    for e in &elements {
        let min: usize = e.props.iter().map(|p| if let Property::Scalar(_, t) = p { t.size() } else { 1 }).sum();
        let min = if format == Format::Ascii { e.props.len() } else { min };
        if e.count.saturating_mul(min.max(1)) > body_len {
            return Err(PlyError::Body(format!(
                "element {} declares {} entries but the body has only {body_len} bytes",
                e.name, e.count
            )));
        }
    }
    let mut body = Body { data, pos: start, format };
    let mut vertices = Vec::with_capacity(elements[vi].count);
    let mut triangles = Vec::with_capacity(elements[fi].count);
    let mut poly = Vec::new();
    for (ei, e) in elements.iter().enumerate() {
        for k in 0..e.count {
            let mut xyz = [0.0f64; 3];
            for (pi, p) in e.props.iter().enumerate() {
                match p {
                    Property::Scalar(_, t) => {
                        let v = body.read(*t)?;
                        if ei == vi {
                            if pi == px {
                                xyz[0] = v;
                            } else if pi == py {
                                xyz[1] = v;
                            } else if pi == pz {
                                xyz[2] = v;
                            }
                        }
                    }
                    Property::List(name, ct, it) => {
                        let n = body.read(*ct)?;
                        if !(0.0..=1e6).contains(&n) {
                            return Err(PlyError::Body(format!("{}[{k}].{name}: bad list length {n}", e.name)));
                        }
                        poly.clear();
                        for _ in 0..n as usize {
                            poly.push(body.read(*it)?);
                        }
                        if ei == fi && pi == pidx {
                            if poly.len() < 3 {
                                return Err(PlyError::Mesh(format!("face {k} has {} corners (need 3)", poly.len())));
                            }
                            let idx = |v: f64| -> Result<u32, PlyError> {
                                if v < 0.0 || v >= elements[vi].count as f64 {
                                    Err(PlyError::Mesh(format!(
                                        "face {k}: vertex index {v} out of range (0..{})",
                                        elements[vi].count
                                    )))
                                } else {
                                    Ok(v as u32)
                                }
                            };
                            let a = idx(poly[0])?;
                            for w in poly[1..].windows(2) {
                                triangles.push([a, idx(w[0])?, idx(w[1])?]);
                            }
                        }
                    }
                }
            }
            if ei == vi {
                if !xyz.iter().all(|c| c.is_finite()) {
                    return Err(PlyError::Mesh(format!("vertex {k} has a non-finite coordinate")));
                }
                vertices.push(Point3::new(xyz[0], xyz[1], xyz[2]));
            }
        }
    }
    if elements[fi].props.iter().all(|p| p.name() != "vertex_indices" && p.name() != "vertex_index") {
        return header_err("face element needs vertex_indices");
    }
    if triangles.is_empty() {
        return Err(PlyError::Mesh("no triangles".into()));
    }
    TriMesh::new(vertices, triangles).map_err(|e| PlyError::Mesh(e.to_string()))
}

/// Writes `mesh` as binary little-endian PLY: `float x, y, z` per vertex and
/// `list uchar int vertex_indices` per triangle (what the map store's mesh
/// assets are expected to look like; used by tests, the demo and tools).
pub fn write_binary_ply(mesh: &TriMesh) -> Vec<u8> {
    let head = format!(
        "ply\nformat binary_little_endian 1.0\ncomment sim mesh asset\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    let mut out = head.into_bytes();
    out.reserve(mesh.vertices.len() * 12 + mesh.triangles.len() * 13);
    for v in &mesh.vertices {
        for c in [v.x, v.y, v.z] {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriMesh {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        TriMesh { vertices: v, triangles: vec![[0, 1, 2], [0, 2, 3]] }
    }

    #[test]
    fn binary_round_trip() {
        let m = quad();
        let back = parse_ply(&write_binary_ply(&m)).expect("parse");
        assert_eq!(back, m);
    }

    #[test]
    fn ascii_quads_extra_properties_and_elements() {
        let text = "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\n\
                    element face 1\nproperty list uchar uint vertex_index\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n\
                    0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 9\n4 0 1 2 3\n0 1\n";
        let m = parse_ply(text.as_bytes()).expect("parse");
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.vertices[2], Point3::new(1.0, 1.0, 0.0));
    }

    #[test]
    fn big_endian() {
        let mut out = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        for v in [[0.0f32, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]] {
            for c in v {
                out.extend_from_slice(&c.to_be_bytes());
            }
        }
        out.push(3);
        for i in [0i32, 1, 2] {
            out.extend_from_slice(&i.to_be_bytes());
        }
        let m = parse_ply(&out).expect("parse");
        assert_eq!(m.vertices[1], Point3::new(1.0, 0.0, 1.0));
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn corrupt_inputs_are_typed_errors() {
        let good = write_binary_ply(&quad());
        assert_eq!(parse_ply(b"solid stl\n"), Err(PlyError::NotPly));
        assert!(matches!(parse_ply(&good[..good.len() - 3]), Err(PlyError::Body(_))));
        assert!(matches!(
            parse_ply(b"ply\nformat binary_little_endian 1.0\nelement vertex 1\n"),
            Err(PlyError::Header(_))
        ));
        let no_faces = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
        assert!(matches!(parse_ply(no_faces), Err(PlyError::Header(m)) if m.contains("point cloud")));
        let bad_index = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
        assert!(matches!(parse_ply(bad_index.as_bytes()), Err(PlyError::Mesh(m)) if m.contains("out of range")));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
        assert!(matches!(parse_ply(huge), Err(PlyError::Body(m)) if m.contains("declares")));
    }
}
