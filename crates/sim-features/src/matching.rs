//! Brute-force descriptor matching with Lowe's ratio test (Lowe, IJCV 2004,
//! §7.1: accept the nearest neighbour only if it is closer than `ratio` times
//! the second nearest) and a mutual (cross) check.
//!
//! * Binary: Hamming distance as XOR + popcount on four `u64` words per
//!   256-bit descriptor; each query row is computed into a buffer by a
//!   branch-free loop, then scanned. The kernel is plain Rust compiled twice:
//!   for the build target (x86-64-v2: scalar `popcnt`, `.cargo/config.toml`)
//!   and, chosen at run time by (cached) CPU feature detection, with AVX-512
//!   F/BW/VL + VPOPCNTDQ, where LLVM vectorizes `count_ones` to `vpopcntq`
//!   over eight train descriptors at a time and the row scans to 32 `u16`
//!   lanes ([`HammingKernel`]; figures in BENCHMARKS.md, `bench_match`).
//! * Float: squared L2 via `|q|^2 + |t|^2 - 2 q.t`, the dot products as
//!   blocked SGEMM (`matrixmultiply` through `ndarray`, runtime AVX/FMA
//!   dispatch). Reported distances are Euclidean (not squared).

use crate::error::FeatureError;
use crate::types::Descriptors;
use ndarray::{Array2, ArrayView2, Axis, Slice, linalg::general_mat_mul};

/// Matching options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchOptions {
    /// Lowe ratio (`d1 < ratio * d2`); `None` disables the test.
    pub ratio: Option<f32>,
    /// Keep a match only if the query is also the train descriptor's nearest neighbour.
    pub cross_check: bool,
    /// Reject matches with a larger distance (bits for binary, L2 for float).
    pub max_distance: Option<f32>,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self { ratio: Some(0.8), cross_check: true, max_distance: None }
    }
}

/// One correspondence: `query` row, `train` row and their distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Row in the query set.
    pub query: u32,
    /// Row in the train set.
    pub train: u32,
    /// Hamming bits (binary) or Euclidean distance (float).
    pub distance: f32,
}

/// Nearest neighbours of one query row.
#[derive(Clone, Copy)]
struct RowBest {
    d1: f32,
    d2: f32,
    j: u32,
}

/// Row bests and per-column `(best distance, best row)`.
type Neighbours = (Vec<RowBest>, Vec<(f32, u32)>);

/// The compiled variants of the Hamming matching kernel (same results, bit for bit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HammingKernel {
    /// Build-target instructions only (scalar `popcnt` on x86-64-v2).
    Portable,
    /// AVX-512 F/BW/VL + VPOPCNTDQ (`vpopcntq` on eight words at once).
    Avx512,
}

impl HammingKernel {
    /// The fastest kernel this CPU runs (detected at run time; the standard
    /// library caches the CPUID query).
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
            && std::arch::is_x86_feature_detected!("popcnt")
        {
            return Self::Avx512;
        }
        Self::Portable
    }
}

/// Matches `query` against `train` (same descriptor type and dimension).
pub fn match_descriptors(
    query: &Descriptors,
    train: &Descriptors,
    opts: &MatchOptions,
) -> Result<Vec<Match>, FeatureError> {
    match_descriptors_with(query, train, opts, HammingKernel::detect())
}

/// [`match_descriptors`] with a chosen Hamming kernel (benchmarks and tests);
/// a kernel the CPU lacks falls back to [`HammingKernel::Portable`].
pub fn match_descriptors_with(
    query: &Descriptors,
    train: &Descriptors,
    opts: &MatchOptions,
    kernel: HammingKernel,
) -> Result<Vec<Match>, FeatureError> {
    query.validate()?;
    train.validate()?;
    if let Some(r) = opts.ratio
        && !(r > 0.0 && r <= 1.0)
    {
        return Err(FeatureError::InvalidArgument(format!("ratio {r} not in (0, 1]")));
    }
    let (rows, col_best) = match (query, train) {
        (Descriptors::Binary(q), Descriptors::Binary(t)) => hamming_nn(q, t, kernel),
        (Descriptors::Float(q, dq), Descriptors::Float(t, dt)) if dq == dt => l2_nn(q, t, *dq)?,
        _ => {
            return Err(FeatureError::Incompatible(format!(
                "query {:?} vs train {:?}",
                query.float_dim(),
                train.float_dim()
            )));
        }
    };
    let mut out = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        if !r.d1.is_finite() {
            continue;
        }
        if let Some(ratio) = opts.ratio
            && r.d2.is_finite()
            && r.d1 >= ratio * r.d2
        {
            continue;
        }
        if let Some(m) = opts.max_distance
            && r.d1 > m
        {
            continue;
        }
        if opts.cross_check && col_best[r.j as usize].1 != i as u32 {
            continue;
        }
        out.push(Match { query: i as u32, train: r.j, distance: r.d1 });
    }
    Ok(out)
}

