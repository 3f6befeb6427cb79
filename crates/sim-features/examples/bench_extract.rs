//! Per-frame cost of decoding and feature extraction on the TUM frames, one
//! thread, for a few extractor settings (thread CPU time per frame over a
//! pass of all frames, best of `ROUNDS` passes).
//! Run: `taskset -c 1 cargo run --release -p sim-features --example bench_extract -- ../shared/data/tum_fr2_desk`

use sim_features::{ColorMode, FeatureExtractor, OrbConfig, OrbExtractor, SiftConfig, SiftExtractor, decode};

mod common;
use common::cpu_time;

const ROUNDS: usize = 3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| "../shared/data/tum_fr2_desk".into());
    let mut files: Vec<_> =
        std::fs::read_dir(std::path::Path::new(&dir).join("rgb"))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    files.sort();
    let pngs: Vec<Vec<u8>> = files.iter().map(std::fs::read).collect::<Result<_, _>>()?;
    let greys = pngs.iter().map(|b| decode(b, ColorMode::Grey, 1 << 24)).collect::<Result<Vec<_>, _>>()?;
    let t = cpu_time();
    for b in &pngs {
        decode(b, ColorMode::Grey, 1 << 24)?;
    }
    println!("decode PNG -> grey: {:.2} ms per frame", (cpu_time() - t) / pngs.len() as f64 * 1e3);
    let sift = |f: fn(&mut SiftConfig)| {
        let mut c = SiftConfig::default();
        f(&mut c);
        SiftExtractor::new(c)
    };
    let orb = |f: fn(&mut OrbConfig)| {
        let mut c = OrbConfig::default();
        f(&mut c);
        OrbExtractor::new(c)
    };
    let cases: Vec<(&str, Box<dyn FeatureExtractor>)> = vec![
        ("ORB default", Box::new(orb(|_| {}))),
        ("ORB 1500", Box::new(orb(|c| c.n_features = 1500))),
        ("SIFT upsample 2 (OpenCV doubling)", Box::new(sift(|c| c.upsample = 2.0))),
        ("SIFT upsample 1.5", Box::new(sift(|c| c.upsample = 1.5))),
        ("SIFT upsample 1.25", Box::new(sift(|c| c.upsample = 1.25))),
        ("SIFT upsample 1", Box::new(sift(|c| c.upsample = 1.0))),
        (
            "SIFT upsample 2, 1000 features",
            Box::new(sift(|c| {
                c.upsample = 2.0;
                c.n_features = 1000
            })),
        ),
        (
            "SIFT upsample 2, contrast 0.04",
            Box::new(sift(|c| {
                c.upsample = 2.0;
                c.contrast_threshold = 0.04
            })),
        ),
    ];
    for (name, ex) in &cases {
        // Whole passes are timed (the CPU clock here ticks in 4 ms steps).
        let (mut best, mut n) = (f64::INFINITY, 0);
        for _ in 0..ROUNDS {
            let t = cpu_time();
            n = 0;
            for g in &greys {
                n += ex.extract(g)?.len();
            }
            best = best.min((cpu_time() - t) / greys.len() as f64);
        }
        println!("{name}: {:.1} ms per frame ({:.0} features per frame)", best * 1e3, n as f64 / greys.len() as f64);
    }
    Ok(())
}
