//! DownloadInspectionExport on the seeded bridge (`seed`): GeoJSON in the map
//! frame and in WGS 84 once the map is georeferenced, the defect and
//! condition CSVs, a BCF 3.0 zip whose XML files pass the BCF schemas
//! (`fixtures/bcf`, checked by `xmllint --schema`), the HTML report, bad input.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
mod common;
mod seed;

use std::path::{Path, PathBuf};

use common::*;
use futures::StreamExt;
use prost_types::FieldMask;
use seed::*;
use sim_proto::v1 as pb;
use tonic::Code;

async fn export(
    c: &mut Client,
    inspection: &str,
    f: pb::ExportFormat,
) -> Result<(String, String, Vec<u8>), tonic::Status> {
    let mut s = c
        .download_inspection_export(pb::DownloadInspectionExportRequest {
            inspection: inspection.into(),
            format: f as i32,
        })
        .await?
        .into_inner();
    let (mut media, mut file, mut bytes) = (String::new(), String::new(), Vec::new());
    let mut first = true;
    while let Some(m) = s.next().await {
        let m = m?;
        if first {
            (media, file) = (m.media_type.clone(), m.file_name.clone());
            first = false;
        } else {
            assert!(m.media_type.is_empty() && m.file_name.is_empty(), "only the first message names the file");
        }
        bytes.extend_from_slice(&m.chunk);
    }
    Ok((media, file, bytes))
}

fn feature<'a>(fc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    fc["features"].as_array().unwrap().iter().find(|f| f["id"].as_str().unwrap().ends_with(id)).unwrap()
}

#[tokio::test]
async fn geojson_in_the_map_frame_then_wgs84() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let (media, file, bytes) = export(&mut c, Y1, pb::ExportFormat::Geojson).await.expect("geojson");
    assert_eq!((media.as_str(), file.as_str()), ("application/geo+json", "b-y1.geojson"));
    let fc: serde_json::Value = serde_json::from_slice(&bytes).expect("valid JSON");
    assert_eq!((fc["type"].as_str(), fc["frame"].as_str()), (Some("FeatureCollection"), Some("m_r")));
    assert_eq!(fc["features"].as_array().unwrap().len(), 5);
    let a2 = feature(&fc, "/a2");
    assert_eq!(a2["properties"]["defect_type"], "spalling");
    assert_eq!(a2["properties"]["element"], PIER);
    assert_eq!(a2["properties"]["area_m2"], 0.16);
    assert_eq!(a2["geometry"]["type"], "Polygon");
    let ring = a2["geometry"]["coordinates"][0].as_array().unwrap();
    assert_eq!(ring.len(), 5, "closed ring");
    assert_eq!(ring[0], ring[4]);
    assert_eq!(ring[0], serde_json::json!([1.8, -0.2, 0.0]));
    assert_eq!(feature(&fc, "/a4")["geometry"], serde_json::json!({"type": "Point", "coordinates": [8.0, 0.0, 0.0]}));

    // Georeference the map: m_r is ENU rotated 90° (map x = north) at
    // 43.4723 N, 80.5449 W, 330 m.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    c.update_map(pb::UpdateMapRequest {
        map: Some(pb::Map {
            name: "sites/b/maps/m".into(),
            georeference: Some(pb::Georeference {
                origin: Some(pb::LatLng { latitude: 43.4723, longitude: -80.5449 }),
                ellipsoidal_height_m: 330.0,
                map_to_enu: Some(pb::RigidTransform {
                    from_frame: "m_r".into(),
                    to_frame: "enu".into(),
                    rotation: Some(pb::Quaternion { w: s, x: 0.0, y: 0.0, z: s }),
                    translation: Some(v3(0.0, 0.0, 0.0)),
                }),
            }),
            ..Default::default()
        }),
        update_mask: Some(FieldMask { paths: vec!["georeference".into()] }),
    })
    .await
    .expect("georeference");
    let m = c.get_map(pb::GetMapRequest { name: "sites/b/maps/m".into() }).await.expect("map").into_inner();
    assert_eq!(m.georeference.as_ref().and_then(|g| g.origin.as_ref()).map(|o| o.latitude), Some(43.4723));
    let (_, _, bytes) = export(&mut c, Y1, pb::ExportFormat::Geojson).await.expect("geojson");
    let fc: serde_json::Value = serde_json::from_slice(&bytes).expect("valid JSON");
    assert!(fc.get("frame").is_none(), "WGS 84 needs no frame member");
    let p = feature(&fc, "/a4")["geometry"]["coordinates"].as_array().unwrap().clone();
    let (lon, lat, hgt) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap());
    // 8 m north of the origin: ~7.2e-5 degrees of latitude, same longitude.
    assert!((lon + 80.5449).abs() < 1e-8, "{lon}");
    let north_m = (lat - 43.4723) * (111_132.954 - 559.822 * (2.0 * 43.4723f64.to_radians()).cos());
    assert!((north_m - 8.0).abs() < 0.01, "{north_m}");
    assert!((hgt - 330.0).abs() < 0.01, "{hgt}");

    // A georeference into another frame is refused, naming the field.
    let bad = c
        .update_map(pb::UpdateMapRequest {
            map: Some(pb::Map {
                name: "sites/b/maps/m".into(),
                georeference: Some(pb::Georeference {
                    origin: Some(pb::LatLng { latitude: 43.0, longitude: -80.0 }),
                    ellipsoidal_height_m: 0.0,
                    map_to_enu: Some(pose("m_other", "enu", [0.0, 0.0, 0.0])),
                }),
                ..Default::default()
            }),
            update_mask: Some(FieldMask { paths: vec!["georeference".into()] }),
        })
        .await;
    let s = bad.expect_err("wrong frame");
    assert_eq!(s.code(), Code::InvalidArgument);
    assert!(s.message().contains("map.georeference.map_to_enu.from_frame"), "{}", s.message());
    h.stop().await;
}

