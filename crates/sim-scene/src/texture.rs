//! RGB8 textures: PNG loading, bilinear / nearest sampling with tiling, and the
//! photo-or-procedural selection used by the scene library.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use crate::error::SceneError;
use crate::procedural;

/// How a texture is sampled between texel centres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Filter {
    /// Bilinear interpolation of the four nearest texels (default).
    #[default]
    Bilinear,
    /// Nearest texel: keeps hard edges (fiducial markers).
    Nearest,
}

/// How texture coordinates outside `[0, 1)` tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wrap {
    /// Plain repetition (default; procedural textures are seamless).
    #[default]
    Repeat,
    /// Mirrored repetition: hides seams of photos that do not tile.
    Mirror,
}

/// Where a texture returned by [`Texture::photo_or_procedural`] came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TextureSource {
    /// A real photo loaded from this PNG file.
    Photo(PathBuf),
    /// The deterministic procedural texture made with this seed.
    Procedural {
        /// Seed passed to [`Texture::procedural`].
        seed: u64,
    },
}

/// An RGB8 image used as a surface texture, row-major, `data.len() == w * h * 3`.
///
/// Texture coordinates: `u` grows to the right (columns), `v` grows downwards
/// (rows); one unit spans the whole image and coordinates outside `[0, 1)` tile.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    width: u32,
    height: u32,
    data: Vec<u8>,
    filter: Filter,
    wrap: Wrap,
}

