//! `sim-bench localization --focal-error`: rendered queries (synthetic,
//! `sim-scene` bridge abutment, exact truth) sent with the focal length off
//! by a factor, through the real stack (gateway -> localization -> map store
//! on PostgreSQL). Two sets: `orbit` (RGB-D anchors every 20° around the
//! pier, queries in between) and `wall` (anchors 3.5 m from the abutment
//! wall, headset queries 2 m from it, turned a little: a mostly planar
//! scene). Per set and factor: LOCALIZED answers and how many are more than
//! 50 cm off, INTRINSICS_MISMATCH answers, LOCALIZED answers whose focal
//! length could not be checked (confidence < 1), and the median position
//! error. Last line: one JSON object.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use sim_proto::v1 as pb;
use sim_scene::library::{BridgeConfig, bridge_abutment_with};
use sim_scene::{Frame, RenderOptions, SensorNoise, look_at, render_pinhole};

use crate::localization::{BenchStack, authed, pct, png, rigid};

/// Focal factors sent (given fx = factor * true fx).
const FACTORS: [f64; 6] = [1.0, 0.8, 1.2, 0.5, 1.5, 2.0];

fn encode(f: &Frame, dir: &std::path::Path, name: &str) -> anyhow::Result<Vec<u8>> {
    let path = dir.join(format!("{name}.png"));
    sim_scene::write_rgb_png(&path, f)?;
    Ok(std::fs::read(&path)?)
}

fn camera(w: u32, h: u32, hfov: f64) -> sim_data::tum::Camera {
    sim_data::tum::Camera::from_hfov(w, h, hfov)
}

/// Camera poses in the world frame.
type Poses = Vec<Isometry3<f64>>;

/// `(anchor poses, query poses)` of a set.
fn set(name: &str) -> anyhow::Result<(Poses, Poses)> {
    let up = Vector3::z();
    let at = |e: [f64; 3], t: [f64; 3]| {
        look_at(&Point3::from(e), &Point3::from(t), &up).ok_or_else(|| anyhow::anyhow!("look_at {e:?}"))
    };
    match name {
        "orbit" => {
            let b = bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() })?;
            let poses = b.trajectory(36);
            Ok((poses.iter().step_by(2).copied().collect(), poses.iter().skip(1).step_by(2).copied().collect()))
        }
        _ => {
            let anchors = (-2..=2).map(|i| at([3.5, 2.0 * f64::from(i), 1.6], [0.0, 2.0 * f64::from(i), 1.6]));
            let queries = (0..8).map(|i| {
                let y = -3.0 + f64::from(i) * 0.85;
                let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (f64::from(i % 3) - 1.0) * 0.15);
                at([2.0, y, 1.5], [0.0, y, 1.5]).map(|p| p * Isometry3::from_parts(Default::default(), turn))
            });
            Ok((anchors.collect::<Result<_, _>>()?, queries.collect::<Result<_, _>>()?))
        }
    }
}

pub async fn run() -> anyhow::Result<()> {
    let bridge = bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() })?;
    let cam = camera(640, 480, 60.0);
    let dir = std::env::temp_dir().join(format!("sim-bench-focal-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&dir)?;
    let render = |pose: &Isometry3<f64>, depth_sigma: f64, seed: u64| {
        let noise = Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: depth_sigma, seed });
        render_pinhole(&bridge.scene, &cam, pose, &RenderOptions { noise, ..Default::default() })
    };
    let mut sets = serde_json::Map::new();
    for name in ["orbit", "wall"] {
        let mut b = BenchStack::start(name).await?;
        let (anchor_poses, query_poses) = set(name)?;
        for (i, pose) in anchor_poses.iter().enumerate() {
            let f = render(pose, 0.015, i as u64);
            let view = pb::RgbdView {
                image: png(encode(&f, &dir, "a")?),
                depth: Some(pb::DepthImage {
                    encoding: pb::DepthEncoding::RawF32Le as i32,
                    data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
                    width: f.width,
                    height: f.height,
                    units_per_metre: 0.0,
                }),
                camera: Some(sim_kit::convert::camera_to_pb(&cam)),
                reference_pose: rigid("c_r", "m_r", pose),
            };
            let req = pb::CreateAnchorRequest {
                parent: b.map.clone(),
                source: Some(pb::create_anchor_request::Source::Rgbd(view)),
                ..Default::default()
            };
            if let Err(e) = b.loc.create_anchor(authed(req)).await {
                println!("{name} anchor {i}: {} {}", e.code(), e.message());
            }
        }
        let queries: Vec<Vec<u8>> = query_poses
            .iter()
            .enumerate()
            .map(|(i, p)| encode(&render(p, 0.0, 100 + i as u64), &dir, "q"))
            .collect::<Result<_, _>>()?;
        let mut rows = serde_json::Map::new();
        for k in FACTORS {
            let given = sim_data::tum::Camera { fx: cam.fx * k, fy: cam.fy * k, ..cam };
            let (mut localized, mut far, mut mismatch, mut unchecked) = (0, 0, 0, 0);
            let (mut errs, mut ms) = (Vec::new(), Vec::new());
            for (qi, img) in queries.iter().enumerate() {
                let req = pb::LocalizeRequest {
                    map: b.map.clone(),
                    image: png(img.clone()),
                    camera: Some(sim_kit::convert::camera_to_pb(&given)),
                    local_pose: rigid("c_q", "m_q", &Isometry3::identity()),
                    ..Default::default()
                };
                let t = Instant::now();
                let r = b.loc.localize(authed(req)).await?.into_inner();
                ms.push(t.elapsed().as_secs_f64() * 1e3);
                let est = r.intrinsics_check.as_ref().map_or(f64::NAN, |c| c.estimated_focal_px / cam.fx);
                mismatch += usize::from(r.failure == pb::LocalizationFailure::IntrinsicsMismatch as i32);
                let pose = r.query_pose.as_ref().filter(|_| r.verdict == pb::LocalizationVerdict::Localized as i32);
                let Some(pose) = pose else {
                    println!("{name} x{k} query {qi}: {:?} (fx est x{est:.3}) {}", r.failure(), r.message);
                    continue;
                };
                localized += 1;
                unchecked += usize::from(r.confidence < 1.0);
                let e = sim_kit::convert::rigid("query_pose", Some(pose))?.iso;
                let dt = (e.translation.vector - query_poses[qi].translation.vector).norm() * 100.0;
                far += usize::from(dt > 50.0);
                errs.push(dt);
                println!("{name} x{k} query {qi}: LOCALIZED conf {} err {dt:.1} cm (fx est x{est:.3})", r.confidence);
            }
            let row = serde_json::json!({
                "queries": queries.len(),
                "localized": localized,
                "localized_over_50cm": far,
                "intrinsics_mismatch": mismatch,
                "localized_unchecked": unchecked,
                "median_cm": pct(&mut errs, 0.5),
                "median_ms": pct(&mut ms, 0.5),
            });
            println!("{name} focal x{k}: {row}");
            rows.insert(format!("x{k}"), row);
        }
        sets.insert(name.into(), serde_json::Value::Object(rows));
        b.stop().await;
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("{}", serde_json::json!({ "focal_error": sets }));
    Ok(())
}
