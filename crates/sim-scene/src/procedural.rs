//! Deterministic procedural textures: tileable value-noise "concrete", a rougher
//! "spalling" variant, and ArUco-like fiducial patterns.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::texture::{Filter, Texture};

/// SplitMix64 finaliser: a good 64-bit integer hash.
pub(crate) fn hash64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Uniform value in `[0, 1)` from a hash.
fn unit(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Tileable value noise with `period` lattice cells across `[0, 1)`, smooth-step interpolated.
fn value_noise(seed: u64, period: u32, x: f32, y: f32) -> f32 {
    let p = period.max(1) as i64;
    let (fx, fy) = (x * period as f32, y * period as f32);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0, fy - y0);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let lattice = |i: i64, j: i64| {
        let (i, j) = (i.rem_euclid(p) as u64, j.rem_euclid(p) as u64);
        unit(hash64(seed ^ hash64(i.wrapping_mul(0x1_0000_0001) ^ (j << 20) ^ (p as u64) << 42)))
    };
    let (i, j) = (x0 as i64, y0 as i64);
    let a = lattice(i, j) + (lattice(i + 1, j) - lattice(i, j)) * sx;
    let b = lattice(i, j + 1) + (lattice(i + 1, j + 1) - lattice(i, j + 1)) * sx;
    a + (b - a) * sy
}

/// Multi-octave noise in roughly `[-1, 1]`; octave `k` has `base << k` cells and weight `gain^k`.
fn fbm(seed: u64, base: u32, octaves: u32, gain: f32, x: f32, y: f32) -> f32 {
    let (mut sum, mut norm, mut amp) = (0.0, 0.0, 1.0);
    for k in 0..octaves {
        sum += amp * (2.0 * value_noise(hash64(seed + u64::from(k)), base << k, x, y) - 1.0);
        norm += amp;
        amp *= gain;
    }
    sum / norm
}

/// Palette and feature density of a procedural material.
struct Style {
    base: [f32; 3],
    contrast: f32,
    gain: f32,
    blobs: usize,
    lines: usize,
    speckle: f32,
}

fn paint(seed: u64, size: u32, style: &Style) -> Texture {
    let n = size.max(8) as usize;
    let mut rng = StdRng::seed_from_u64(hash64(seed ^ 0x5EED));
    let tint: [f32; 3] = std::array::from_fn(|_| rng.random_range(-12.0..12.0));
    let mut lum = vec![0.0f32; n * n];
    for (idx, l) in lum.iter_mut().enumerate() {
        let (x, y) = ((idx % n) as f32 / n as f32, (idx / n) as f32 / n as f32);
        let s = hash64(seed ^ (idx as u64).wrapping_mul(0xA24B_AED4_963E_E407));
        *l = style.contrast * fbm(seed, 4, 7, style.gain, x, y) + style.speckle * (2.0 * unit(s) - 1.0);
    }
    let stamp = |cx: f32, cy: f32, r: f32, delta: f32, lum: &mut [f32]| {
        let ri = r.ceil() as i64 + 1;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d = ((dx * dx + dy * dy) as f32).sqrt();
                if d <= r {
                    let x = (cx as i64 + dx).rem_euclid(n as i64) as usize;
                    let y = (cy as i64 + dy).rem_euclid(n as i64) as usize;
                    lum[y * n + x] += delta * (1.0 - 0.3 * d / r.max(1.0));
                }
            }
        }
    };
    for _ in 0..style.blobs {
        let (cx, cy) = (rng.random_range(0.0..n as f32), rng.random_range(0.0..n as f32));
        let r = rng.random_range(2.0..(n as f32 / 24.0).max(3.0));
        let delta = if rng.random_bool(0.6) { -1.0 } else { 1.0 } * rng.random_range(30.0..80.0);
        stamp(cx, cy, r, delta, &mut lum);
    }
    for _ in 0..style.lines {
        let (mut x, mut y) = (rng.random_range(0.0..n as f32), rng.random_range(0.0..n as f32));
        let mut ang = rng.random_range(0.0..std::f32::consts::TAU);
        let len = rng.random_range(n as f32 / 16.0..n as f32 / 4.0);
        let width = rng.random_range(0.6..1.8);
        let delta = -rng.random_range(40.0..90.0);
        let steps = (len / 0.7) as usize;
        for _ in 0..steps {
            stamp(x, y, width, delta / (width * 2.0), &mut lum);
            ang += rng.random_range(-0.25..0.25);
            x += 0.7 * ang.cos();
            y += 0.7 * ang.sin();
        }
    }
    let mut data = Vec::with_capacity(n * n * 3);
    for l in lum {
        data.extend(style.base.iter().zip(&tint).map(|(b, t)| (b + t * 0.5 + l).clamp(0.0, 255.0) as u8));
    }
    texture_unchecked(n as u32, data)
}

