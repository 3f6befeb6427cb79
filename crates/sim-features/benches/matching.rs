//! Brute-force matching, 2000 x 2000 random descriptors (ratio + mutual
//! check): ORB Hamming with the portable and the detected (AVX-512 where the
//! CPU has it) kernel side by side, and float L2 for SIFT / XFeat sizes.
//! Run: `taskset -c 0 cargo bench -p sim-features --bench matching`.

use criterion::{Criterion, criterion_group, criterion_main};
use sim_features::{Descriptors, HammingKernel, MatchOptions, match_descriptors, match_descriptors_with};

fn xorshift(mut s: u64) -> impl FnMut() -> u64 {
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    }
}

fn binary(n: usize, next: &mut impl FnMut() -> u64) -> Descriptors {
    Descriptors::Binary((0..n).map(|_| std::array::from_fn(|_| next() as u8)).collect())
}

fn float(n: usize, dim: usize, next: &mut impl FnMut() -> u64) -> Descriptors {
    Descriptors::Float((0..n * dim).map(|_| (next() >> 40) as f32 / 16_777_216.0).collect(), dim)
}

fn bench(c: &mut Criterion) {
    let mut next = xorshift(0x1234_5678_9abc_def1);
    let n = 2000;
    let opts = MatchOptions::default();
    let (q, t) = (binary(n, &mut next), binary(n, &mut next));
    let mut g = c.benchmark_group("match_2000x2000");
    g.sample_size(20);
    for kernel in [HammingKernel::Portable, HammingKernel::detect()] {
        g.bench_function(format!("orb_{kernel:?}"), |b| {
            b.iter(|| match_descriptors_with(&q, &t, &opts, kernel).map(|m| m.len()))
        });
    }
    for (name, dim) in [("sift_128", 128), ("xfeat_64", 64)] {
        let (q, t) = (float(n, dim, &mut next), float(n, dim, &mut next));
        g.bench_function(name, |b| b.iter(|| match_descriptors(&q, &t, &opts).map(|m| m.len())));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
