//! `sim-bench asset`: the asset manager's heavy reads through the gateway of
//! the whole stack (`sim::Stack`, fresh PostgreSQL database):
//!
//! - export of one inspection of `--annotations` defects (default 100 000)
//!   as GeoJSON, defect CSV and BCF 3.0: wall time, bytes, and this
//!   process's peak resident memory (server and client share it) before and
//!   after each export;
//! - GetInspectionChanges between two inspections of `--compare` defects
//!   each (default 10 000; the later one moved by a few cm, 1/5 grown, 1/10
//!   gone, 1/10 new): wall time over `--repeat` runs.
//!
//! Annotations are seeded with one INSERT ... SELECT (synthetic squares on a
//! grid, all defect types, condition states 1-4).

use std::time::Instant;

use anyhow::Context as _;
use clap::Parser as _;
use futures::StreamExt;
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::transport::Channel;

use tonic::Request;
use tonic::metadata::MetadataValue;

/// Creates an empty database `sim_bench_<random>`; returns its URL and name.
async fn fresh_database(admin: &str) -> anyhow::Result<(String, String)> {
    let name = format!("sim_bench_{}", uuid::Uuid::new_v4().simple());
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(admin)
        .await
        .with_context(|| format!("cannot connect to {admin}"))?;
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await?;
    let (base, _) =
        admin.rsplit_once('/').ok_or_else(|| anyhow::anyhow!("admin URL {admin:?} has no database part"))?;
    Ok((format!("{base}/{name}"), name))
}

/// Best effort: drops the benchmark database.
async fn drop_database(admin: &str, name: &str) {
    let sql = format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)");
    if let Ok(mut conn) = <sqlx::PgConnection as sqlx::Connection>::connect(admin).await {
        let _ = sqlx::query(sqlx::AssertSqlSafe(sql)).execute(&mut conn).await;
    }
}

fn authed<T>(token: &str, msg: T) -> anyhow::Result<Request<T>> {
    let mut r = Request::new(msg);
    r.metadata_mut().insert("authorization", MetadataValue::try_from(format!("Bearer {token}"))?);
    Ok(r)
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Defects of the exported inspection.
    #[arg(long, default_value_t = 100_000)]
    annotations: i64,
    /// Defects of each compared inspection.
    #[arg(long, default_value_t = 10_000)]
    compare: i64,
    /// Runs of each measurement (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Admin URL used to create the benchmark database.
    #[arg(long, env = sim_kit::env::TEST_ADMIN_URL, default_value = "postgres://sim:sim@127.0.0.1:5432/postgres")]
    admin_url: String,
}

/// Peak resident set size of this process (VmHWM), MiB.
fn peak_rss_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = s.lines().find_map(|l| l.strip_prefix("VmHWM:")).unwrap_or("0 kB");
    kb.trim().trim_end_matches("kB").trim().parse::<f64>().unwrap_or(0.0) / 1024.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `n` synthetic defects in inspection `id`: squares of 10 cm on a 20 cm
/// grid, shifted by `(dx, dz)`, area scaled by `grow` on every fifth, ids
/// `d{offset + g}`.
async fn seed(pool: &sqlx::PgPool, id: &str, n: i64, offset: i64, dx: f64, grow: f64) -> anyhow::Result<()> {
    sqlx::query(
        "INSERT INTO annotations (site_id, inspection_id, id, defect_type, geometry_kind, geometry_frame, geometry, \
         area_m2, length_m, condition_state, notes) \
         SELECT 'bench', $1, 'd' || lpad((g + $3)::text, 7, '0'), 1 + g % 8, 'boundary', 'm_r', \
         ST_Force3DZ(ST_MakeEnvelope((g % 500) * 0.2 + $4, (g / 500) * 0.2, (g % 500) * 0.2 + 0.1 + $4, \
         (g / 500) * 0.2 + 0.1, 0)), \
         CASE WHEN g % 5 = 0 THEN 0.01 * $5 ELSE 0.01 END, CASE WHEN g % 8 = 0 THEN 0.3 ELSE 0 END, \
         1 + g % 4, 'synthetic defect ' || g FROM generate_series(1, $2) g",
    )
    .bind(id)
    .bind(n)
    .bind(offset)
    .bind(dx)
    .bind(grow)
    .execute(pool)
    .await?;
    Ok(())
}