fn texture_unchecked(size: u32, data: Vec<u8>) -> Texture {
    // Dimensions are non-zero and the length is size^2 * 3 by construction.
    Texture::new(size, size, data).unwrap_or_else(|_| Texture::solid([128, 128, 128]))
}

/// Tileable grey "concrete" texture of `size x size` texels for `seed`.
pub fn concrete(seed: u64, size: u32) -> Texture {
    let style = Style { base: [150.0, 148.0, 142.0], contrast: 55.0, gain: 0.7, blobs: 90, lines: 30, speckle: 14.0 };
    paint(seed, size, &style)
}

/// Darker, rougher, brownish "spalling" (exposed aggregate) texture: visually distinct from concrete.
pub fn spalling(seed: u64, size: u32) -> Texture {
    let style = Style { base: [112.0, 86.0, 66.0], contrast: 70.0, gain: 0.8, blobs: 220, lines: 10, speckle: 22.0 };
    paint(seed ^ 0x5BA1_1106, size, &style)
}

/// Cells across an ArUco-like marker texture: 1 white quiet-zone cell, 1 black border
/// cell, [`MARKER_BITS`] data cells, 1 black border cell, 1 white quiet-zone cell.
pub const MARKER_CELLS: u32 = MARKER_BITS + 4;
/// Data bits per side of the marker (4x4, like `DICT_4X4`).
pub const MARKER_BITS: u32 = 4;

/// The 4x4 data bits of marker `id` (row-major, `true` = white), derived by hashing;
/// never all equal, so the border stays detectable.
pub fn marker_bits(id: u32) -> [[bool; MARKER_BITS as usize]; MARKER_BITS as usize] {
    let mut h = hash64(u64::from(id) ^ 0xA7C0_0000);
    loop {
        let bits = (h & 0xFFFF) as u16;
        if bits.count_ones() >= 4 && bits.count_ones() <= 12 {
            return std::array::from_fn(|r| std::array::from_fn(|c| bits >> (r * 4 + c) & 1 == 1));
        }
        h = hash64(h);
    }
}

/// ArUco-like marker texture for `id`, `cell_px` texels per cell, nearest filtering.
/// The texture spans the quiet zone: the black square occupies cells `1..MARKER_CELLS-1`.
pub fn marker(id: u32, cell_px: u32) -> Texture {
    let cell = cell_px.max(1) as usize;
    let cells = MARKER_CELLS as usize;
    let n = cells * cell;
    let bits = marker_bits(id);
    let mut data = Vec::with_capacity(n * n * 3);
    for y in 0..n {
        for x in 0..n {
            let (cx, cy) = (x / cell, y / cell);
            let white = if cx == 0 || cy == 0 || cx == cells - 1 || cy == cells - 1 {
                true
            } else if cx == 1 || cy == 1 || cx == cells - 2 || cy == cells - 2 {
                false
            } else {
                bits[cy - 2][cx - 2]
            };
            let g = if white { 245 } else { 10 };
            data.extend_from_slice(&[g, g, g]);
        }
    }
    texture_unchecked(n as u32, data).with_filter(Filter::Nearest)
}