/// Packs 32 bytes into four little-endian `u64` words.
#[inline(always)]
fn pack(d: &[u8; 32]) -> [u64; 4] {
    let mut w = [0u64; 4];
    for (k, c) in d.chunks_exact(8).enumerate() {
        let mut b = [0u8; 8];
        b.copy_from_slice(c);
        w[k] = u64::from_le_bytes(b);
    }
    w
}

/// Hamming distance of two packed descriptors.
#[inline(always)]
pub fn hamming(a: &[u64; 4], b: &[u64; 4]) -> u32 {
    (a[0] ^ b[0]).count_ones() + (a[1] ^ b[1]).count_ones() + (a[2] ^ b[2]).count_ones() + (a[3] ^ b[3]).count_ones()
}

/// Population count of four words with the hardware `popcnt` instruction
/// (x86-64-v2 and later; see `.cargo/config.toml`).
#[cfg(target_feature = "popcnt")]
#[inline(always)]
fn popcount4(a: u64, b: u64, c: u64, d: u64) -> u16 {
    (a.count_ones() + b.count_ones() + c.count_ones() + d.count_ones()) as u16
}

/// Population count of four words, SWAR (Warren, *Hacker's Delight* §5-1):
/// per-byte counts of each word are summed before the horizontal reduction,
/// so the costly part runs once; shifts/ands/adds only, which vectorize on
/// baseline x86-64 (SSE2) where no `popcnt` instruction may be assumed.
#[cfg(not(target_feature = "popcnt"))]
#[inline(always)]
fn popcount4(a: u64, b: u64, c: u64, d: u64) -> u16 {
    const M1: u64 = 0x5555_5555_5555_5555;
    const M2: u64 = 0x3333_3333_3333_3333;
    const M4: u64 = 0x0f0f_0f0f_0f0f_0f0f;
    #[inline(always)]
    fn nibbles(x: u64) -> u64 {
        let x = x - ((x >> 1) & M1);
        (x & M2) + ((x >> 2) & M2)
    }
    // Nibble counts <= 4; two words summed <= 8 per nibble, then fold to bytes.
    let ab = nibbles(a) + nibbles(b);
    let cd = nibbles(c) + nibbles(d);
    let bytes = (ab & M4) + ((ab >> 4) & M4) + (cd & M4) + ((cd >> 4) & M4); // <= 32 per byte
    let s = (bytes & 0x00ff_00ff_00ff_00ff) + ((bytes >> 8) & 0x00ff_00ff_00ff_00ff); // u16 lanes
    let s = s + (s >> 32);
    ((s + (s >> 16)) & 0xffff) as u16
}

/// Per-row best two of an integer distance row, and per-column best update,
/// as separate branch-free passes the compiler vectorizes. Returns `(d1, d2, j)`
/// with `d2 == T::MAX` when there is no second neighbour; `row` must be non-empty.
#[inline(always)]
fn scan_int<T: Copy + Ord>(row: &[T], max: T, i: u32, col_d: &mut [T], col_i: &mut [u32]) -> (T, T, u32) {
    let n = row.len();
    let (col_d, col_i) = (&mut col_d[..n], &mut col_i[..n]);
    for j in 0..n {
        let lt = row[j] < col_d[j];
        col_d[j] = if lt { row[j] } else { col_d[j] };
        col_i[j] = if lt { i } else { col_i[j] };
    }
    let m1 = row.iter().copied().fold(max, T::min);
    let j = row.iter().position(|&d| d == m1).unwrap_or(0);
    let ties = row.iter().filter(|&&d| d == m1).count();
    let m2 = if ties > 1 { m1 } else { row.iter().copied().map(|d| if d > m1 { d } else { max }).fold(max, T::min) };
    (m1, m2, j as u32)
}

