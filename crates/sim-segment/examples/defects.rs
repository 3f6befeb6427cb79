//! The click protocol on the rendered small-defect set (`sim_scene::defects`),
//! library path: `cargo run -p sim-segment --example defects -- [geo-grabcut|grabcut] [limit]`.
use sim_segment::eval::{EvalConfig, run_pairs};
use sim_segment::{Image, Mask, Segmenter};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seg: Box<dyn Segmenter> = match args.get(1).map(String::as_str).unwrap_or("geo-grabcut") {
        "grabcut" => Box::new(sim_segment::grabcut::GrabCutSegmenter::plain()),
        _ => Box::new(sim_segment::default_segmenter()),
    };
    let limit = args.get(2).and_then(|v| v.parse().ok());
    let mut specs = sim_scene::defects::small_defect_specs();
    if let Some(only) = args.get(3) {
        specs.retain(|s| s.seed.to_string() == *only);
    }
    let views = specs.iter().take(limit.unwrap_or(usize::MAX)).map(|s| {
        let v = sim_scene::defects::render_defect(s).map_err(|e| sim_segment::SegmentError::BadImage(e.to_string()))?;
        let bgr: Vec<u8> = v.rgb.chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect();
        println!("{} fraction {:.4}", v.name, v.fraction());
        Ok((
            v.name.clone(),
            Image::from_bgr(v.camera.width, v.camera.height, bgr)?,
            Mask::from_bytes(v.camera.width, v.camera.height, v.mask)?,
        ))
    });
    let cfg = EvalConfig::default();
    let r = run_pairs("rendered-defects", views, seg.as_ref(), &cfg)?;
    for i in &r.per_image {
        let at = |k: usize| i.ious.get(k).or(i.ious.last()).copied().unwrap_or(0.0);
        println!(
            "{:<22} iou@1 {:.3} iou@5 {:.3} noc90 {:>2} area@5 {:.2}",
            i.name,
            at(0),
            at(4),
            i.noc90,
            i.area_ratio5
        );
        if std::env::var("TUNE_ROUNDS").is_ok() {
            println!("   {:.3?}", i.ious);
        }
    }
    println!(
        "backend={} images={} miou@1={:.3} miou@5={:.3} noc85={:.2} noc90={:.2} ms/click={:.1}",
        r.backend, r.images, r.miou1, r.miou5, r.noc85, r.noc90, r.ms_per_click
    );
    Ok(())
}
