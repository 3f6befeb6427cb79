//! `sim-demo`: the end-to-end demo, run against a live gateway by `scripts/demo`.
//! Prints a readable summary and writes a JSON report.

mod localize;
mod measure;
mod segment;
mod session;

use std::time::Instant;

use clap::Parser;
use serde_json::json;
use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_client::AdminServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;
use tonic_health::pb::health_client::HealthClient;

#[derive(Debug, Parser)]
#[command(name = "sim-demo", about = "End-to-end SIM demo through the gateway")]
struct Args {
    /// Gateway URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    gateway: String,
    /// Bearer token (the bootstrap admin token).
    #[arg(long, env = sim_kit::env::BOOTSTRAP_TOKEN)]
    token: String,
    /// Where to write the JSON report.
    #[arg(long, default_value = "target/demo/report.json")]
    report: String,
}

fn authed<T>(token: &str, msg: T) -> anyhow::Result<Request<T>> {
    let mut r = Request::new(msg);
    r.metadata_mut().insert("authorization", MetadataValue::try_from(format!("Bearer {token}"))?);
    Ok(r)
}

/// PNG bytes of an RGB8 image.
fn png_rgb(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    encode_png(rgb, w, h, png::ColorType::Rgb)
}

/// PNG bytes of an 8-bit grey image.
fn png_gray(grey: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    encode_png(grey, w, h, png::ColorType::Grayscale)
}

fn encode_png(data: &[u8], w: u32, h: u32, color: png::ColorType) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(color);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(data)?;
    Ok(out)
}

/// Decodes an 8-bit grey PNG.
fn decode_gray(bytes: &[u8]) -> Option<Vec<u8>> {
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = dec.read_info().ok()?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).ok()?;
    (info.color_type == png::ColorType::Grayscale && info.bit_depth == png::BitDepth::Eight).then(|| {
        buf.truncate(info.buffer_size());
        buf
    })
}

