//! Inspections and annotations: filters (structure, element, defect type,
//! time range, radius, box), the `inspections/-` wildcard, updates, cascades.

mod common;

use common::*;
use prost_types::{FieldMask, Timestamp};
use sim_proto::v1 as pb;
use sim_proto::v1::annotation::Geometry;
use tonic::Code;

fn ts(seconds: i64) -> Option<Timestamp> {
    Some(Timestamp { seconds, nanos: 0 })
}

async fn structure(c: &mut Client, id: &str) -> pb::Structure {
    c.create_structure(pb::CreateStructureRequest {
        parent: "sites/b".into(),
        structure: Some(pb::Structure::default()),
        structure_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("structure")
    .into_inner()
}

async fn inspection(c: &mut Client, id: &str, structure: &str, start: i64) -> pb::Inspection {
    c.create_inspection(pb::CreateInspectionRequest {
        parent: "sites/b".into(),
        inspection: Some(pb::Inspection {
            structure: format!("sites/b/structures/{structure}"),
            map: "sites/b/maps/m".into(),
            state: pb::InspectionState::InProgress as i32,
            start_time: ts(start),
            ..Default::default()
        }),
        inspection_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("inspection")
    .into_inner()
}

fn square(frame: &str, cx: f64, cy: f64, z: f64, half: f64) -> Geometry {
    let p = |x, y| v3(x, y, z);
    Geometry::Boundary(pb::Polygon3 {
        frame: frame.into(),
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

async fn annotate(
    c: &mut Client,
    inspection: &str,
    id: &str,
    defect: pb::DefectType,
    element: &str,
    g: Geometry,
) -> pb::Annotation {
    c.create_annotation(pb::CreateAnnotationRequest {
        parent: format!("sites/b/inspections/{inspection}"),
        annotation: Some(pb::Annotation {
            defect_type: defect as i32,
            element: element.into(),
            geometry: Some(g),
            condition_state: 2,
            ..Default::default()
        }),
        annotation_id: id.into(),
        request_id: format!("req-{inspection}-{id}"),
    })
    .await
    .expect("annotation")
    .into_inner()
}

async fn list(c: &mut Client, req: pb::ListAnnotationsRequest) -> Vec<String> {
    let mut names: Vec<String> = c
        .list_annotations(req)
        .await
        .expect("list annotations")
        .into_inner()
        .annotations
        .into_iter()
        .map(|a| a.name.rsplit('/').next().unwrap_or_default().to_string())
        .collect();
    names.sort();
    names
}

#[tokio::test]
async fn inspections_and_annotations() {
    let h = Harness::start().await;
    let mut c = h.admin();
    site(&mut c, "b").await;
    map(&mut c, "b", "m").await;
    structure(&mut c, "deck").await;
    structure(&mut c, "tower").await;
    c.create_element(pb::CreateElementRequest {
        parent: "sites/b/structures/deck".into(),
        element: None,
        element_id: "girder-1".into(),
        request_id: String::new(),
    })
    .await
    .expect("element");

    // Inspections with structure and time-range filters.
    let i1 = inspection(&mut c, "i1", "deck", 1_000).await;
    inspection(&mut c, "i2", "tower", 2_000).await;
    inspection(&mut c, "i3", "deck", 3_000).await;
    assert_eq!(i1.structure, "sites/b/structures/deck");
    assert_eq!(i1.map, "sites/b/maps/m");
    let by_structure = c
        .list_inspections(pb::ListInspectionsRequest {
            parent: "sites/b".into(),
            structure: "sites/b/structures/deck".into(),
            ..Default::default()
        })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(by_structure.inspections.len(), 2);
    let by_time = c
        .list_inspections(pb::ListInspectionsRequest {
            parent: "sites/b".into(),
            start_time_range: Some(pb::TimeRange { start_time: ts(1_500), end_time: ts(3_000) }),
            ..Default::default()
        })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(by_time.inspections.iter().map(|i| i.name.as_str()).collect::<Vec<_>>(), vec!["sites/b/inspections/i2"]);
    assert_eq!(
        code(
            c.create_inspection(pb::CreateInspectionRequest {
                parent: "sites/b".into(),
                inspection: Some(pb::Inspection {
                    structure: "sites/b/structures/deck".into(),
                    state: 42,
                    ..Default::default()
                }),
                inspection_id: "bad".into(),
                request_id: String::new(),
            })
            .await
        ),
        Code::InvalidArgument
    );
    assert_eq!(
        code(
            c.create_inspection(pb::CreateInspectionRequest {
                parent: "sites/b".into(),
                inspection: Some(pb::Inspection { structure: "sites/b/structures/nope".into(), ..Default::default() }),
                inspection_id: "bad".into(),
                request_id: String::new(),
            })
            .await
        ),
        Code::NotFound
    );
    let mut upd = i1.clone();
    upd.state = pb::InspectionState::Completed as i32;
    let upd = c
        .update_inspection(pb::UpdateInspectionRequest {
            inspection: Some(upd),
            update_mask: Some(FieldMask { paths: vec!["state".into()] }),
        })
        .await
        .expect("update inspection")
        .into_inner();
    assert_eq!((upd.state, upd.version), (pb::InspectionState::Completed as i32, 2));

    // Annotations.
    let girder = "sites/b/structures/deck/elements/girder-1";
    let a1 = annotate(&mut c, "i1", "a1", pb::DefectType::Crack, girder, square("m_r", 0.0, 0.0, 0.0, 0.5)).await;
    assert_eq!(a1.author, "tokens/test-admin");
    assert_eq!(a1.structure, "sites/b/structures/deck");
    assert_eq!(a1.element, girder);
    assert_eq!(a1.geometry, Some(square("m_r", 0.0, 0.0, 0.0, 0.5)), "polygon round-trips exactly");
    annotate(&mut c, "i1", "a2", pb::DefectType::Spalling, "", Geometry::Point(v3(10.0, 0.0, 0.0))).await;
    annotate(
        &mut c,
        "i2",
        "a3",
        pb::DefectType::Corrosion,
        "",
        Geometry::Box(pb::Box3 { frame: "m_r".into(), min: Some(v3(4.0, -1.0, -1.0)), max: Some(v3(6.0, 1.0, 1.0)) }),
    )
    .await;
    annotate(&mut c, "i3", "a4", pb::DefectType::Crack, "", Geometry::Point(v3(0.0, 0.2, 5.0))).await;

    // Idempotent retry returns the same annotation.
    let retry = c
        .create_annotation(pb::CreateAnnotationRequest {
            parent: "sites/b/inspections/i1".into(),
            annotation: Some(pb::Annotation::default()),
            annotation_id: String::new(),
            request_id: "req-i1-a1".into(),
        })
        .await
        .expect("retry")
        .into_inner();
    assert_eq!(retry, a1);

    let all = |f: fn(&mut pb::ListAnnotationsRequest)| {
        let mut r = pb::ListAnnotationsRequest { parent: "sites/b/inspections/-".into(), ..Default::default() };
        f(&mut r);
        r
    };
    assert_eq!(list(&mut c, all(|_| {})).await, vec!["a1", "a2", "a3", "a4"]);
    assert_eq!(
        list(&mut c, pb::ListAnnotationsRequest { parent: "sites/b/inspections/i1".into(), ..Default::default() })
            .await,
        vec!["a1", "a2"]
    );
    assert_eq!(list(&mut c, all(|r| r.structure = "sites/b/structures/tower".into())).await, vec!["a3"]);
    assert_eq!(list(&mut c, all(|r| r.element = "sites/b/structures/deck/elements/girder-1".into())).await, vec!["a1"]);
    assert_eq!(list(&mut c, all(|r| r.defect_types = vec![pb::DefectType::Crack as i32])).await, vec!["a1", "a4"]);
    // Radius: the square's edge is 0.5 from the origin (in 3D), the point at z=5 is not within 1 m.
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_radius = Some(pb::RadiusFilter { center: Some(v3(0.0, 1.2, 0.0)), radius_m: 1.0 }))
        )
        .await,
        vec!["a1"]
    );
    // Radius centred inside the box counts (distance to a solid box is 0).
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_radius = Some(pb::RadiusFilter { center: Some(v3(5.0, 0.0, 0.0)), radius_m: 0.1 }))
        )
        .await,
        vec!["a3"]
    );
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_radius = Some(pb::RadiusFilter { center: Some(v3(10.0, 0.0, 0.5)), radius_m: 0.6 }))
        )
        .await,
        vec!["a2"]
    );
    // Box: a box strictly inside the polygon's plane region intersects it; a box containing it too.
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_box =
                Some(pb::Box3 { frame: "m_r".into(), min: Some(v3(-0.1, -0.1, -0.1)), max: Some(v3(0.1, 0.1, 0.1)) }))
        )
        .await,
        vec!["a1"]
    );
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_box =
                Some(pb::Box3 { frame: "m_r".into(), min: Some(v3(-2.0, -2.0, -1.0)), max: Some(v3(11.0, 2.0, 1.0)) }))
        )
        .await,
        vec!["a1", "a2", "a3"]
    );
    // A box above the square (bounding boxes overlap in x/y only) does not match.
    assert_eq!(
        list(
            &mut c,
            all(|r| r.within_box =
                Some(pb::Box3 { frame: "m_r".into(), min: Some(v3(-1.0, -1.0, 0.5)), max: Some(v3(1.0, 1.0, 1.0)) }))
        )
        .await,
        Vec::<String>::new()
    );
    // Time range: everything created until now, nothing from the future.
    let now = chrono::Utc::now().timestamp();
    assert_eq!(
        list(
            &mut c,
            all(|r| r.create_time_range = Some(pb::TimeRange {
                start_time: None,
                end_time: Some(Timestamp { seconds: chrono::Utc::now().timestamp() + 60, nanos: 0 })
            }))
        )
        .await
        .len(),
        4
    );
    let future = pb::ListAnnotationsRequest {
        parent: "sites/b/inspections/-".into(),
        create_time_range: Some(pb::TimeRange { start_time: ts(now + 60), end_time: None }),
        ..Default::default()
    };
    assert!(list(&mut c, future).await.is_empty());

    // Wildcard pagination across inspections.
    let p1 = c
        .list_annotations(pb::ListAnnotationsRequest {
            parent: "sites/b/inspections/-".into(),
            page_size: 3,
            ..Default::default()
        })
        .await
        .expect("page")
        .into_inner();
    assert_eq!(p1.annotations.len(), 3);
    let p2 = c
        .list_annotations(pb::ListAnnotationsRequest {
            parent: "sites/b/inspections/-".into(),
            page_size: 3,
            page_token: p1.next_page_token,
            ..Default::default()
        })
        .await
        .expect("page")
        .into_inner();
    assert_eq!(p2.annotations.len(), 1);
    assert!(p2.next_page_token.is_empty());

    // Bad input.
    let mut bad = pb::CreateAnnotationRequest {
        parent: "sites/b/inspections/i1".into(),
        annotation: Some(pb::Annotation { defect_type: 99, ..Default::default() }),
        ..Default::default()
    };
    assert_eq!(code(c.create_annotation(bad.clone()).await), Code::InvalidArgument);
    bad.annotation =
        Some(pb::Annotation { geometry: Some(square("other_frame", 0.0, 0.0, 0.0, 1.0)), ..Default::default() });
    let s = c.create_annotation(bad.clone()).await.expect_err("frame mismatch");
    assert_eq!(s.code(), Code::InvalidArgument);
    assert!(s.message().contains("frame"), "{}", s.message());
    bad.annotation =
        Some(pb::Annotation { geometry: Some(Geometry::Point(v3(f64::NAN, 0.0, 0.0))), ..Default::default() });
    assert_eq!(code(c.create_annotation(bad.clone()).await), Code::InvalidArgument);
    bad.annotation = Some(pb::Annotation { condition_state: 7, ..Default::default() });
    assert_eq!(code(c.create_annotation(bad.clone()).await), Code::InvalidArgument);
    assert_eq!(
        code(
            c.create_annotation(pb::CreateAnnotationRequest {
                parent: "sites/b/inspections/-".into(),
                ..Default::default()
            })
            .await
        ),
        Code::InvalidArgument
    );
    assert_eq!(
        code(
            c.list_annotations(pb::ListAnnotationsRequest {
                parent: "sites/b/inspections/-".into(),
                defect_types: vec![77],
                ..Default::default()
            })
            .await
        ),
        Code::InvalidArgument
    );
    assert_eq!(
        code(
            c.list_annotations(pb::ListAnnotationsRequest {
                parent: "sites/b/inspections/-".into(),
                within_radius: Some(pb::RadiusFilter { center: Some(v3(0.0, 0.0, 0.0)), radius_m: -1.0 }),
                ..Default::default()
            })
            .await
        ),
        Code::InvalidArgument
    );

    // Update with version; conflict -> ABORTED.
    let mut a = a1.clone();
    a.notes = "widening".into();
    a.geometry = Some(Geometry::Point(v3(1.0, 2.0, 3.0)));
    let a_upd = c
        .update_annotation(pb::UpdateAnnotationRequest {
            annotation: Some(a.clone()),
            update_mask: Some(FieldMask { paths: vec!["notes".into(), "point".into()] }),
        })
        .await
        .expect("update")
        .into_inner();
    assert_eq!((a_upd.notes.as_str(), a_upd.version), ("widening", 2));
    assert_eq!(a_upd.geometry, Some(Geometry::Point(v3(1.0, 2.0, 3.0))));
    assert_eq!(a_upd.element, girder);
    let s = c
        .update_annotation(pb::UpdateAnnotationRequest { annotation: Some(a), update_mask: None })
        .await
        .expect_err("conflict");
    assert_eq!(s.code(), Code::Aborted);
    assert!(s.message().contains("current version 2"), "{}", s.message());
    assert_eq!(
        code(
            c.update_annotation(pb::UpdateAnnotationRequest {
                annotation: Some(a_upd.clone()),
                update_mask: Some(FieldMask { paths: vec!["author".into()] })
            })
            .await
        ),
        Code::InvalidArgument
    );

    // Deleting the element keeps the annotation without it.
    c.delete_element(pb::DeleteElementRequest { name: girder.into(), version: 0 }).await.expect("delete element");
    let a_after = c.get_annotation(pb::GetAnnotationRequest { name: a1.name.clone() }).await.expect("get").into_inner();
    assert_eq!(a_after.element, "");

    // Cascades: inspection -> annotations, site -> everything.
    c.delete_inspection(pb::DeleteInspectionRequest { name: "sites/b/inspections/i2".into(), version: 0 })
        .await
        .expect("delete inspection");
    assert_eq!(list(&mut c, all(|_| {})).await, vec!["a1", "a2", "a4"]);
    c.delete_annotation(pb::DeleteAnnotationRequest {
        name: "sites/b/inspections/i1/annotations/a2".into(),
        version: 1,
    })
    .await
    .expect("delete annotation");
    c.delete_site(pb::DeleteSiteRequest { name: "sites/b".into(), version: 0 }).await.expect("delete site");
    assert_eq!(code(c.get_annotation(pb::GetAnnotationRequest { name: a1.name.clone() }).await), Code::NotFound);
    assert_eq!(code(c.get_inspection(pb::GetInspectionRequest { name: i1.name.clone() }).await), Code::NotFound);

    h.stop().await;
}
