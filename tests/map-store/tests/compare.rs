//! GetInspectionChanges and GetElementHistory on seeded inspections whose
//! changes are known (`seed`): classification, thresholds, determinism, the
//! default baseline, bad input.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
mod common;
mod seed;

use std::collections::BTreeMap;

use common::*;
use seed::*;
use sim_kit::Role;
use sim_proto::v1 as pb;
use tonic::Code;

fn req(inspection: &str, baseline: &str, t: Option<pb::ChangeThresholds>) -> pb::GetInspectionChangesRequest {
    pb::GetInspectionChangesRequest { inspection: inspection.into(), baseline: baseline.into(), thresholds: t }
}

fn short(name: &str) -> &str {
    name.rsplit('/').next().unwrap_or_default()
}

/// current (or baseline, for singletons of the baseline) id -> (kind, baseline id).
fn by_id(c: &pb::InspectionChanges) -> BTreeMap<String, (pb::ChangeKind, String)> {
    c.changes
        .iter()
        .map(|d| {
            let id = if d.annotation.is_empty() { &d.baseline_annotation } else { &d.annotation };
            (short(id).to_string(), (d.kind(), short(&d.baseline_annotation).to_string()))
        })
        .collect()
}

#[tokio::test]
async fn changes_between_two_inspections() {
    use pb::ChangeKind::*;
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;

    let got = c.get_inspection_changes(req(Y2, Y1, None)).await.expect("changes").into_inner();
    let want: BTreeMap<String, (pb::ChangeKind, String)> = [
        ("b1", Grown, "a1"),
        ("b2", Shrunk, "a2"),
        ("b3", Unchanged, "a3"),
        ("b4", New, ""),
        ("b5", New, ""),
        ("b6", Grown, "a6"),
        ("b7", New, ""),
        ("a4", NoLongerSeen, "a4"),
    ]
    .into_iter()
    .map(|(id, k, b)| (id.to_string(), (k, b.to_string())))
    .collect();
    assert_eq!(by_id(&got), want);
    assert_eq!(
        (got.new_count, got.grown_count, got.shrunk_count, got.unchanged_count, got.no_longer_seen_count),
        (3, 2, 1, 1, 1)
    );
    assert_eq!((got.baseline.as_str(), got.structure.as_str()), (Y1, "sites/b/structures/bridge"));
    let t = got.thresholds.expect("thresholds");
    assert_eq!((t.max_distance_m, t.min_overlap, t.size_tolerance), (0.10, 0.0, 0.10));
    // Order: current annotations by name, then the baseline's singletons.
    let order: Vec<&str> = got
        .changes
        .iter()
        .map(|d| short(if d.annotation.is_empty() { &d.baseline_annotation } else { &d.annotation }))
        .collect();
    assert_eq!(order, ["b1", "b2", "b3", "b4", "b5", "b6", "b7", "a4"]);
    // Deltas and condition states of pairs.
    let b1 = &got.changes[0];
    assert!((b1.length_delta_m - 0.3).abs() < 1e-12, "{b1:?}");
    assert!((b1.distance_m).abs() < 1e-12 && b1.overlap > 0.5, "{b1:?}");
    assert_eq!(b1.element, PIER);
    let b2 = &got.changes[1];
    assert!((b2.area_delta_m2 + 0.06).abs() < 1e-12, "{b2:?}");
    let b3 = &got.changes[2];
    assert!((b3.distance_m - 0.03).abs() < 1e-9, "3D distance between z = 0 and z = 0.03: {b3:?}");
    let b6 = &got.changes[5];
    assert_eq!((b6.baseline.as_ref().unwrap().condition_state, b6.current.as_ref().unwrap().condition_state), (2, 3));
    assert_eq!(b6.condition_state_delta, 1);
    let a4 = &got.changes[7];
    assert_eq!((a4.annotation.as_str(), a4.current.as_ref().unwrap().area_m2), ("", 0.0));

    // Deterministic: the same answer again.
    let again = c.get_inspection_changes(req(Y2, Y1, None)).await.expect("changes").into_inner();
    assert_eq!(again, got);

    // Without a baseline: the previous inspection of the structure.
    let prev = c.get_inspection_changes(req(Y2, "", None)).await.expect("changes").into_inner();
    assert_eq!(prev.baseline, Y1);
    assert_eq!(by_id(&prev), want);

    // A looser size tolerance: b1 (+0.3 m of 0.8) and b2 (-0.06 of 0.16 m²)
    // are within 50 %; b6 still grew (its condition worsened).
    let loose = pb::ChangeThresholds { size_tolerance: 0.5, ..Default::default() };
    let got = c.get_inspection_changes(req(Y2, Y1, Some(loose))).await.expect("changes").into_inner();
    let m = by_id(&got);
    assert_eq!((m["b1"].0, m["b2"].0, m["b6"].0), (Unchanged, Unchanged, Grown));
    // A tighter distance: b3 (3 cm above a3) is no longer the same defect.
    let tight = pb::ChangeThresholds { max_distance_m: 0.02, ..Default::default() };
    let got = c.get_inspection_changes(req(Y2, Y1, Some(tight))).await.expect("changes").into_inner();
    let m = by_id(&got);
    assert_eq!((m["b3"].0, m["a3"].0, m["b1"].0), (New, NoLongerSeen, Grown));
    // A wider distance reaches b7 (0.3 m from a3), but b3 overlaps a3 better.
    let wide = pb::ChangeThresholds { max_distance_m: 0.5, ..Default::default() };
    let got = c.get_inspection_changes(req(Y2, Y1, Some(wide))).await.expect("changes").into_inner();
    let m = by_id(&got);
    assert_eq!((m["b3"].clone(), m["b7"].0), ((Unchanged, "a3".to_string()), New));
    // A required overlap: b3 and a3 are in planes 3 cm apart, their padded
    // boxes do not overlap.
    let overlap = pb::ChangeThresholds { min_overlap: 0.2, ..Default::default() };
    let got = c.get_inspection_changes(req(Y2, Y1, Some(overlap))).await.expect("changes").into_inner();
    let m = by_id(&got);
    assert_eq!((m["b3"].0, m["b1"].0), (New, Grown));

    // An empty later inspection: everything of y2 is no longer seen.
    let empty = c.get_inspection_changes(req("sites/b/inspections/y3", "", None)).await.expect("empty").into_inner();
    assert_eq!((empty.baseline.as_str(), empty.no_longer_seen_count, empty.changes.len()), (Y2, 7, 7));
    // An empty baseline: everything is new.
    let from_empty =
        c.get_inspection_changes(req(Y2, "sites/b/inspections/y3", None)).await.expect("from empty").into_inner();
    assert_eq!((from_empty.new_count, from_empty.changes.len()), (7, 7));
    h.stop().await;
}

