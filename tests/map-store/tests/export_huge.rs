//! A huge inspection exports with bounded memory: 60 000 annotations (about
//! 30 MB of GeoJSON) stream through the real server while this process's
//! peak resident memory (server and client share it) grows by far less than
//! the file. Its own test binary, so no other test's allocations count.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
mod common;

use common::*;
use futures::StreamExt;
use sim_proto::v1 as pb;

const N: i64 = 60_000;

/// Peak resident set size of this process (VmHWM), bytes.
fn peak_rss() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let kb = s.lines().find_map(|l| l.strip_prefix("VmHWM:")).expect("VmHWM");
    kb.trim().trim_end_matches("kB").trim().parse::<u64>().expect("kB") * 1024
}

#[tokio::test]
async fn huge_export_streams_with_bounded_memory() {
    let h = Harness::start().await;
    let mut c = h.admin();
    site(&mut c, "b").await;
    map(&mut c, "b", "m").await;
    c.create_structure(pb::CreateStructureRequest {
        parent: "sites/b".into(),
        structure: None,
        structure_id: "bridge".into(),
        request_id: String::new(),
    })
    .await
    .expect("structure");
    c.create_inspection(pb::CreateInspectionRequest {
        parent: "sites/b".into(),
        inspection: Some(pb::Inspection {
            structure: "sites/b/structures/bridge".into(),
            map: "sites/b/maps/m".into(),
            ..Default::default()
        }),
        inspection_id: "big".into(),
        request_id: String::new(),
    })
    .await
    .expect("inspection");
    // Seeded in the database directly (the API would take minutes in debug).
    let pool = &h.db.as_ref().expect("db").store.pool;
    sqlx::query(
        "INSERT INTO annotations (site_id, inspection_id, id, defect_type, geometry_kind, geometry_frame, geometry, \
         area_m2, condition_state, notes) \
         SELECT 'b', 'big', 'd' || lpad(g::text, 6, '0'), 1 + g % 8, 'boundary', 'm_r', \
         ST_Force3DZ(ST_MakeEnvelope((g % 300) * 0.2, (g / 300) * 0.2, (g % 300) * 0.2 + 0.1, (g / 300) * 0.2 + 0.1, 0)), \
         0.01, 1 + g % 4, 'seeded defect number ' || g FROM generate_series(1, $1) g",
    )
    .bind(N)
    .execute(pool)
    .await
    .expect("seed");

    let before = peak_rss();
    let mut s = c
        .download_inspection_export(pb::DownloadInspectionExportRequest {
            inspection: "sites/b/inspections/big".into(),
            format: pb::ExportFormat::Geojson as i32,
        })
        .await
        .expect("export")
        .into_inner();
    let (mut bytes, mut messages, mut features, mut largest) = (0usize, 0usize, 0usize, 0usize);
    let mut tail = Vec::new();
    while let Some(m) = s.next().await {
        let m = m.expect("chunk");
        bytes += m.chunk.len();
        largest = largest.max(m.chunk.len());
        messages += 1;
        // Count across chunk boundaries: the last 15 bytes carry over.
        let mut scan = std::mem::take(&mut tail);
        scan.extend_from_slice(&m.chunk);
        features += scan.windows(16).filter(|w| w == b"\"type\":\"Feature\"").count();
        tail = scan[scan.len().saturating_sub(15)..].to_vec();
    }
    let grown = peak_rss().saturating_sub(before);
    println!("exported {bytes} bytes in {messages} messages; peak RSS grew {grown} bytes");
    assert_eq!(features as i64, N, "every annotation exported");
    assert!(tail.ends_with(b"]}\n"), "the collection is closed");
    assert!(bytes > 25_000_000, "the file is large: {bytes}");
    assert!(largest <= 128 * 1024, "chunks are bounded: {largest}");
    assert!((grown as usize) < bytes / 3, "peak memory grew {grown} bytes for a {bytes}-byte export");
    h.stop().await;
}
