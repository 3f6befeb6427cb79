//! Seeded inspections of one bridge whose changes are known (compare and
//! export tests): site `b`, map `m` (frame `m_r`), structures `bridge` and
//! `culvert`, elements `pier-1` and `deck` of `bridge`.
//!
//! Baseline `y1` (2025) and current `y2` (2026), all squares in z = 0 unless said:
//!
//! | y1 | y2 | expected |
//! |---|---|---|
//! | a1 crack, pier-1, (0,0), len 0.5 | b1 crack, pier-1, (0.02,0), len 0.8 | grown |
//! | a2 spalling, pier-1, (2,0), 0.16 m² | b2 spalling, pier-1, (2.01,0), 0.10 m² | shrunk |
//! | a3 spalling, deck, (5,0), 0.10 m² | b3 spalling, deck, (5,0,0.03), 0.104 m² | unchanged |
//! | — | b4 spalling, pier-1, (5,0), CS 3 (a3's place, other element) | new |
//! | — | b5 crack, deck, (20,0) | new |
//! | a6 delamination, deck, (10,0), CS 2 | b6 same size, CS 3 | grown (condition) |
//! | — | b7 spalling, deck, (5.5,0): 0.3 m from a3 | new |
//! | a4 corrosion, pier-1, point (8,0) | — | no longer seen |
#![allow(dead_code)]

use prost_types::Timestamp;
use sim_proto::v1 as pb;
use sim_proto::v1::annotation::Geometry;

use crate::common::{Client, map, site, v3};

pub fn ts(seconds: i64) -> Option<Timestamp> {
    Some(Timestamp { seconds, nanos: 0 })
}

pub const Y1: &str = "sites/b/inspections/y1";
pub const Y2: &str = "sites/b/inspections/y2";
pub const PIER: &str = "sites/b/structures/bridge/elements/pier-1";
pub const DECK: &str = "sites/b/structures/bridge/elements/deck";

pub fn square(cx: f64, cy: f64, z: f64, half: f64) -> Geometry {
    let p = |x, y| v3(x, y, z);
    Geometry::Boundary(pb::Polygon3 {
        frame: "m_r".into(),
        exterior: Some(pb::Ring3 {
            points: vec![
                p(cx - half, cy - half),
                p(cx + half, cy - half),
                p(cx + half, cy + half),
                p(cx - half, cy + half),
            ],
        }),
        holes: vec![],
    })
}

pub async fn structure(c: &mut Client, id: &str) {
    c.create_structure(pb::CreateStructureRequest {
        parent: "sites/b".into(),
        structure: Some(pb::Structure { structure_type: "bridge".into(), ..Default::default() }),
        structure_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("structure");
}

pub async fn element(c: &mut Client, structure: &str, id: &str) {
    c.create_element(pb::CreateElementRequest {
        parent: format!("sites/b/structures/{structure}"),
        element: Some(pb::Element { element_type: id.into(), ..Default::default() }),
        element_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("element");
}

pub async fn inspection(c: &mut Client, id: &str, structure: &str, start: i64) {
    c.create_inspection(pb::CreateInspectionRequest {
        parent: "sites/b".into(),
        inspection: Some(pb::Inspection {
            structure: format!("sites/b/structures/{structure}"),
            map: "sites/b/maps/m".into(),
            display_name: format!("inspection {id}"),
            state: pb::InspectionState::Completed as i32,
            start_time: ts(start),
            ..Default::default()
        }),
        inspection_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("inspection");
}

/// A defect: `(inspection, id, type, element, geometry, area, length, width, cs)`.
#[allow(clippy::too_many_arguments)]
pub async fn defect(
    c: &mut Client,
    inspection: &str,
    id: &str,
    t: pb::DefectType,
    element: &str,
    g: Geometry,
    area_m2: f64,
    length_m: f64,
    condition_state: i32,
) {
    c.create_annotation(pb::CreateAnnotationRequest {
        parent: format!("sites/b/inspections/{inspection}"),
        annotation: Some(pb::Annotation {
            defect_type: t as i32,
            element: element.into(),
            geometry: Some(g),
            area_m2,
            length_m,
            max_width_mm: if length_m > 0.0 { 0.3 } else { 0.0 },
            condition_state,
            notes: format!("{id}, seeded"),
            ..Default::default()
        }),
        annotation_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("annotation");
}

/// The bridge of the module docs, plus an empty inspection `y3` (2027) and
/// an inspection `c1` of the culvert.
pub async fn bridge(c: &mut Client) {
    use pb::DefectType::*;
    site(c, "b").await;
    map(c, "b", "m").await;
    structure(c, "bridge").await;
    structure(c, "culvert").await;
    element(c, "bridge", "pier-1").await;
    element(c, "bridge", "deck").await;
    inspection(c, "y1", "bridge", 1_735_689_600).await;
    inspection(c, "y2", "bridge", 1_767_225_600).await;
    inspection(c, "y3", "bridge", 1_798_761_600).await;
    inspection(c, "c1", "culvert", 1_767_225_600).await;
    defect(c, "y1", "a1", Crack, PIER, square(0.0, 0.0, 0.0, 0.1), 0.0, 0.5, 2).await;
    defect(c, "y1", "a2", Spalling, PIER, square(2.0, 0.0, 0.0, 0.2), 0.16, 0.0, 2).await;
    defect(c, "y1", "a3", Spalling, DECK, square(5.0, 0.0, 0.0, 0.1), 0.10, 0.0, 1).await;
    defect(c, "y1", "a4", Corrosion, PIER, Geometry::Point(v3(8.0, 0.0, 0.0)), 0.05, 0.0, 2).await;
    defect(c, "y1", "a6", Delamination, DECK, square(10.0, 0.0, 0.0, 0.3), 0.36, 0.0, 2).await;
    defect(c, "y2", "b1", Crack, PIER, square(0.02, 0.0, 0.0, 0.1), 0.0, 0.8, 2).await;
    defect(c, "y2", "b2", Spalling, PIER, square(2.01, 0.0, 0.0, 0.16), 0.10, 0.0, 2).await;
    defect(c, "y2", "b3", Spalling, DECK, square(5.0, 0.0, 0.03, 0.1), 0.104, 0.0, 1).await;
    defect(c, "y2", "b4", Spalling, PIER, square(5.0, 0.0, 0.0, 0.1), 0.1, 0.0, 3).await;
    defect(c, "y2", "b5", Crack, DECK, square(20.0, 0.0, 0.0, 0.1), 0.0, 0.4, 1).await;
    defect(c, "y2", "b6", Delamination, DECK, square(10.0, 0.0, 0.0, 0.3), 0.36, 0.0, 3).await;
    defect(c, "y2", "b7", Spalling, DECK, square(5.5, 0.0, 0.0, 0.1), 0.1, 0.0, 1).await;
}