/// Hamming distance of four XORed words: `count_ones` when the code is
/// compiled with a hardware popcount (`HW`), else [`popcount4`].
#[inline(always)]
fn popcount_words<const HW: bool>(x0: u64, x1: u64, x2: u64, x3: u64) -> u16 {
    if HW {
        (x0.count_ones() + x1.count_ones() + x2.count_ones() + x3.count_ones()) as u16
    } else {
        popcount4(x0, x1, x2, x3)
    }
}

/// Distances of packed query `a` to every train descriptor (SoA words).
#[inline(always)]
fn hamming_row<const HW: bool>(a: &[u64; 4], out: &mut [u16], w0: &[u64], w1: &[u64], w2: &[u64], w3: &[u64]) {
    let n = out.len();
    let (w0, w1, w2, w3) = (&w0[..n], &w1[..n], &w2[..n], &w3[..n]);
    let [a0, a1, a2, a3] = *a;
    for j in 0..n {
        out[j] = popcount_words::<HW>(a0 ^ w0[j], a1 ^ w1[j], a2 ^ w2[j], a3 ^ w3[j]);
    }
}

/// One query row in one pass, for `n <= 65536` train descriptors: the
/// distances into `out`, the per-column best update (strict `<`: the first row
/// wins ties, as [`scan_int`]), and the row minimum with its first index as
/// the minimum of the key `d << 16 | j` — a plain `min` reduction, so the
/// whole loop vectorizes. The second distance is the minimum over every other
/// column (two more `min` passes). Same `(d1, d2, j)` as [`scan_int`].
#[inline(always)]
fn hamming_row_fused<const HW: bool>(
    a: &[u64; 4],
    i: u32,
    out: &mut [u16],
    w: [&[u64]; 4],
    col_d: &mut [u16],
    col_i: &mut [u32],
) -> (u16, u16, u32) {
    let n = out.len();
    let (w0, w1, w2, w3) = (&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]);
    let (col_d, col_i) = (&mut col_d[..n], &mut col_i[..n]);
    let [a0, a1, a2, a3] = *a;
    let mut key = u32::MAX;
    for j in 0..n {
        let d = popcount_words::<HW>(a0 ^ w0[j], a1 ^ w1[j], a2 ^ w2[j], a3 ^ w3[j]);
        out[j] = d;
        let lt = d < col_d[j];
        col_d[j] = if lt { d } else { col_d[j] };
        col_i[j] = if lt { i } else { col_i[j] };
        key = key.min((u32::from(d) << 16) | j as u32);
    }
    let (d1, j) = ((key >> 16) as u16, (key & 0xffff) as usize);
    let d2 = min_u16(&out[..j]).min(min_u16(out.get(j + 1..).unwrap_or(&[])));
    (d1, d2, j as u32)
}

/// Smallest value of `s` (`u16::MAX` when empty); a plain loop, so it is
/// compiled inside (and with the features of) the calling kernel.
#[inline(always)]
fn min_u16(s: &[u16]) -> u16 {
    let mut m = u16::MAX;
    for &v in s {
        m = m.min(v);
    }
    m
}

/// Runs [`hamming_nn_body`] compiled for `kernel` when the CPU has it.
fn hamming_nn(q: &[[u8; 32]], t: &[[u8; 32]], kernel: HammingKernel) -> Neighbours {
    #[cfg(target_arch = "x86_64")]
    if kernel == HammingKernel::Avx512 && HammingKernel::detect() == HammingKernel::Avx512 {
        // SAFETY: `hamming_nn_avx512` only needs the CPU to support the target
        // features it enables (AVX-512 F/BW/VL/VPOPCNTDQ, POPCNT); `detect()`
        // has just confirmed each of them at run time. It is otherwise safe
        // Rust (bounds-checked slices, no pointers).
        #[allow(unsafe_code)]
        return unsafe { hamming_nn_avx512(q, t) };
    }
    let _ = kernel;
    hamming_nn_body::<false>(q, t)
}

/// [`hamming_nn_body`] with AVX-512 code generation (LLVM turns `count_ones`
/// into `vpopcntq`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vpopcntdq,popcnt")]
fn hamming_nn_avx512(q: &[[u8; 32]], t: &[[u8; 32]]) -> Neighbours {
    hamming_nn_body::<true>(q, t)
}

