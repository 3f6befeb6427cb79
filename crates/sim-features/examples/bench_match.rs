//! Micro-benchmark of brute-force matching (random descriptors, 2000 x 2000).
//! Run: `taskset -c 0 cargo run --release -p sim-features --example bench_match`

use std::time::Instant;

use sim_features::{Descriptors, HammingKernel, MatchOptions, match_descriptors, match_descriptors_with};

mod common;
use common::cpu_time;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut s = 0x1234_5678_9abc_def1u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let n = 2000;
    let bin = |next: &mut dyn FnMut() -> u64| {
        Descriptors::Binary((0..n).map(|_| std::array::from_fn(|_| next() as u8)).collect())
    };
    let (a, b) = (bin(&mut next), bin(&mut next));
    let flt = |next: &mut dyn FnMut() -> u64, dim: usize| {
        Descriptors::Float((0..n * dim).map(|_| (next() >> 40) as f32 / 16_777_216.0).collect(), dim)
    };
    let sets = [
        ("ORB 2000x2000", a, b),
        ("SIFT 2000x2000", flt(&mut next, 128), flt(&mut next, 128)),
        ("XFeat 2000x2000", flt(&mut next, 64), flt(&mut next, 64)),
    ];
    for (name, q, t) in &sets {
        let opts = MatchOptions::default();
        let _ = match_descriptors(q, t, &opts)?;
        // Minimum over repetitions: the least disturbed run on a shared machine.
        let (mut w, mut c, mut found) = (f64::INFINITY, f64::INFINITY, 0);
        for _ in 0..15 {
            let (w0, c0) = (Instant::now(), cpu_time());
            found = match_descriptors(q, t, &opts)?.len();
            w = w.min(w0.elapsed().as_secs_f64());
            c = c.min(cpu_time() - c0);
        }
        println!("{name}: {:.2} ms wall, {:.2} ms cpu ({found} matches)", w * 1e3, c * 1e3);
    }
    // The Hamming kernels side by side (same descriptors, same run).
    let (q, t) = (&sets[0].1, &sets[0].2);
    for kernel in [HammingKernel::Portable, HammingKernel::detect()] {
        let opts = MatchOptions::default();
        let (mut w, mut found) = (f64::INFINITY, 0);
        for _ in 0..15 {
            let w0 = Instant::now();
            found = match_descriptors_with(q, t, &opts, kernel)?.len();
            w = w.min(w0.elapsed().as_secs_f64());
        }
        println!("ORB 2000x2000, {kernel:?} kernel: {:.2} ms wall, minimum of 15 ({found} matches)", w * 1e3);
    }
    Ok(())
}