fn rows(csv: &str) -> Vec<Vec<String>> {
    csv.split("\r\n").filter(|l| !l.is_empty()).map(|l| l.split(',').map(str::to_string).collect()).collect()
}

#[tokio::test]
async fn csv_defects_and_condition_table() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let (media, _, bytes) = export(&mut c, Y2, pb::ExportFormat::CsvDefects).await.expect("csv");
    assert_eq!(media, "text/csv; charset=utf-8");
    let text = String::from_utf8(bytes).expect("utf-8");
    let r = rows(&text);
    assert_eq!(r[0][..6], ["annotation", "inspection", "structure", "element", "defect_type", "condition_state"]);
    assert_eq!(r.len(), 8, "header + 7 defects");
    let b4 = r.iter().find(|r| r[0].ends_with("/b4")).expect("b4");
    assert_eq!((b4[3].as_str(), b4[4].as_str(), b4[5].as_str(), b4[6].as_str()), (PIER, "spalling", "3", "0.1"));
    assert_eq!((b4[9].as_str(), b4[10].as_str(), b4[11].as_str()), ("boundary", "5", "0"));

    let (_, _, bytes) = export(&mut c, Y2, pb::ExportFormat::CsvCondition).await.expect("condition");
    let r = rows(&String::from_utf8(bytes).expect("utf-8"));
    assert_eq!(r[0][..8], ["element", "defect_type", "unit", "count", "cs1", "cs2", "cs3", "cs4"]);
    let spalling_pier = r.iter().find(|r| r[0] == PIER && r[1] == "spalling").expect("pier spalling");
    assert_eq!(spalling_pier[2..8], ["m2", "2", "0", "0.1", "0.1", "0"]);
    let crack_deck = r.iter().find(|r| r[0] == DECK && r[1] == "crack").expect("deck crack");
    assert_eq!(crack_deck[2..8], ["m", "1", "0.4", "0", "0", "0"]);
    assert_eq!(r.len(), 1 + 5, "header + (pier crack, pier spalling, deck spalling, deck crack, deck delamination)");
    h.stop().await;
}

/// The entries of a zip whose entries are stored (what the export writes):
/// read through the local headers, CRC checked.
fn unzip_stored(z: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut i = 0;
    let u16_at = |i: usize| u16::from_le_bytes([z[i], z[i + 1]]) as usize;
    let u32_at = |i: usize| u32::from_le_bytes([z[i], z[i + 1], z[i + 2], z[i + 3]]);
    while u32_at(i) == 0x0403_4b50 {
        assert_eq!(u16_at(i + 8), 0, "stored");
        let crc = u32_at(i + 14);
        let size = u32_at(i + 18) as usize;
        let (n, extra) = (u16_at(i + 26), u16_at(i + 28));
        let name = String::from_utf8(z[i + 30..i + 30 + n].to_vec()).unwrap();
        let start = i + 30 + n + extra;
        let data = z[start..start + size].to_vec();
        assert_eq!(crc32fast::hash(&data), crc, "{name}");
        out.push((name, data));
        i = start + size;
    }
    assert_eq!(u32_at(i), 0x0201_4b50, "central directory follows the entries");
    out
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/bcf")
}

/// `xmllint --schema` on `file`; `None` if xmllint is not installed (an
/// error under CI, where nothing skips).
fn xmllint(schema: &str, file: &Path) -> Option<Result<(), String>> {
    let out = match std::process::Command::new("xmllint")
        .arg("--noout")
        .arg("--schema")
        .arg(fixtures().join(schema))
        .arg(file)
        .output()
    {
        Ok(o) => o,
        Err(_) if std::env::var("CI").as_deref() != Ok("true") => return None,
        Err(e) => panic!("xmllint (Debian libxml2-utils) is required under CI: {e}"),
    };
    Some(if out.status.success() { Ok(()) } else { Err(String::from_utf8_lossy(&out.stderr).into_owned()) })
}