impl Texture {
    /// Wraps raw RGB8 data; fails if a dimension is zero or the length is not `w * h * 3`.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, SceneError> {
        if width == 0 || height == 0 {
            return Err(SceneError::invalid("texture dimensions must be non-zero"));
        }
        let want = width as usize * height as usize * 3;
        if data.len() != want {
            return Err(SceneError::invalid(format!("texture data has {} bytes, expected {want}", data.len())));
        }
        Ok(Self { width, height, data, filter: Filter::Bilinear, wrap: Wrap::Repeat })
    }

    /// A 1x1 texture of one colour.
    pub fn solid(rgb: [u8; 3]) -> Self {
        Self { width: 1, height: 1, data: rgb.to_vec(), filter: Filter::Nearest, wrap: Wrap::Repeat }
    }

    /// Returns the same texture with another sampling filter.
    pub fn with_filter(mut self, filter: Filter) -> Self {
        self.filter = filter;
        self
    }

    /// Returns the same texture with another wrap mode.
    pub fn with_wrap(mut self, wrap: Wrap) -> Self {
        self.wrap = wrap;
        self
    }

    /// Wrap mode in use.
    pub fn wrap(&self) -> Wrap {
        self.wrap
    }

    /// Width in texels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Raw RGB8 data, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// Sampling filter in use.
    pub fn filter(&self) -> Filter {
        self.filter
    }

    /// Texel `(x, y)` with wrap-around indexing (per [`Texture::wrap`]).
    pub fn texel(&self, x: i64, y: i64) -> [u8; 3] {
        let wrap = |i: i64, n: u32| {
            let n = i64::from(n);
            match self.wrap {
                Wrap::Repeat => i.rem_euclid(n),
                Wrap::Mirror => {
                    let m = i.rem_euclid(2 * n);
                    if m < n { m } else { 2 * n - 1 - m }
                }
            }
        };
        let xi = wrap(x, self.width) as usize;
        let yi = wrap(y, self.height) as usize;
        let o = (yi * self.width as usize + xi) * 3;
        [self.data[o], self.data[o + 1], self.data[o + 2]]
    }

    /// Samples the texture at `(u, v)` (tiling), returning RGB in `[0, 255]`.
    pub fn sample(&self, u: f64, v: f64) -> [f32; 3] {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(u.is_finite() && v.is_finite()) {
            return [0.0; 3];
        }
        // Reduce first so huge tiling factors keep precision (period 2 keeps mirroring intact).
        let (u, v) = (u.rem_euclid(2.0), v.rem_euclid(2.0));
        match self.filter {
            Filter::Nearest => {
                let t = self.texel((u * w).floor() as i64, (v * h).floor() as i64);
                [f32::from(t[0]), f32::from(t[1]), f32::from(t[2])]
            }
            Filter::Bilinear => {
                let x = u * w - 0.5;
                let y = v * h - 0.5;
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let a = self.texel(x0, y0);
                let b = self.texel(x0 + 1, y0);
                let c = self.texel(x0, y0 + 1);
                let d = self.texel(x0 + 1, y0 + 1);
                let mut out = [0.0f32; 3];
                for k in 0..3 {
                    let top = f32::from(a[k]) * (1.0 - fx) + f32::from(b[k]) * fx;
                    let bot = f32::from(c[k]) * (1.0 - fx) + f32::from(d[k]) * fx;
                    out[k] = top * (1.0 - fy) + bot * fy;
                }
                out
            }
        }
    }

    /// Loads a PNG (grey, grey+alpha, RGB, RGBA, palette; 8 or 16 bit) as RGB8.
    pub fn from_png(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|e| SceneError::io(path, e))?;
        let mut decoder = png::Decoder::new(BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let dec_err = |source| SceneError::PngDecode { path: path.to_path_buf(), source };
        let mut reader = decoder.read_info().map_err(dec_err)?;
        let mut buf = vec![0u8; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).map_err(dec_err)?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(SceneError::UnsupportedPng { path: path.into(), what: format!("{:?}", info.bit_depth) });
        }
        let channels = match info.color_type {
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Indexed => {
                return Err(SceneError::UnsupportedPng { path: path.into(), what: "indexed".into() });
            }
        };
        let (w, h) = (info.width as usize, info.height as usize);
        let mut data = Vec::with_capacity(w * h * 3);
        for row in buf.chunks(info.line_size).take(h) {
            for px in row.chunks(channels).take(w) {
                match channels {
                    1 | 2 => data.extend_from_slice(&[px[0], px[0], px[0]]),
                    _ => data.extend_from_slice(&px[..3]),
                }
            }
        }
        Self::new(info.width, info.height, data)
    }

    /// The deterministic procedural "concrete" texture (512x512, tileable): multi-octave
    /// value noise plus random blobs, cracks/lines and speckle, rich in corners for
    /// ORB/SIFT. Same seed, same texture.
    pub fn procedural(seed: u64) -> Self {
        procedural::concrete(seed, 512)
    }

    /// Photo `index` (modulo the number available) from [`data_dir`], or the
    /// procedural texture for `seed` when the directory or its photos are absent
    /// or unreadable. The second value tells which one was returned. Photos use
    /// [`Wrap::Mirror`].
    pub fn photo_or_procedural(index: usize, seed: u64) -> (Self, TextureSource) {
        Self::photo_or_procedural_in(data_dir().as_deref(), index, seed)
    }

    /// [`Texture::photo_or_procedural`] with an explicit data directory (`None` = procedural).
    pub fn photo_or_procedural_in(dir: Option<&Path>, index: usize, seed: u64) -> (Self, TextureSource) {
        if let Some(dir) = dir {
            let photos = photo_paths(dir);
            if !photos.is_empty() {
                let path = &photos[index % photos.len()];
                if let Ok(t) = Self::from_png(path) {
                    return (t.with_wrap(Wrap::Mirror), TextureSource::Photo(path.clone()));
                }
            }
        }
        (Self::procedural(seed), TextureSource::Procedural { seed })
    }
}

/// The real-data directory ([`sim_data::root`]: `$SIM_DATA_DIR` if set, else
/// `../shared/data` relative to the workspace root). `None` when the directory
/// does not exist.
pub fn data_dir() -> Option<PathBuf> {
    let dir = sim_data::root();
    if !dir.is_dir() {
        return None;
    }
    Some(dir.canonicalize().unwrap_or(dir))
}

/// Photos usable as textures under `dir`: `crackforest/images/*.png` then
/// `grabcut/images/*.png`, each group sorted by name. Missing folders are skipped.
pub fn photo_paths(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for sub in ["crackforest/images", "grabcut/images"] {
        let Ok(rd) = std::fs::read_dir(dir.join(sub)) else { continue };
        let mut group: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        group.sort();
        all.extend(group);
    }
    all
}
