//! Demo step: interactive segmentation through the gateway with simulated
//! clicks. The image is a real GrabCut benchmark image from
//! `$SIM_DATA_DIR/grabcut` when present, else a rendered sim-scene wall with a
//! spalling region (exact truth). Every round is one `Segment` call with all
//! clicks so far and the previous round's mask; clicks follow the standard
//! protocol (first at the object's deepest interior point, then at the deepest
//! point of the largest error region), and the IoU against the ground-truth
//! mask is printed per round.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::{Value, json};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_segmentation::sim_segment::codec;
use sim_segmentation::sim_segment::eval::{dataset_pairs, next_click};
use sim_segmentation::sim_segment::{Image, Mask, cvutil, metrics};
use tonic::transport::Channel;

use crate::authed;

/// Rounds (clicks) at most.
const MAX_ROUNDS: usize = 5;
/// IoU the step must reach by the last round to count as ok.
const OK_IOU: f64 = 0.85;

/// The GrabCut image used (first by name, or `SIM_DEMO_GRABCUT_IMAGE`), if the data is present.
fn grabcut() -> anyhow::Result<Option<(String, Image, Mask)>> {
    let Some(root) = std::env::var_os(sim_kit::env::DATA_DIR).map(PathBuf::from) else { return Ok(None) };
    let dir = root.join("grabcut");
    if !dir.join("images").is_dir() {
        return Ok(None);
    }
    let pairs = dataset_pairs(&dir)?;
    let want = std::env::var(sim_kit::env::DEMO_GRABCUT_IMAGE).ok();
    let Some((name, ip, mp)) = pairs.into_iter().find(|p| want.as_ref().is_none_or(|w| *w == p.0)) else {
        return Ok(None);
    };
    Ok(Some((format!("grabcut/{name}"), cvutil::load_image(&ip)?, cvutil::load_mask(&mp)?)))
}

/// A rendered spalling wall (640x480) and its exact region mask.
fn rendered() -> anyhow::Result<(String, Image, Mask)> {
    use nalgebra::{Point3, Vector3};
    let wall = sim_scene::library::spalling_wall(7, false)?;
    let sp = &wall.spalling;
    let centre = Point3::from(
        sp.boundary_world.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / sp.boundary_world.len() as f64,
    );
    let eye = centre + sp.normal.into_inner() * 2.2;
    let pose = sim_scene::render::look_at(&eye, &centre, &Vector3::z())
        .ok_or_else(|| anyhow::anyhow!("degenerate camera pose"))?;
    let camera = sim_geometry::camera::PinholeCamera::new(520.0, 520.0, 320.0, 240.0, 640, 480);
    let frame =
        sim_scene::render::render_pinhole(&wall.scene, &camera, &pose, &sim_scene::render::RenderOptions::default());
    let bgr: Vec<u8> = frame.rgb.chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect();
    let image = Image::from_bgr(frame.width, frame.height, bgr)?;
    let mask = Mask::from_bytes(frame.width, frame.height, frame.mask_of(sp.surface_id))?;
    Ok(("rendered spalling wall (sim-scene)".into(), image, mask))
}

pub async fn run(channel: Channel, token: &str) -> anyhow::Result<Value> {
    let (name, image, truth, real) = match grabcut()? {
        Some((n, i, m)) => (n, i, m, true),
        None => {
            println!("  segment: skipped: no data (using rendered scene) — $SIM_DATA_DIR/grabcut not found");
            let (n, i, m) = rendered()?;
            (n, i, m, false)
        }
    };
    let png = pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: codec::encode_image(&image)? };
    let mut client = SegmentationServiceClient::new(channel);
    let (mut seeds, mut prev_png, mut prev_mask) = (Vec::new(), None::<Vec<u8>>, None::<Mask>);
    let (mut ious, mut ms) = (Vec::new(), Vec::new());
    let mut backend = String::new();
    for round in 1..=MAX_ROUNDS {
        let Some(click) = next_click(prev_mask.as_ref(), &truth)? else { break };
        let label = if click.is_positive() { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
        seeds.push(pb::Seed {
            label: label as i32,
            position: Some(pb::seed::Position::Pixel(pb::Point2 { x: f64::from(click.x), y: f64::from(click.y) })),
        });
        let req = pb::SegmentRequest {
            image: Some(png.clone()),
            seeds: seeds.clone(),
            previous_mask: prev_png
                .take()
                .map(|data| pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data }),
            ..Default::default()
        };
        let t = Instant::now();
        let resp = client.segment(authed(token, req)?).await?.into_inner();
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        let data = resp.mask.map(|m| m.data).unwrap_or_default();
        let mask = codec::decode_mask_png(&data).map_err(|e| anyhow::anyhow!("response mask: {e}"))?;
        let iou = metrics::iou(&mask, &truth);
        println!(
            "  segment round {round}: {} click at ({}, {}) -> IoU {iou:.3} vs ground truth, {} region(s), quality {:.2}, {:.0} ms",
            if click.is_positive() { "positive" } else { "negative" },
            click.x,
            click.y,
            resp.regions.len(),
            resp.quality,
            ms[ms.len() - 1]
        );
        backend = resp.backend;
        ious.push(iou);
        prev_png = Some(data);
        prev_mask = Some(mask);
    }
    let last = ious.last().copied().unwrap_or(0.0);
    let ok = last >= OK_IOU;
    println!(
        "  segment: {name} ({}x{}), backend {backend}: IoU {last:.3} after {} click(s) (ok needs >= {OK_IOU})",
        image.width(),
        image.height(),
        ious.len()
    );
    Ok(json!({
        "step": "segment", "ok": ok, "image": name, "real_data": real, "backend": backend,
        "width": image.width(), "height": image.height(),
        "iou_per_round": ious, "ms_per_round": ms, "final_iou": last,
    }))
}