#[tokio::test]
async fn bcf_zip_passes_the_bcf_schemas() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let (media, file, bytes) = export(&mut c, Y2, pb::ExportFormat::Bcf).await.expect("bcf");
    assert_eq!((media.as_str(), file.as_str()), ("application/octet-stream", "b-y2.bcf"));
    let entries = unzip_stored(&bytes);
    let names: Vec<&str> = entries.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names[..3], ["bcf.version", "extensions.xml", "project.bcfp"]);
    assert_eq!(names.iter().filter(|n| n.ends_with("/markup.bcf")).count(), 7, "one topic per annotation");
    assert_eq!(names.iter().filter(|n| n.ends_with("/viewpoint.bcfv")).count(), 7);
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("export.bcf"), &bytes).expect("write");
    // A real unzip reads it too.
    if let Ok(out) = std::process::Command::new("unzip").arg("-tq").arg(dir.path().join("export.bcf")).output() {
        assert!(out.status.success(), "unzip -t: {}", String::from_utf8_lossy(&out.stdout));
    }
    let mut checked = 0;
    for (i, (name, data)) in entries.iter().enumerate() {
        let schema = match name.rsplit('/').next().unwrap() {
            "bcf.version" => "version.xsd",
            "extensions.xml" => "extensions.xsd",
            "project.bcfp" => "project.xsd",
            "markup.bcf" => "markup.xsd",
            "viewpoint.bcfv" => "visinfo.xsd",
            other => panic!("unexpected entry {other}"),
        };
        let path = dir.path().join(format!("{i}-{}", name.replace('/', "_")));
        std::fs::write(&path, data).expect("write");
        match xmllint(schema, &path) {
            None => {
                println!("skipped: xmllint not installed (Debian libxml2-utils)");
                break;
            }
            Some(r) => r.unwrap_or_else(|e| panic!("{name} fails {schema}: {e}")),
        }
        checked += 1;
    }
    println!("{checked} BCF files validated");
    // The viewpoint of b4 (a square in z = 0) looks straight down at its centre.
    let b4 = entries
        .iter()
        .find(|(n, d)| n.ends_with("markup.bcf") && String::from_utf8_lossy(d).contains("b4, seeded"))
        .map(|(n, _)| n.split('/').next().unwrap().to_string())
        .expect("b4 topic");
    let vp = entries.iter().find(|(n, _)| *n == format!("{b4}/viewpoint.bcfv")).expect("viewpoint");
    let vp = String::from_utf8_lossy(&vp.1);
    assert!(vp.contains("<CameraViewPoint><X>5</X><Y>0</Y><Z>1</Z></CameraViewPoint>"), "{vp}");
    assert!(vp.contains("<CameraDirection><X>-0</X><Y>-0</Y><Z>-1</Z></CameraDirection>"), "{vp}");
    // A broken markup fails the schema (the check can fail).
    let broken = dir.path().join("broken.bcf");
    std::fs::write(&broken, "<Markup><Topic Guid=\"x\"><Title>t</Title></Topic></Markup>").expect("write");
    if let Some(r) = xmllint("markup.xsd", &broken) {
        assert!(r.is_err(), "a topic without type, status, dates or a valid GUID must fail");
    }
    h.stop().await;
}

#[tokio::test]
async fn html_report_and_bad_input() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let (media, _, bytes) = export(&mut c, Y2, pb::ExportFormat::Html).await.expect("html");
    assert_eq!(media, "text/html; charset=utf-8");
    let html = String::from_utf8(bytes).expect("utf-8");
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.contains("Inspection report: sites/b/structures/bridge"), "{html}");
    assert!(html.contains(
        "Compared with <b>sites/b/inspections/y1</b>: 3 new, 2 grown, 1 shrunk, 1 unchanged, 1 no longer seen."
    ));
    assert_eq!(html.matches("<polygon ").count(), 7, "every defect of y2 in the plan view");
    assert_eq!(html.matches("<tr><td>b").count(), 7, "every defect in the table");
    let (_, _, first) = export(&mut c, Y1, pb::ExportFormat::Html).await.expect("html");
    assert!(String::from_utf8_lossy(&first).contains("first inspection of the structure"));

    let missing = export(&mut c, "sites/b/inspections/nope", pb::ExportFormat::CsvDefects).await;
    assert_eq!(missing.expect_err("unknown").code(), Code::NotFound);
    let unspecified = export(&mut c, Y1, pb::ExportFormat::Unspecified).await.expect_err("format");
    assert_eq!(unspecified.code(), Code::InvalidArgument);
    assert!(unspecified.message().starts_with("format"), "{}", unspecified.message());
    let mut s =
        c.download_inspection_export(pb::DownloadInspectionExportRequest { inspection: Y1.into(), format: 99 }).await;
    assert_eq!(s.as_mut().err().map(|s| s.code()), Some(Code::InvalidArgument));
    // An empty inspection exports an empty collection.
    let (_, _, bytes) = export(&mut c, "sites/b/inspections/y3", pb::ExportFormat::Geojson).await.expect("empty");
    let fc: serde_json::Value = serde_json::from_slice(&bytes).expect("valid JSON");
    assert_eq!(fc["features"].as_array().map(Vec::len), Some(0));
    h.stop().await;
}
