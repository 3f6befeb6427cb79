//! `sim-bench localization --dataset DIR [--features orb|sift|xfeat]`: the TUM
//! SSL protocol through the real stack (gateway -> localization -> map store
//! on PostgreSQL). Even frames are references; each consecutive pair of
//! reference frames forms one anchor (RGB-D from `depth/` when present, else
//! triangulated from the two posed images with ground-truth poses); every odd
//! frame is a query localized with the service's own retrieval. Last line: one
//! JSON object with the figures.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Parser;
use nalgebra::Isometry3;
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_client::LocalizationServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

/// Arguments of `sim-bench localization`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// TUM-style dataset: camera.txt, groundtruth.txt, rgb/<stamp>.png [, depth/<stamp>.png].
    #[arg(long, required_unless_present = "focal_error")]
    pub dataset: Option<PathBuf>,
    /// Instead of a dataset: rendered bridge queries sent with the focal
    /// length off by 0.5x .. 2x (`localization_focal`).
    #[arg(long)]
    pub focal_error: bool,
    /// Feature type: orb, sift or xfeat.
    #[arg(long, default_value = "orb")]
    pub features: String,
    /// Log filter for the in-process stack, e.g. `sim_localization=debug`
    /// (prints the per-stage times of every query); no logging when absent.
    #[arg(long)]
    pub log: Option<String>,
    /// Localize the query set this many times: accuracy from the first round
    /// (the service is deterministic), query times over all rounds (steadier
    /// medians on a shared machine; the first query of round 1 also trains
    /// the map's retrieval vocabulary).
    #[arg(long, default_value_t = 1)]
    pub rounds: usize,
}

const TOKEN: &str = "bench-bootstrap-token";

pub(crate) fn authed<T>(msg: T) -> Request<T> {
    let mut r = Request::new(msg);
    if let Ok(v) = MetadataValue::try_from(format!("Bearer {TOKEN}")) {
        r.metadata_mut().insert("authorization", v);
    }
    r
}

pub(crate) fn png(data: Vec<u8>) -> Option<pb::EncodedImage> {
    Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data })
}

pub(crate) fn rigid(from: &str, to: &str, iso: &Isometry3<f64>) -> Option<pb::RigidTransform> {
    Some(sim_kit::convert::rigid_to_pb(from, to, iso))
}

async fn fresh_database() -> anyhow::Result<String> {
    let admin = std::env::var(sim_kit::env::TEST_ADMIN_URL)
        .unwrap_or_else(|_| "postgres://sim:sim@127.0.0.1:5432/postgres".into());
    let name = format!("sim_bench_{}", uuid::Uuid::new_v4().simple());
    let mut conn =
        <sqlx::PgConnection as sqlx::Connection>::connect(&admin).await.with_context(|| format!("connect {admin}"))?;
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await?;
    let (base, _) = admin.rsplit_once('/').context("admin url")?;
    Ok(format!("{base}/{name}"))
}

/// CPU time of every thread of this process so far (`/proc/self/task/*/schedstat`,
/// nanoseconds), milliseconds: the whole in-process stack (gateway, localization,
/// map store, this client), not PostgreSQL. Robust to other load on the machine,
/// unlike wall clock.
fn process_cpu_ms() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return f64::NAN };
    tasks
        .filter_map(|t| t.ok())
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .sum::<f64>()
        * 1e-6
}