/// Nearest two train descriptors of every query row, and the nearest query
/// row of every train descriptor; inlined into each compiled kernel. `HW`:
/// the code is compiled with a hardware popcount, use `count_ones` directly.
#[inline(always)]
fn hamming_nn_body<const HW: bool>(q: &[[u8; 32]], t: &[[u8; 32]]) -> Neighbours {
    // Structure of arrays: one vector per 64-bit word for contiguous SIMD loads.
    let mut words: [Vec<u64>; 4] = Default::default();
    for d in t {
        let p = pack(d);
        (0..4).for_each(|k| words[k].push(p[k]));
    }
    let m = t.len();
    let mut col_d = vec![u16::MAX; m];
    let mut col_i = vec![u32::MAX; m];
    let mut buf = vec![0u16; m];
    let [w0, w1, w2, w3] = &words;
    // Plain loops, no closures: closures and iterator adapters are compiled
    // as separate functions without this kernel's target features.
    let mut rows = Vec::with_capacity(q.len());
    for (i, d) in q.iter().enumerate() {
        if m == 0 {
            rows.push(RowBest { d1: f32::INFINITY, d2: f32::INFINITY, j: 0 });
            continue;
        }
        let a = pack(d);
        let (d1, d2, j) = if m <= 1 << 16 {
            hamming_row_fused::<HW>(&a, i as u32, &mut buf, [w0, w1, w2, w3], &mut col_d, &mut col_i)
        } else {
            hamming_row::<HW>(&a, &mut buf, w0, w1, w2, w3);
            scan_int(&buf, u16::MAX, i as u32, &mut col_d, &mut col_i)
        };
        let d2 = if d2 == u16::MAX { f32::INFINITY } else { f32::from(d2) };
        rows.push(RowBest { d1: f32::from(d1), d2, j });
    }
    let col_best = col_d.iter().zip(col_i).map(|(&d, i)| (f32::from(d), i)).collect();
    (rows, col_best)
}

/// Query rows per SGEMM block.
const BLOCK: usize = 256;