fn v(x: f64, y: f64, z: f64) -> pb::Vector3 {
    pb::Vector3 { x, y, z }
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let t0 = Instant::now();
    let channel = Channel::from_shared(args.gateway.clone())?.connect().await?;
    let mut steps = Vec::new();
    let tok = args.token.as_str();

    // 1. Health of every service through the gateway (wait until all serve).
    let mut health = HealthClient::new(channel.clone());
    let services =
        ["sim.v1.MapStoreService", "sim.v1.LocalizationService", "sim.v1.SegmentationService", "sim.v1.SessionService"];
    let mut statuses = serde_json::Map::new();
    for s in services {
        let mut status = 0;
        for _ in 0..50 {
            if let Ok(r) = health.check(tonic_health::pb::HealthCheckRequest { service: s.into() }).await {
                status = r.into_inner().status;
                if status == 1 {
                    break;
                }
            }
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
        println!("  health {s:<30} {}", if status == 1 { "SERVING" } else { "NOT SERVING" });
        statuses.insert(s.into(), json!(status == 1));
    }
    steps.push(json!({"step": "health", "services": statuses}));

    let mut admin = AdminServiceClient::new(channel.clone());
    let me = admin.who_am_i(authed(tok, pb::WhoAmIRequest {})?).await?.into_inner();
    println!("  caller: {} (role {})", me.subject, me.role);

    // 2. Site, structure, map, inspection, annotation; read back.
    let ms_channel = channel.clone();
    let mut ms = MapStoreServiceClient::new(channel);
    let run = uuid::Uuid::new_v4().simple().to_string();
    let site_id = format!("demo-{}", &run[..8]);
    let create_site = pb::CreateSiteRequest {
        site: Some(pb::Site {
            display_name: "Demo bridge".into(),
            description: "Created by scripts/demo".into(),
            location: Some(pb::LatLng { latitude: 43.4723, longitude: -80.5449 }),
            ..Default::default()
        }),
        site_id: site_id.clone(),
        request_id: format!("{run}-site"),
    };
    let site = ms.create_site(authed(tok, create_site.clone())?).await?.into_inner();
    let retry = ms.create_site(authed(tok, create_site)?).await?.into_inner();
    println!(
        "  site {} created; retried create returned the same site: {}",
        site.name,
        retry.name == site.name && retry.create_time == site.create_time
    );
    let structure = ms
        .create_structure(authed(
            tok,
            pb::CreateStructureRequest {
                parent: site.name.clone(),
                structure: Some(pb::Structure {
                    display_name: "Pier 2 bridge".into(),
                    structure_type: "bridge".into(),
                    ..Default::default()
                }),
                structure_id: "bridge".into(),
                request_id: format!("{run}-structure"),
            },
        )?)
        .await?
        .into_inner();
    let map = ms
        .create_map(authed(
            tok,
            pb::CreateMapRequest {
                parent: site.name.clone(),
                map: Some(pb::Map {
                    display_name: "Robot SLAM map".into(),
                    kind: pb::MapKind::Mesh as i32,
                    frame: "m_r".into(),
                    ..Default::default()
                }),
                map_id: "slam".into(),
                request_id: format!("{run}-map"),
            },
        )?)
        .await?
        .into_inner();
    let inspection = ms
        .create_inspection(authed(
            tok,
            pb::CreateInspectionRequest {
                parent: site.name.clone(),
                inspection: Some(pb::Inspection {
                    structure: structure.name.clone(),
                    map: map.name.clone(),
                    display_name: "Annual inspection".into(),
                    state: pb::InspectionState::InProgress as i32,
                    ..Default::default()
                }),
                inspection_id: "2026-annual".into(),
                request_id: format!("{run}-inspection"),
            },
        )?)
        .await?
        .into_inner();
    let ring = pb::Ring3 { points: vec![v(1.0, 0.0, 1.0), v(1.4, 0.0, 1.0), v(1.4, 0.0, 1.3), v(1.0, 0.0, 1.3)] };
    let annotation = ms
        .create_annotation(authed(
            tok,
            pb::CreateAnnotationRequest {
                parent: inspection.name.clone(),
                annotation: Some(pb::Annotation {
                    defect_type: pb::DefectType::Spalling as i32,
                    geometry: Some(pb::annotation::Geometry::Boundary(pb::Polygon3 {
                        frame: "m_r".into(),
                        exterior: Some(ring),
                        holes: vec![],
                    })),
                    area_m2: 0.12,
                    condition_state: 2,
                    notes: "spalling on pier face".into(),
                    ..Default::default()
                }),
                annotation_id: String::new(),
                request_id: format!("{run}-annotation"),
            },
        )?)
        .await?
        .into_inner();
    let back =
        ms.get_annotation(authed(tok, pb::GetAnnotationRequest { name: annotation.name.clone() })?).await?.into_inner();
    let near = ms
        .list_annotations(authed(
            tok,
            pb::ListAnnotationsRequest {
                parent: format!("{}/inspections/-", site.name),
                within_radius: Some(pb::RadiusFilter { center: Some(v(1.2, 0.0, 1.1)), radius_m: 1.0 }),
                ..Default::default()
            },
        )?)
        .await?
        .into_inner();
    println!(
        "  annotation {} stored (author {}, version {}), read back equal: {}",
        annotation.name,
        back.author,
        back.version,
        back == annotation
    );
    println!(
        "  asset-manager query: {} annotation(s) within 1 m of (1.2, 0, 1.1) across all inspections",
        near.annotations.len()
    );
    steps.push(json!({
        "step": "map_store",
        "site": site.name, "structure": structure.name, "map": map.name,
        "inspection": inspection.name, "annotation": annotation.name,
        "idempotent_retry_same": retry.name == site.name && retry.create_time == site.create_time,
        "read_back_equal": back == annotation,
        "radius_query_hits": near.annotations.len(),
    }));

    // 3a. Interactive segmentation of a GrabCut image, click by click.
    let seg_step = segment::run(ms_channel.clone(), tok).await?;
    let segment_ok = seg_step["ok"] == json!(true);
    steps.push(seg_step);

    // 3. Segment and measure a rendered spalling region of known area.
    let m = measure::run(ms_channel.clone(), tok, &inspection.name).await?;
    let measure_ok = m["area_error_pct"].as_f64().is_some_and(|e| e.abs() < 5.0);
    steps.push(m);

    // 4. Spatial anchors and localization: SSL on TUM frames, MSL on a rendered panorama.
    let loc_step = localize::run(ms_channel.clone(), tok, &site.name).await?;
    let localize_ok = loc_step["ok"] == json!(true);
    steps.push(loc_step);

    // 5. Live session: two MR users, one VR user and a robot in one shared frame.
    let ses_step = session::run(ms_channel.clone(), tok, &site.name, &map.name, &inspection.name).await?;
    let session_ok = ses_step["ok"] == json!(true);
    steps.push(ses_step);

    let report = json!({ "ok": back == annotation && !near.annotations.is_empty() && measure_ok && localize_ok && segment_ok && session_ok, "elapsed_s": t0.elapsed().as_secs_f64(), "steps": steps });
    if let Some(dir) = std::path::Path::new(&args.report).parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&args.report, serde_json::to_string_pretty(&report)?)?;
    println!("  report written to {}", args.report);
    if report["ok"] != json!(true) {
        anyhow::bail!("demo checks failed");
    }
    Ok(())
}