pub(crate) fn pct(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The whole stack in process on a fresh database, with site `bench` and map `bench/{map_id}`.
pub(crate) struct BenchStack {
    stack: sim::Stack,
    objects: PathBuf,
    pub loc: LocalizationServiceClient<Channel>,
    pub map: String,
}

impl BenchStack {
    pub async fn start(map_id: &str) -> anyhow::Result<Self> {
        let objects = std::env::temp_dir().join(format!("sim-bench-objects-{}", uuid::Uuid::new_v4().simple()));
        let db = fresh_database().await?;
        let argv =
            ["sim", "--listen", "127.0.0.1:0", "--database-url", &db, "--bootstrap-token", TOKEN, "--log", "warn"];
        let mut config =
            sim::Config::parse_from(argv.iter().copied().chain(["--object-store", &objects.display().to_string()]));
        config.server.max_message_bytes = config.server.max_message_bytes.max(64 << 20);
        let stack = sim::Stack::start(&config).await?;
        let ch = Channel::from_shared(format!("http://{}", stack.gateway_addr))?.connect().await?;
        let mut ms = MapStoreServiceClient::new(ch.clone());
        let loc =
            LocalizationServiceClient::new(ch).max_decoding_message_size(64 << 20).max_encoding_message_size(64 << 20);
        ms.create_site(authed(pb::CreateSiteRequest {
            site: Some(pb::Site { display_name: "bench".into(), ..Default::default() }),
            site_id: "bench".into(),
            request_id: String::new(),
        }))
        .await?;
        let map = pb::Map {
            display_name: map_id.into(),
            kind: pb::MapKind::PointCloud as i32,
            frame: "m_r".into(),
            ..Default::default()
        };
        let map = ms
            .create_map(authed(pb::CreateMapRequest {
                parent: "sites/bench".into(),
                map: Some(map),
                map_id: map_id.into(),
                request_id: String::new(),
            }))
            .await?
            .into_inner()
            .name;
        Ok(Self { stack, objects, loc, map })
    }

    pub async fn stop(self) {
        self.stack.stop().await;
        let _ = std::fs::remove_dir_all(&self.objects);
    }
}

pub async fn run(args: Args) -> anyhow::Result<()> {
    if args.focal_error {
        return crate::localization_focal::run().await;
    }
    let Some(dataset) = &args.dataset else { bail!("--dataset or --focal-error") };
    let ft = match args.features.as_str() {
        "orb" => pb::FeatureType::Orb,
        "sift" => pb::FeatureType::Sift,
        "xfeat" => pb::FeatureType::Xfeat,
        other => bail!("--features: orb, sift or xfeat, got {other:?}"),
    };
    let ds = sim_data::tum::load(dataset)?;
    let camera = sim_kit::convert::camera_to_pb(&ds.camera);
    if let Some(f) = &args.log {
        sim_kit::telemetry::init(sim_kit::telemetry::LogFormat::Human, f);
    }
    let b = BenchStack::start("tum").await?;
    let (mut loc, map) = (b.loc.clone(), b.map.clone());

    let rgb = |i: usize| std::fs::read(&ds.frames[i].rgb);
    let refs: Vec<usize> = (0..ds.frames.len()).step_by(2).collect();
    let t0 = Instant::now();
    let mut anchors = 0;
    for w in refs.windows(2) {
        let (i, j) = (w[0], w[1]);
        let source = if let Some(depth) = &ds.frames[i].depth {
            pb::create_anchor_request::Source::Rgbd(pb::RgbdView {
                image: png(rgb(i)?),
                depth: Some(pb::DepthImage {
                    encoding: pb::DepthEncoding::Png16 as i32,
                    data: std::fs::read(depth)?,
                    width: camera.width,
                    height: camera.height,
                    units_per_metre: 5000.0,
                }),
                camera: Some(camera),
                reference_pose: rigid("c_r", "m_r", &ds.frames[i].pose),
            })
        } else {
            let posed = |k: usize| -> anyhow::Result<pb::PosedImage> {
                Ok(pb::PosedImage {
                    image: png(rgb(k)?),
                    camera: Some(camera),
                    pose: rigid("c_r", "m_r", &ds.frames[k].pose),
                })
            };
            pb::create_anchor_request::Source::PosedImages(pb::PosedImages { images: vec![posed(i)?, posed(j)?] })
        };
        let req = pb::CreateAnchorRequest {
            parent: map.clone(),
            feature_type: ft as i32,
            source: Some(source),
            ..Default::default()
        };
        match loc.create_anchor(authed(req)).await {
            Ok(a) => {
                anchors += 1;
                println!("anchor from frames {i},{j}: {} keypoints", a.get_ref().keypoint_count);
            }
            Err(e) => println!("anchor from frames {i},{j}: {} {}", e.code(), e.message()),
        }
    }
    println!("{anchors} anchors in {:.1} s", t0.elapsed().as_secs_f64());
    // Mapping and the first query are apart in the field: give background
    // work after the last anchor (SIM_LOCALIZATION_WARM_MAPS) time to finish,
    // so `first_query_ms` measures what the first query itself builds.
    tokio::time::sleep(std::time::Duration::from_secs(2)).await;

    let (mut te, mut re, mut ms_q, mut cpu_q) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut queries, mut localized, mut good) = (0usize, 0usize, 0usize);
    for round in 0..args.rounds.max(1) {
        for q in (1..ds.frames.len()).step_by(2) {
            let req = pb::LocalizeRequest {
                map: map.clone(),
                image: png(rgb(q)?),
                camera: Some(camera),
                local_pose: rigid("c_q", "m_q", &Isometry3::identity()),
                feature_type: ft as i32,
                ..Default::default()
            };
            let (t, c) = (Instant::now(), process_cpu_ms());
            let resp = loc.localize(authed(req)).await?.into_inner();
            ms_q.push(t.elapsed().as_secs_f64() * 1e3);
            cpu_q.push(process_cpu_ms() - c);
            if round > 0 {
                continue;
            }
            queries += 1;
            let pose = resp.query_pose.as_ref().filter(|_| resp.verdict == pb::LocalizationVerdict::Localized as i32);
            let Some(pose) = pose else {
                println!("query {q}: not localized ({}) {}", resp.failure, resp.message);
                continue;
            };
            localized += 1;
            let est = sim_kit::convert::rigid("query_pose", Some(pose))?.iso;
            let gt = ds.frames[q].pose;
            let dt = (est.translation.vector - gt.translation.vector).norm() * 100.0;
            let dr = (est.rotation.inverse() * gt.rotation).angle().to_degrees();
            good += usize::from(dt < 5.0 && dr < 5.0);
            te.push(dt);
            re.push(dr);
            println!(
                "query {q}: {} matches {} inliers, rms {:.2} px, err {dt:.2} cm {dr:.3} deg, {:.0} ms ({:.0} ms cpu)",
                resp.match_count,
                resp.inlier_count,
                resp.reprojection_rms_px,
                ms_q.last().copied().unwrap_or(0.0),
                cpu_q.last().copied().unwrap_or(0.0)
            );
        }
    }
    b.stop().await;
    let out = serde_json::json!({
        "features": args.features,
        "anchors": anchors,
        "queries": queries,
        "rounds": args.rounds.max(1),
        "localized": localized,
        "median_cm": pct(&mut te, 0.5),
        "median_deg": pct(&mut re, 0.5),
        "recall_5cm_5deg": good as f64 / queries.max(1) as f64,
        "first_query_ms": ms_q.first().copied().unwrap_or(f64::NAN),
        "median_query_ms": pct(&mut ms_q.clone(), 0.5),
        "p95_query_ms": pct(&mut ms_q, 0.95),
        "median_query_cpu_ms": pct(&mut cpu_q.clone(), 0.5),
        "p95_query_cpu_ms": pct(&mut cpu_q, 0.95),
    });
    println!("{out}");
    Ok(())
}