fn l2_nn(q: &[f32], t: &[f32], dim: usize) -> Result<Neighbours, FeatureError> {
    let (n, m) = (q.len() / dim, t.len() / dim);
    let shape_err = |e: ndarray::ShapeError| FeatureError::InvalidArgument(e.to_string());
    let tv = ArrayView2::from_shape((m, dim), t).map_err(shape_err)?;
    let tn: Vec<f32> = t.chunks_exact(dim).map(|r| r.iter().map(|v| v * v).sum()).collect();
    // Non-negative f32 bit patterns order like the values: integer passes vectorize.
    let mut col_d = vec![u32::MAX; m];
    let mut col_i = vec![u32::MAX; m];
    let mut rows = Vec::with_capacity(n);
    let mut c = Array2::<f32>::zeros((BLOCK.min(n.max(1)), m));
    let mut buf = vec![0u32; m];
    for start in (0..n).step_by(BLOCK) {
        let end = (start + BLOCK).min(n);
        let qv = ArrayView2::from_shape((end - start, dim), &q[start * dim..end * dim]).map_err(shape_err)?;
        let mut cb = c.slice_axis_mut(Axis(0), Slice::from(0..end - start));
        general_mat_mul(1.0, &qv, &tv.t(), 0.0, &mut cb);
        for (r, i) in (start..end).enumerate() {
            if m == 0 {
                rows.push(RowBest { d1: f32::INFINITY, d2: f32::INFINITY, j: 0 });
                continue;
            }
            let qn: f32 = q[i * dim..(i + 1) * dim].iter().map(|v| v * v).sum();
            let row = cb.row(r);
            let row = row.as_slice().ok_or_else(|| FeatureError::InvalidArgument("non-contiguous block".into()))?;
            for ((o, &dot), &tj) in buf.iter_mut().zip(row).zip(&tn) {
                *o = (qn + tj - 2.0 * dot).max(0.0).to_bits();
            }
            let (d1, d2, j) = scan_int(&buf, u32::MAX, i as u32, &mut col_d, &mut col_i);
            let d2 = if d2 == u32::MAX { f32::INFINITY } else { f32::from_bits(d2).sqrt() };
            rows.push(RowBest { d1: f32::from_bits(d1).sqrt(), d2, j });
        }
    }
    let col_best = col_d.iter().zip(col_i).map(|(&d, i)| (f32::from_bits(d), i)).collect();
    Ok((rows, col_best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Random descriptors; with `near`, each train row is a query row with
    /// `flips` bits flipped, so real matches, ties and ratio rejections occur.
    fn sets(seed: u64, n: usize, m: usize, near: bool, flips: u32) -> (Vec<[u8; 32]>, Vec<[u8; 32]>) {
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let q: Vec<[u8; 32]> = (0..n).map(|_| std::array::from_fn(|_| next() as u8)).collect();
        let t = (0..m)
            .map(|j| {
                if near && !q.is_empty() {
                    let mut d = q[(next() as usize + j) % q.len()];
                    for _ in 0..flips {
                        let b = (next() % 256) as usize;
                        d[b / 8] ^= 1 << (b % 8);
                    }
                    d
                } else {
                    std::array::from_fn(|_| next() as u8)
                }
            })
            .collect();
        (q, t)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The AVX-512 kernel (when this CPU has it; else the fallback again)
        /// gives exactly the portable kernel's matches, and the nearest
        /// neighbour agrees with a naive scalar scan (first index of the minimum).
        #[test]
        fn hamming_kernels_agree(seed in any::<u64>(), n in 0usize..200, m in 0usize..200, near in any::<bool>(), flips in 0u32..40) {
            let (q, t) = sets(seed, n, m, near, flips);
            let (qd, td) = (Descriptors::Binary(q.clone()), Descriptors::Binary(t.clone()));
            let plain = MatchOptions { ratio: None, cross_check: false, max_distance: None };
            for opts in [MatchOptions::default(), plain, MatchOptions { ratio: Some(0.9), cross_check: true, max_distance: Some(60.0) }] {
                let a = match_descriptors_with(&qd, &td, &opts, HammingKernel::Portable).unwrap_or_default();
                let b = match_descriptors_with(&qd, &td, &opts, HammingKernel::detect()).unwrap_or_default();
                prop_assert_eq!(&a, &b);
            }
            let nn = match_descriptors_with(&qd, &td, &plain, HammingKernel::detect()).unwrap_or_default();
            prop_assert_eq!(nn.len(), if m == 0 { 0 } else { n });
            for x in nn {
                let row: Vec<u32> = t.iter().map(|d| hamming(&pack(&q[x.query as usize]), &pack(d))).collect();
                let best = row.iter().copied().min().unwrap_or(u32::MAX);
                prop_assert_eq!(x.distance, best as f32);
                prop_assert_eq!(Some(x.train as usize), row.iter().position(|&d| d == best));
            }
        }
    }

    #[test]
    fn hamming_counts_bits() {
        let a = [0u64; 4];
        let b = [u64::MAX, 1, 0, 3];
        assert_eq!(hamming(&a, &b), 64 + 1 + 2);
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..1000 {
            let w: [u64; 4] = std::array::from_fn(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                s
            });
            assert_eq!(u32::from(popcount4(w[0], w[1], w[2], w[3])), hamming(&w, &a));
        }
        assert_eq!(popcount4(u64::MAX, u64::MAX, u64::MAX, u64::MAX), 256);
    }

    #[test]
    fn float_identity_and_ratio() {
        let d = vec![1.0, 0.0, 0.0, 1.0, 0.7, 0.7];
        let set = Descriptors::Float(d, 2);
        let m = match_descriptors(&set, &set, &MatchOptions::default()).unwrap_or_default();
        assert_eq!(m.len(), 3);
        assert!(m.iter().all(|x| x.query == x.train && x.distance < 1e-3));
    }

    #[test]
    fn incompatible_sets_are_errors() {
        let a = Descriptors::Float(vec![0.0; 4], 2);
        let b = Descriptors::Binary(vec![[0; 32]]);
        assert!(match_descriptors(&a, &b, &MatchOptions::default()).is_err());
        let c = Descriptors::Float(vec![0.0; 6], 3);
        assert!(match_descriptors(&a, &c, &MatchOptions::default()).is_err());
    }

    #[test]
    fn empty_sets_give_no_matches() {
        let a = Descriptors::Binary(vec![]);
        let b = Descriptors::Binary(vec![[1; 32]]);
        assert_eq!(match_descriptors(&a, &b, &MatchOptions::default()).map(|v| v.len()).ok(), Some(0));
        assert_eq!(match_descriptors(&b, &a, &MatchOptions::default()).map(|v| v.len()).ok(), Some(0));
    }
}
