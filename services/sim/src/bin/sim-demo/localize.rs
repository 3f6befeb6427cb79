//! Demo step: spatial anchors and localization through the gateway.
//!
//! * SSL on real data when `SIM_DATA_DIR/tum_fr2_desk` exists: anchors from
//!   pairs of even (reference) frames, triangulated with their ground-truth
//!   poses (the set has no depth); every odd frame is a query localized with
//!   the service's own retrieval among all anchors; error against the
//!   motion-capture ground truth. Without the data, the same on a rendered
//!   sim-scene bridge (RGB-D anchors, exact truth), saying so.
//! * MSL on a panorama: a rendered (synthetic) equirectangular view of the
//!   bridge localized against RGB-D anchors; its pose error against the exact
//!   rendering pose.

use nalgebra::Isometry3;
use serde_json::{Value, json};
use sim_geometry::camera::{Equirectangular, PinholeCamera};
use sim_kit::convert::{rigid, rigid_to_pb};
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_client::LocalizationServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use sim_scene::{RenderOptions, SensorNoise, render_equirect, render_pinhole};
use tonic::transport::Channel;

use crate::{authed, png_rgb};

type Loc = LocalizationServiceClient<Channel>;

fn png(data: Vec<u8>) -> Option<pb::EncodedImage> {
    Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data })
}

fn err(est: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    (
        (est.translation.vector - truth.translation.vector).norm() * 100.0,
        (est.rotation.inverse() * truth.rotation).angle().to_degrees(),
    )
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

async fn new_map(
    ms: &mut MapStoreServiceClient<Channel>,
    tok: &str,
    site: &str,
    id: &str,
    name: &str,
) -> anyhow::Result<String> {
    let map = pb::Map {
        display_name: name.into(),
        kind: pb::MapKind::PointCloud as i32,
        frame: "m_r".into(),
        ..Default::default()
    };
    let req =
        pb::CreateMapRequest { parent: site.into(), map: Some(map), map_id: id.into(), request_id: String::new() };
    Ok(ms.create_map(authed(tok, req)?).await?.into_inner().name)
}

/// Localizes `query` (ORB) and returns the estimated `T_cq^mr` when localized.
async fn localize(
    loc: &mut Loc,
    tok: &str,
    map: &str,
    image: Vec<u8>,
    k: &pb::PinholeIntrinsics,
) -> anyhow::Result<(Option<Isometry3<f64>>, pb::LocalizeResponse)> {
    let req = pb::LocalizeRequest {
        map: map.into(),
        image: png(image),
        camera: Some(*k),
        local_pose: Some(rigid_to_pb("c_q", "m_q", &Isometry3::identity())),
        ..Default::default()
    };
    let r = loc.localize(authed(tok, req)?).await?.into_inner();
    let pose = match r.query_pose.as_ref().filter(|_| r.verdict == pb::LocalizationVerdict::Localized as i32) {
        Some(p) => Some(rigid("query_pose", Some(p))?.iso),
        None => None,
    };
    Ok((pose, r))
}

fn intrinsics(c: &PinholeCamera) -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics { fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, width: c.width, height: c.height, distortion: None }
}

/// An RGB-D anchor of the rendered bridge at `pose` (1.5 cm depth noise).
async fn rendered_anchor(
    loc: &mut Loc,
    tok: &str,
    map: &str,
    scene: &sim_scene::Scene,
    cam: &PinholeCamera,
    pose: &Isometry3<f64>,
    seed: u64,
) -> anyhow::Result<pb::Anchor> {
    let opts =
        RenderOptions { noise: Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: 0.015, seed }), ..Default::default() };
    let f = render_pinhole(scene, cam, pose, &opts);
    let depth = pb::DepthImage {
        encoding: pb::DepthEncoding::RawF32Le as i32,
        data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
        width: f.width,
        height: f.height,
        units_per_metre: 0.0,
    };
    let view = pb::RgbdView {
        image: png(png_rgb(&f.rgb, f.width, f.height)?),
        depth: Some(depth),
        camera: Some(intrinsics(cam)),
        reference_pose: Some(rigid_to_pb("c_r", "m_r", pose)),
    };
    let req = pb::CreateAnchorRequest {
        parent: map.into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(view)),
        ..Default::default()
    };
    Ok(loc.create_anchor(authed(tok, req)?).await?.into_inner())
}