#[tokio::test]
async fn bad_comparisons_say_why() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let status = |r: Result<tonic::Response<pb::InspectionChanges>, tonic::Status>| match r {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(s) => (s.code(), s.message().to_string()),
    };
    let (code, msg) = status(c.get_inspection_changes(req("sites/b/inspections/nope", Y1, None)).await);
    assert_eq!(code, Code::NotFound, "{msg}");
    assert!(msg.contains("nope"), "{msg}");
    let (code, msg) = status(c.get_inspection_changes(req(Y2, "sites/b/inspections/nope", None)).await);
    assert_eq!(code, Code::NotFound, "{msg}");
    let (code, msg) = status(c.get_inspection_changes(req(Y2, "sites/b/inspections/c1", None)).await);
    assert_eq!(code, Code::FailedPrecondition, "{msg}");
    assert!(msg.contains("culvert") && msg.contains("bridge"), "names both structures: {msg}");
    let (code, msg) = status(c.get_inspection_changes(req(Y1, "", None)).await);
    assert_eq!(code, Code::FailedPrecondition, "{msg}");
    assert!(msg.contains("no inspection before"), "{msg}");
    let (code, msg) = status(c.get_inspection_changes(req(Y2, Y2, None)).await);
    assert_eq!(code, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("baseline"), "{msg}");
    let (code, msg) = status(c.get_inspection_changes(req(Y2, "sites/other/inspections/y1", None)).await);
    assert_eq!(code, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("baseline"), "{msg}");
    let bad = pb::ChangeThresholds { max_distance_m: -1.0, ..Default::default() };
    let (code, msg) = status(c.get_inspection_changes(req(Y2, Y1, Some(bad))).await);
    assert_eq!(code, Code::InvalidArgument, "{msg}");
    assert!(msg.contains("thresholds.max_distance_m"), "{msg}");
    let bad = pb::ChangeThresholds { min_overlap: f64::NAN, ..Default::default() };
    let (code, msg) = status(c.get_inspection_changes(req(Y2, Y1, Some(bad))).await);
    assert_eq!(code, Code::InvalidArgument, "{msg}");
    assert!(msg.contains("thresholds.min_overlap"), "{msg}");
    let (code, msg) = status(c.get_inspection_changes(req("bogus", Y1, None)).await);
    assert_eq!(code, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("inspection"), "{msg}");
    // Another site's caller learns nothing.
    let mut other = h.client_as(Some(principal(Role::AssetManager, &["other"])));
    assert_eq!(code_of(other.get_inspection_changes(req(Y2, Y1, None)).await), Code::PermissionDenied);
    // An asset manager of the site may compare.
    let mut am = h.client_as(Some(principal(Role::AssetManager, &["b"])));
    assert_eq!(am.get_inspection_changes(req(Y2, Y1, None)).await.expect("asset manager").into_inner().new_count, 3);
    h.stop().await;
}

