//! Measure backends with the click protocol:
//! `cargo run --release -p sim-segment --example measure -- <grabcut|crackforest> <backend> [limit]`
use sim_segment::eval::{EvalConfig, run_with};
use sim_segment::{Mode, Segmenter};

fn backend(name: &str) -> Option<Box<dyn Segmenter>> {
    Some(match name {
        "grabcut" => Box::new(sim_segment::grabcut::GrabCutSegmenter::plain()),
        "geo-grabcut-accurate" => Box::new(sim_segment::grabcut::GrabCutSegmenter::hybrid_accurate()),
        "geo-grabcut" => {
            let mut c = sim_segment::grabcut::GrabCutConfig::default();
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
            if let Some(v) = env("WORK_SIDE") {
                c.work_side = v as u32;
                c.geo.work_side = v as u32;
            }
            if let Some(v) = env("ITERS") {
                c.iterations = v as i32;
            }
            if let Some(v) = env("CROP") {
                c.crop_margin = v as f32;
            }
            if let Some(v) = env("PREV_OFF") {
                c.geo.prev_offset = v as f32;
            }
            if let Some(v) = env("BORDER_OFF") {
                c.geo.border_offset = v as f32;
            }
            if let Some(v) = env("EPS") {
                c.geo.eps = v as f32;
            }
            if let Some(v) = env("RADIUS") {
                c.seed_radius = v as f32;
                c.geo.seed_radius = v as f32;
            }
            if let Some(v) = env("REFINE") {
                c.refine_side = v as u32;
            }
            if let Some(v) = env("BAND") {
                c.refine_band = v as f32;
            }
            if let Some(v) = env("REUSE") {
                c.reuse_models = v != 0.0;
            }
            Box::new(sim_segment::grabcut::GrabCutSegmenter::new("geo-grabcut", c))
        }
        "geodesic" => Box::new(sim_segment::geodesic::GeodesicSegmenter::default()),
        "superpixel" => Box::new(sim_segment::superpixel::SuperpixelSegmenter::default()),
        "thin" => {
            let mut c = sim_segment::thin::ThinConfig::default();
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f32>().ok());
            if let Some(v) = env("THR") {
                c.threshold = v;
            }
            if let Some(v) = env("BETA") {
                c.beta = v;
            }
            if let Some(v) = env("CFRAC") {
                c.c_frac = v;
            }
            if let Some(v) = env("WEAK") {
                c.weak_cost = v;
            }
            if let Some(v) = env("REACH") {
                c.max_reach = v;
            }
            if std::env::var("SMALL").is_ok() {
                c.sigmas = vec![1.0, 1.5, 2.0];
            }
            Box::new(sim_segment::thin::ThinSegmenter::new(c))
        }
        "default" => Box::new(sim_segment::default_segmenter()),
        _ => return None,
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ds = args.get(1).cloned().unwrap_or_else(|| "grabcut".into());
    let be = args.get(2).cloned().unwrap_or_else(|| "default".into());
    let limit = args.get(3).and_then(|s| s.parse().ok());
    let root = sim_data::root();
    let _ = opencv::core::set_num_threads(1);
    let Some(seg) = backend(&be) else {
        eprintln!("unknown backend {be}");
        std::process::exit(2);
    };
    let mode = if ds == "crackforest" && std::env::var("MODE").as_deref() != Ok("region") {
        Mode::ThinStructure
    } else {
        Mode::Region
    };
    let cfg = EvalConfig { mode, limit, ..EvalConfig::default() };
    match run_with(&root.join(&ds), seg.as_ref(), &cfg) {
        Ok(r) => {
            println!(
                "{ds} {be} mode={:?} n={} NoC@85={:.2} NoC@90={:.2} mIoU@1={:.3} mIoU@5={:.3} area@5={:.3} BF@5={:.3} ms/click={:.1}",
                mode, r.images, r.noc85, r.noc90, r.miou1, r.miou5, r.area_ratio5, r.bf5, r.ms_per_click
            );
            let c: Vec<String> = r.miou_curve.iter().map(|v| format!("{v:.3}")).collect();
            println!("  mIoU curve: {}", c.join(" "));
            if std::env::var("VERBOSE").is_ok() {
                for p in &r.per_image {
                    println!(
                        "  {} noc90={} iou5={:.3} ms={:.1}",
                        p.name,
                        p.noc90,
                        p.ious.get(4).or(p.ious.last()).copied().unwrap_or(0.0),
                        p.ms_per_click
                    );
                    if std::env::var("VERBOSE").as_deref() == Ok("2") {
                        let c: Vec<String> = p.ious.iter().map(|v| format!("{v:.3}")).collect();
                        println!("    {}", c.join(" "));
                    }
                }
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