/// Runs the step in `site` (`sites/{id}`); `ok` when most queries localize
/// within 5 cm / 5° and the panorama within 10 cm / 2°.
pub async fn run(channel: Channel, tok: &str, site: &str) -> anyhow::Result<Value> {
    let mut ms = MapStoreServiceClient::new(channel.clone());
    let mut loc =
        LocalizationServiceClient::new(channel).max_decoding_message_size(64 << 20).max_encoding_message_size(64 << 20);
    let bridge = sim_scene::library::bridge_abutment_with(&sim_scene::library::BridgeConfig {
        use_photos: false,
        ..Default::default()
    })?;
    let orbit = bridge.trajectory(72);

    // 1. SSL: anchors from reference frames, queries localized by retrieval.
    let data = sim_data::find("tum_fr2_desk", "groundtruth.txt")?;
    let ssl_map = new_map(&mut ms, tok, site, "ssl", "SSL anchors").await?;
    let (mut errs, mut queries, mut good) = (Vec::new(), 0usize, 0usize);
    let source = if let Some(data) = data {
        let seq = sim_data::tum::load(&data)?;
        let camera = sim_kit::convert::camera_to_pb(&seq.camera);
        let refs: Vec<usize> = (0..seq.frames.len()).step_by(2).collect();
        let mut anchors = 0;
        for w in refs.windows(2) {
            let posed = |i: usize| -> anyhow::Result<pb::PosedImage> {
                Ok(pb::PosedImage {
                    image: png(std::fs::read(&seq.frames[i].rgb)?),
                    camera: Some(camera),
                    pose: Some(rigid_to_pb("c_r", "m_r", &seq.frames[i].pose)),
                })
            };
            let source = pb::create_anchor_request::Source::PosedImages(pb::PosedImages {
                images: vec![posed(w[0])?, posed(w[1])?],
            });
            let req = pb::CreateAnchorRequest { parent: ssl_map.clone(), source: Some(source), ..Default::default() };
            match loc.create_anchor(authed(tok, req)?).await {
                Ok(_) => anchors += 1,
                Err(e) => println!("  anchor from frames {},{}: {} ({:?})", w[0], w[1], e.message(), e.code()),
            }
        }
        println!(
            "  {anchors} anchors from TUM fr2_desk reference frames (even frames, triangulated with ground-truth poses)"
        );
        for q in (1..seq.frames.len()).step_by(2) {
            queries += 1;
            let (pose, r) = localize(&mut loc, tok, &ssl_map, std::fs::read(&seq.frames[q].rgb)?, &camera).await?;
            match pose {
                Some(p) => {
                    let (dt, dr) = err(&p, &seq.frames[q].pose);
                    good += usize::from(dt < 5.0 && dr < 5.0);
                    errs.push((dt, dr));
                    println!(
                        "  query frame {q:>2}: {dt:5.2} cm {dr:5.2}° vs ground truth ({} inliers, {} anchors)",
                        r.inlier_count,
                        r.anchors_used.len()
                    );
                }
                None => println!("  query frame {q:>2}: not localized: {}", r.message),
            }
        }
        "tum_fr2_desk"
    } else {
        println!(
            "  skipped: no data (using rendered scene) — {} not found",
            sim_data::root().join("tum_fr2_desk").display()
        );
        let cam = PinholeCamera::from_hfov(640, 480, 60.0);
        for i in [0usize, 2, 4] {
            rendered_anchor(&mut loc, tok, &ssl_map, &bridge.scene, &cam, &orbit[i], i as u64).await?;
        }
        for q in [1usize, 3] {
            queries += 1;
            let f = render_pinhole(&bridge.scene, &cam, &orbit[q], &RenderOptions::default());
            let (pose, r) =
                localize(&mut loc, tok, &ssl_map, png_rgb(&f.rgb, f.width, f.height)?, &intrinsics(&cam)).await?;
            match pose {
                Some(p) => {
                    let (dt, dr) = err(&p, &orbit[q]);
                    good += usize::from(dt < 5.0 && dr < 5.0);
                    errs.push((dt, dr));
                    println!("  rendered query {q}: {dt:5.2} cm {dr:5.2}° vs exact truth ({} inliers)", r.inlier_count);
                }
                None => println!("  rendered query {q}: not localized: {}", r.message),
            }
        }
        "rendered bridge (synthetic)"
    };
    let med_cm = median(errs.iter().map(|e| e.0).collect());
    let med_deg = median(errs.iter().map(|e| e.1).collect());
    println!(
        "  SSL ({source}): {}/{queries} localized, median {:.2} cm / {:.2}°, {good}/{queries} within 5 cm / 5°",
        errs.len(),
        med_cm.unwrap_or(f64::NAN),
        med_deg.unwrap_or(f64::NAN)
    );

    // 2. MSL on a rendered panorama (4 cubemap faces solved jointly).
    let pano_map = new_map(&mut ms, tok, site, "pano", "Panorama anchors").await?;
    let cam = PinholeCamera::from_hfov(384, 384, 90.0);
    for i in [0usize, 2] {
        rendered_anchor(&mut loc, tok, &pano_map, &bridge.scene, &cam, &orbit[i], 100 + i as u64).await?;
    }
    let pano_pose = orbit[1];
    let f = render_equirect(&bridge.scene, &Equirectangular::new(1024, 512), &pano_pose, &RenderOptions::default());
    let req = pb::LocalizePanoramaRequest {
        map: pano_map.clone(),
        image: png(png_rgb(&f.rgb, f.width, f.height)?),
        cubemap_faces: 4,
        ..Default::default()
    };
    let out = loc.localize_panorama(authed(tok, req)?).await?.into_inner();
    let res = out.result.unwrap_or_default();
    let pano_err = match res.query_pose.as_ref().filter(|_| res.verdict == pb::LocalizationVerdict::Localized as i32) {
        Some(p) => {
            let e = err(&rigid("query_pose", Some(p))?.iso, &pano_pose);
            println!(
                "  panorama (synthetic, rendered bridge, 1024x512): {:.2} cm {:.2}° vs exact pose ({} inliers over 4 faces), stored as {}",
                e.0,
                e.1,
                res.inlier_count,
                out.panorama.as_ref().map_or("-", |p| p.name.as_str())
            );
            Some(e)
        }
        None => {
            println!("  panorama (synthetic): not localized: {}", res.message);
            None
        }
    };
    let ssl_ok = queries > 0 && good * 10 >= queries * 8;
    let pano_ok = pano_err.is_some_and(|(t, r)| t < 10.0 && r < 2.0);
    Ok(json!({
        "step": "localization",
        "ok": ssl_ok && pano_ok,
        "ssl": {
            "source": source, "map": ssl_map, "queries": queries, "localized": errs.len(),
            "median_cm": med_cm, "median_deg": med_deg, "within_5cm_5deg": good,
        },
        "panorama": {
            "synthetic": true, "map": pano_map,
            "localized": pano_err.is_some(),
            "error_cm": pano_err.map(|e| e.0), "error_deg": pano_err.map(|e| e.1),
            "stored": out.panorama.map(|p| p.name),
        },
    }))
}