fn code_of<T: std::fmt::Debug>(r: Result<tonic::Response<T>, tonic::Status>) -> Code {
    code(r)
}

#[tokio::test]
async fn element_history_over_every_inspection() {
    let h = Harness::start().await;
    let mut c = h.admin();
    bridge(&mut c).await;
    let got = c
        .get_element_history(pb::GetElementHistoryRequest { element: PIER.into() })
        .await
        .expect("history")
        .into_inner();
    assert_eq!(got.element, PIER);
    let names: Vec<&str> = got.inspections.iter().map(|i| short(&i.inspection)).collect();
    assert_eq!(names, ["y1", "y2", "y3"], "oldest first, the empty one too");
    let (y1, y2, y3) = (&got.inspections[0], &got.inspections[1], &got.inspections[2]);
    assert_eq!((y1.defect_count, y1.worst_condition_state), (3, 2));
    assert!((y1.total_area_m2 - 0.21).abs() < 1e-12 && (y1.total_length_m - 0.5).abs() < 1e-12, "{y1:?}");
    assert_eq!((y2.defect_count, y2.worst_condition_state), (3, 3));
    assert!((y2.total_length_m - 0.8).abs() < 1e-12, "{y2:?}");
    assert_eq!((y3.defect_count, y3.worst_condition_state, y3.defects.len()), (0, 0, 0));
    let spalling = y2.defects.iter().find(|d| d.defect_type() == pb::DefectType::Spalling).expect("spalling");
    assert_eq!(spalling.count, 2);
    assert_eq!(spalling.quantity_by_condition_state, [0.0, 0.10, 0.1, 0.0], "b2 in CS2, b4 in CS3 (m²)");
    let crack = y2.defects.iter().find(|d| d.defect_type() == pb::DefectType::Crack).expect("crack");
    assert_eq!(crack.quantity_by_condition_state, [0.0, 0.8, 0.0, 0.0], "cracks in metres");
    assert_eq!(y1.start_time.map(|t| t.seconds), Some(1_735_689_600));

    let missing = c
        .get_element_history(pb::GetElementHistoryRequest { element: "sites/b/structures/bridge/elements/nope".into() })
        .await;
    assert_eq!(code(missing), Code::NotFound);
    let bad = c.get_element_history(pb::GetElementHistoryRequest { element: "sites/b".into() }).await;
    assert_eq!(code(bad), Code::InvalidArgument);
    h.stop().await;
}
