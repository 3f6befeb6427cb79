//! API messages as JSON for `--json` (field names as in the proto; enums as
//! their short lower-case names; timestamps RFC 3339).

use serde_json::{Value, json};
use sim_proto::v1 as pb;

pub fn time(t: Option<&prost_types::Timestamp>) -> Value {
    t.and_then(|t| chrono::DateTime::from_timestamp(t.seconds, u32::try_from(t.nanos).unwrap_or(0)))
        .map(|d| Value::String(d.to_rfc3339()))
        .unwrap_or(Value::Null)
}

/// `DEFECT_TYPE_EXPOSED_REBAR` -> `exposed-rebar`.
pub fn enum_name(full: &str, prefix: &str) -> String {
    full.strip_prefix(prefix).unwrap_or(full).to_ascii_lowercase().replace('_', "-")
}

pub fn defect(t: i32) -> String {
    pb::DefectType::try_from(t).map(|d| enum_name(d.as_str_name(), "DEFECT_TYPE_")).unwrap_or_else(|_| t.to_string())
}

pub fn change(k: i32) -> String {
    pb::ChangeKind::try_from(k).map(|d| enum_name(d.as_str_name(), "CHANGE_KIND_")).unwrap_or_else(|_| k.to_string())
}

pub fn role(r: i32) -> String {
    pb::Role::try_from(r).map(|d| enum_name(d.as_str_name(), "ROLE_")).unwrap_or_else(|_| r.to_string())
}

fn v3(v: Option<&pb::Vector3>) -> Value {
    v.map(|v| json!([v.x, v.y, v.z])).unwrap_or(Value::Null)
}

pub fn site(s: &pb::Site) -> Value {
    json!({"name": s.name, "display_name": s.display_name, "description": s.description,
        "location": s.location.as_ref().map(|l| json!({"latitude": l.latitude, "longitude": l.longitude})),
        "create_time": time(s.create_time.as_ref()), "version": s.version})
}

pub fn structure(s: &pb::Structure) -> Value {
    json!({"name": s.name, "display_name": s.display_name, "structure_type": s.structure_type,
        "create_time": time(s.create_time.as_ref()), "version": s.version})
}

pub fn element(e: &pb::Element) -> Value {
    json!({"name": e.name, "display_name": e.display_name, "element_type": e.element_type, "version": e.version})
}

pub fn map(m: &pb::Map) -> Value {
    json!({"name": m.name, "display_name": m.display_name, "frame": m.frame,
        "kind": pb::MapKind::try_from(m.kind).map(|k| enum_name(k.as_str_name(), "MAP_KIND_")).unwrap_or_default(),
        "assets": m.assets.iter().map(|a| json!({"name": a.name, "media_type": a.media_type,
            "size_bytes": a.size_bytes, "sha256": a.sha256})).collect::<Vec<_>>(),
        "georeference": m.georeference.as_ref().map(|g| json!({
            "latitude": g.origin.as_ref().map(|o| o.latitude), "longitude": g.origin.as_ref().map(|o| o.longitude),
            "ellipsoidal_height_m": g.ellipsoidal_height_m})),
        "version": m.version})
}

pub fn inspection(i: &pb::Inspection) -> Value {
    json!({"name": i.name, "structure": i.structure, "map": i.map, "display_name": i.display_name,
        "state": pb::InspectionState::try_from(i.state).map(|s| enum_name(s.as_str_name(), "INSPECTION_STATE_")).unwrap_or_default(),
        "start_time": time(i.start_time.as_ref()), "create_time": time(i.create_time.as_ref()), "version": i.version})
}

pub fn annotation(a: &pb::Annotation) -> Value {
    use pb::annotation::Geometry;
    let geometry = match &a.geometry {
        Some(Geometry::Point(p)) => json!({"point": v3(Some(p))}),
        Some(Geometry::Box(b)) => {
            json!({"box": {"frame": b.frame, "min": v3(b.min.as_ref()), "max": v3(b.max.as_ref())}})
        }
        Some(Geometry::Boundary(p)) => json!({"boundary": {"frame": p.frame,
            "exterior": p.exterior.as_ref().map(|r| r.points.iter().map(|v| v3(Some(v))).collect::<Vec<_>>())}}),
        None => Value::Null,
    };
    json!({"name": a.name, "structure": a.structure, "element": a.element, "defect_type": defect(a.defect_type),
        "condition_state": a.condition_state, "area_m2": a.area_m2, "length_m": a.length_m,
        "max_width_mm": a.max_width_mm, "notes": a.notes, "author": a.author, "geometry": geometry,
        "create_time": time(a.create_time.as_ref()), "version": a.version})
}

pub fn token(t: &pb::Token) -> Value {
    json!({"name": t.name, "display_name": t.display_name, "role": role(t.role), "sites": t.sites,
        "create_time": time(t.create_time.as_ref())})
}

fn sizes(s: Option<&pb::DefectSizes>) -> Value {
    s.map(|s| {
        json!({"area_m2": s.area_m2, "length_m": s.length_m, "max_width_mm": s.max_width_mm,
        "condition_state": s.condition_state})
    })
    .unwrap_or(Value::Null)
}

pub fn changes(c: &pb::InspectionChanges) -> Value {
    json!({"inspection": c.inspection, "baseline": c.baseline, "structure": c.structure,
        "thresholds": c.thresholds.as_ref().map(|t| json!({"max_distance_m": t.max_distance_m,
            "min_overlap": t.min_overlap, "size_tolerance": t.size_tolerance})),
        "counts": {"new": c.new_count, "grown": c.grown_count, "shrunk": c.shrunk_count,
            "unchanged": c.unchanged_count, "no_longer_seen": c.no_longer_seen_count},
        "changes": c.changes.iter().map(|d| json!({"kind": change(d.kind), "annotation": d.annotation,
            "baseline_annotation": d.baseline_annotation, "defect_type": defect(d.defect_type), "element": d.element,
            "baseline": sizes(d.baseline.as_ref()), "current": sizes(d.current.as_ref()),
            "area_delta_m2": d.area_delta_m2, "length_delta_m": d.length_delta_m,
            "max_width_delta_mm": d.max_width_delta_mm, "condition_state_delta": d.condition_state_delta,
            "distance_m": d.distance_m, "overlap": d.overlap})).collect::<Vec<_>>()})
}

pub fn history(h: &pb::ElementHistory) -> Value {
    json!({"element": h.element, "inspections": h.inspections.iter().map(|i| json!({
        "inspection": i.inspection, "display_name": i.display_name, "start_time": time(i.start_time.as_ref()),
        "defect_count": i.defect_count, "worst_condition_state": i.worst_condition_state,
        "total_area_m2": i.total_area_m2, "total_length_m": i.total_length_m, "max_width_mm": i.max_width_mm,
        "defects": i.defects.iter().map(|d| json!({"defect_type": defect(d.defect_type), "count": d.count,
            "worst_condition_state": d.worst_condition_state,
            "quantity_by_condition_state": d.quantity_by_condition_state,
            "total_area_m2": d.total_area_m2, "total_length_m": d.total_length_m, "max_width_mm": d.max_width_mm}))
            .collect::<Vec<_>>()})).collect::<Vec<_>>()})
}

/// Prints a JSON document.
pub fn print(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}