async fn inspection(ms: &mut MapStoreServiceClient<Channel>, boot: &str, id: &str, start: i64) -> anyhow::Result<()> {
    let i = pb::Inspection {
        structure: "sites/bench/structures/bridge".into(),
        map: "sites/bench/maps/m".into(),
        start_time: Some(prost_types::Timestamp { seconds: start, nanos: 0 }),
        ..Default::default()
    };
    let req = pb::CreateInspectionRequest {
        parent: "sites/bench".into(),
        inspection: Some(i),
        inspection_id: id.into(),
        request_id: String::new(),
    };
    ms.create_inspection(authed(boot, req)?).await?;
    Ok(())
}

pub async fn run(args: Args) -> anyhow::Result<()> {
    let (db_url, db_name) = fresh_database(&args.admin_url).await?;
    let objects = std::env::temp_dir().join(format!("sim-bench-objects-{}", uuid::Uuid::new_v4().simple()));
    let boot = format!("bench-{}", uuid::Uuid::new_v4().simple());
    let objects_dir = objects.display().to_string();
    let argv = [
        "sim",
        "--listen",
        "127.0.0.1:0",
        "--database-url",
        &db_url,
        "--database-max-connections",
        "8",
        "--object-store",
        &objects_dir,
        "--bootstrap-token",
        &boot,
        "--log",
        "error",
        "--request-timeout-secs",
        "3600",
        "--nats-url=",
    ];
    let stack = sim::Stack::start(&sim::Config::parse_from(argv)).await.context("starting the stack")?;
    let ch = Channel::from_shared(format!("http://{}", stack.gateway_addr))?.connect().await?;
    let mut ms = MapStoreServiceClient::new(ch).max_decoding_message_size(256 * 1024 * 1024);
    let site = pb::Site { display_name: "bench".into(), ..Default::default() };
    ms.create_site(authed(
        &boot,
        pb::CreateSiteRequest { site: Some(site), site_id: "bench".into(), request_id: String::new() },
    )?)
    .await?;
    let s = pb::Structure { structure_type: "bridge".into(), ..Default::default() };
    ms.create_structure(authed(
        &boot,
        pb::CreateStructureRequest {
            parent: "sites/bench".into(),
            structure: Some(s),
            structure_id: "bridge".into(),
            request_id: String::new(),
        },
    )?)
    .await?;
    let m = pb::Map { frame: "m_r".into(), kind: pb::MapKind::PointCloud as i32, ..Default::default() };
    ms.create_map(authed(
        &boot,
        pb::CreateMapRequest {
            parent: "sites/bench".into(),
            map: Some(m),
            map_id: "m".into(),
            request_id: String::new(),
        },
    )?)
    .await?;
    inspection(&mut ms, &boot, "big", 1_700_000_000).await?;
    inspection(&mut ms, &boot, "y1", 1_735_689_600).await?;
    inspection(&mut ms, &boot, "y2", 1_767_225_600).await?;
    let pool = sqlx::PgPool::connect(&db_url).await?;
    let t = Instant::now();
    seed(&pool, "big", args.annotations, 0, 0.0, 1.0).await?;
    // y1: n defects; y2: the same minus every tenth, moved 3 cm, every fifth
    // grown 1.5x, plus n/10 new ones beyond the grid.
    seed(&pool, "y1", args.compare, 0, 0.0, 1.0).await?;
    seed(&pool, "y2", args.compare, 0, 0.03, 1.5).await?;
    sqlx::query(
        "DELETE FROM annotations WHERE site_id = 'bench' AND inspection_id = 'y2' AND (substr(id, 2)::int % 10) = 3",
    )
    .execute(&pool)
    .await?;
    seed(&pool, "y2", args.compare / 10, 5_000_000, 1000.0, 1.0).await?;
    sqlx::query("ANALYZE annotations").execute(&pool).await?;
    eprintln!("seeded in {:.1} s", t.elapsed().as_secs_f64());

    // Baseline: what an asset manager had before, every page of
    // ListAnnotations (1000 per page) of the same inspection.
    let mut secs = Vec::new();
    let mut listed = 0usize;
    for _ in 0..args.repeat {
        let t = Instant::now();
        let mut req = pb::ListAnnotationsRequest {
            parent: "sites/bench/inspections/big".into(),
            page_size: 1000,
            ..Default::default()
        };
        listed = 0;
        loop {
            let r = ms.list_annotations(authed(&boot, req.clone())?).await?.into_inner();
            listed += r.annotations.len();
            if r.next_page_token.is_empty() {
                break;
            }
            req.page_token = r.next_page_token;
        }
        secs.push(t.elapsed().as_secs_f64());
    }
    let list_s = median(secs);
    eprintln!("baseline ListAnnotations: {listed} in {list_s:.2} s");
    let mut exports = serde_json::Map::new();
    for (label, format) in
        [("geojson", pb::ExportFormat::Geojson), ("csv", pb::ExportFormat::CsvDefects), ("bcf", pb::ExportFormat::Bcf)]
    {
        let mut secs = Vec::new();
        let mut bytes = 0usize;
        let before = peak_rss_mib();
        for _ in 0..args.repeat {
            let t = Instant::now();
            let req = pb::DownloadInspectionExportRequest {
                inspection: "sites/bench/inspections/big".into(),
                format: format as i32,
            };
            let mut s = ms.download_inspection_export(authed(&boot, req)?).await?.into_inner();
            bytes = 0;
            while let Some(m) = s.next().await {
                bytes += m?.chunk.len();
            }
            secs.push(t.elapsed().as_secs_f64());
        }
        let after = peak_rss_mib();
        let s = median(secs);
        eprintln!("export {label}: {bytes} bytes in {s:.2} s; peak RSS {before:.0} -> {after:.0} MiB");
        exports.insert(
            label.into(),
            serde_json::json!({"seconds": s, "bytes": bytes, "annotations_per_s": args.annotations as f64 / s,
                "vs_list_annotations": s / list_s,
                "peak_rss_before_mib": before, "peak_rss_after_mib": after}),
        );
    }

    let mut secs = Vec::new();
    let mut counts = serde_json::Value::Null;
    for _ in 0..args.repeat {
        let t = Instant::now();
        let req = pb::GetInspectionChangesRequest {
            inspection: "sites/bench/inspections/y2".into(),
            baseline: "sites/bench/inspections/y1".into(),
            thresholds: None,
        };
        let c = ms.get_inspection_changes(authed(&boot, req)?).await?.into_inner();
        secs.push(t.elapsed().as_secs_f64());
        counts = serde_json::json!({"new": c.new_count, "grown": c.grown_count, "shrunk": c.shrunk_count,
            "unchanged": c.unchanged_count, "no_longer_seen": c.no_longer_seen_count});
    }
    let compare_s = median(secs);
    eprintln!("compare {} vs {}: {compare_s:.2} s {counts}", args.compare, args.compare);
    stack.stop().await;
    pool.close().await;
    drop_database(&args.admin_url, &db_name).await;
    let _ = std::fs::remove_dir_all(&objects);
    let out = serde_json::json!({
        "bench": "asset", "annotations": args.annotations, "exports": exports,
        "list_annotations_seconds": list_s,
        "compare": {"defects_each": args.compare, "seconds": compare_s, "counts": counts},
        "peak_rss_mib": peak_rss_mib(),
    });
    println!("{out}");
    Ok(())
}
