//! Map store through the gateway with real tokens against a real PostGIS.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use sim_proto::v1 as pb;
use sim_tests::*;
use tonic::Code;

async fn inspection(sb: &Sandbox, tok: &str, site: &str, id: &str) -> pb::Inspection {
    let mut ms = sb.map_store();
    let structure = format!("sites/{site}/structures/bridge");
    let _ = ms
        .create_structure(authed(
            BOOTSTRAP,
            pb::CreateStructureRequest {
                parent: format!("sites/{site}"),
                structure: Some(pb::Structure {
                    display_name: "bridge".into(),
                    structure_type: "bridge".into(),
                    ..Default::default()
                }),
                structure_id: "bridge".into(),
                request_id: format!("{site}-structure"),
            },
        ))
        .await
        .unwrap();
    ms.create_inspection(authed(
        tok,
        pb::CreateInspectionRequest {
            parent: format!("sites/{site}"),
            inspection: Some(pb::Inspection { structure, display_name: id.into(), ..Default::default() }),
            inspection_id: id.into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap()
    .into_inner()
}

fn annotation(geometry: pb::annotation::Geometry, t: pb::DefectType) -> pb::Annotation {
    pb::Annotation { defect_type: t as i32, geometry: Some(geometry), area_m2: 0.04, ..Default::default() }
}

#[tokio::test]
async fn crud_pagination_idempotency_conflict_and_spatial_filters() {
    let sb = Sandbox::start().await;
    site(&sb, "bridge-a").await;
    let tok = sb.token(pb::Role::Inspector, &["bridge-a"]).await;
    let mut ms = sb.map_store();

    // Round trip.
    let insp = inspection(&sb, &tok, "bridge-a", "visit-1").await;
    let got = ms
        .get_inspection(authed(&tok, pb::GetInspectionRequest { name: insp.name.clone() }))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(got, insp);
    assert_eq!(insp.name, "sites/bridge-a/inspections/visit-1");

    // Idempotent create: same request_id, one annotation.
    let req = pb::CreateAnnotationRequest {
        parent: insp.name.clone(),
        annotation: Some(annotation(square(0.0, 0.0, 0.2), pb::DefectType::Crack)),
        annotation_id: String::new(),
        request_id: "retry-me".into(),
    };
    let a1 = ms.create_annotation(authed(&tok, req.clone())).await.unwrap().into_inner();
    let a2 = ms.create_annotation(authed(&tok, req)).await.unwrap().into_inner();
    assert_eq!(a1.name, a2.name, "a retried create must not duplicate");
    assert!(a1.author.starts_with("tokens/"), "author is the verified principal, got {:?}", a1.author);

    // Six more at x = 1..6 m, alternating types.
    for i in 1..=6 {
        let t = if i % 2 == 0 { pb::DefectType::Spalling } else { pb::DefectType::Crack };
        ms.create_annotation(authed(
            &tok,
            pb::CreateAnnotationRequest {
                parent: insp.name.clone(),
                annotation: Some(annotation(square(f64::from(i), 0.0, 0.2), t)),
                annotation_id: format!("a{i}"),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap();
    }

    // Pagination: 7 annotations in pages of 3.
    let mut names = Vec::new();
    let mut token = String::new();
    let mut pages = 0;
    loop {
        let page = ms
            .list_annotations(authed(
                &tok,
                pb::ListAnnotationsRequest {
                    parent: insp.name.clone(),
                    page_size: 3,
                    page_token: token.clone(),
                    ..Default::default()
                },
            ))
            .await
            .unwrap()
            .into_inner();
        pages += 1;
        assert!(page.annotations.len() <= 3);
        names.extend(page.annotations.into_iter().map(|a| a.name));
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(names.len(), 7);
    assert_eq!(pages, 3);
    let mut dedup = names.clone();
    dedup.sort();
    dedup.dedup();
    assert_eq!(dedup.len(), 7, "pages must not overlap");

    // A page token belongs to its query: another filter with it is refused
    // (AIP-158), the same query with another page size is not.
    let first = |page_token: String, radius: Option<pb::RadiusFilter>, page_size: i32| pb::ListAnnotationsRequest {
        parent: insp.name.clone(),
        page_size,
        page_token,
        within_radius: radius,
        ..Default::default()
    };
    let t1 =
        ms.list_annotations(authed(&tok, first(String::new(), None, 3))).await.unwrap().into_inner().next_page_token;
    assert!(!t1.is_empty());
    let radius = Some(pb::RadiusFilter { center: Some(v(3.1, 0.0, 0.1)), radius_m: 0.6 });
    let err = ms.list_annotations(authed(&tok, first(t1.clone(), radius, 3))).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert!(err.message().contains("different query"), "{}", err.message());
    let rest = ms.list_annotations(authed(&tok, first(t1, None, 10))).await.unwrap().into_inner();
    assert_eq!(rest.annotations.len(), 4, "the token still pages its own query");

    // Spatial filter: within 0.6 m of (3.1, 0, 0.1) hits only the square at x=3.
    let near = ms
        .list_annotations(authed(
            &tok,
            pb::ListAnnotationsRequest {
                parent: "sites/bridge-a/inspections/-".into(),
                within_radius: Some(pb::RadiusFilter { center: Some(v(3.1, 0.0, 0.1)), radius_m: 0.6 }),
                ..Default::default()
            },
        ))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        near.annotations.iter().map(|a| a.name.as_str()).collect::<Vec<_>>(),
        vec!["sites/bridge-a/inspections/visit-1/annotations/a3"]
    );

    // Box filter + type filter.
    let boxed = ms
        .list_annotations(authed(
            &tok,
            pb::ListAnnotationsRequest {
                parent: insp.name.clone(),
                within_box: Some(pb::Box3 {
                    frame: "m_r".into(),
                    min: Some(v(1.5, -1.0, -1.0)),
                    max: Some(v(4.5, 1.0, 1.0)),
                }),
                defect_types: vec![pb::DefectType::Spalling as i32],
                ..Default::default()
            },
        ))
        .await
        .unwrap()
        .into_inner();
    let mut got: Vec<_> =
        boxed.annotations.iter().map(|a| a.name.rsplit('/').next().unwrap_or_default().to_string()).collect();
    got.sort();
    assert_eq!(got, vec!["a2", "a4"]);

    // Optimistic concurrency: update with the current version succeeds, a stale one is ABORTED.
    let mut a =
        ms.get_annotation(authed(&tok, pb::GetAnnotationRequest { name: a1.name.clone() })).await.unwrap().into_inner();
    a.notes = "first edit".into();
    let updated = ms
        .update_annotation(authed(
            &tok,
            pb::UpdateAnnotationRequest {
                annotation: Some(a.clone()),
                update_mask: Some(prost_types::FieldMask { paths: vec!["notes".into()] }),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(updated.notes, "first edit");
    assert_eq!(updated.version, a.version + 1);
    a.notes = "stale edit".into();
    let err = ms
        .update_annotation(authed(
            &tok,
            pb::UpdateAnnotationRequest {
                annotation: Some(a),
                update_mask: Some(prost_types::FieldMask { paths: vec!["notes".into()] }),
            },
        ))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::Aborted, "{err:?}");
    assert!(
        err.message().contains(&updated.version.to_string()),
        "message names the current version: {}",
        err.message()
    );
    let current = err.metadata().get(sim_kit::service_error::CURRENT_VERSION_HEADER).and_then(|v| v.to_str().ok());
    assert_eq!(
        current,
        Some(updated.version.to_string().as_str()),
        "the version travels as metadata through the gateway"
    );

    // Delete, then NOT_FOUND.
    ms.delete_annotation(authed(&tok, pb::DeleteAnnotationRequest { name: a1.name.clone(), version: 0 }))
        .await
        .unwrap();
    let err = ms.get_annotation(authed(&tok, pb::GetAnnotationRequest { name: a1.name.clone() })).await.unwrap_err();
    assert_eq!(err.code(), Code::NotFound);
    sb.stop().await;
}

#[tokio::test]
async fn asset_manager_reads_past_inspections_across_the_site() {
    let sb = Sandbox::start().await;
    site(&sb, "bridge-b").await;
    let inspector = sb.token(pb::Role::Inspector, &["bridge-b"]).await;
    let manager = sb.token(pb::Role::AssetManager, &["bridge-b"]).await;
    let mut ms = sb.map_store();
    for visit in ["2024", "2025"] {
        let insp = inspection(&sb, &inspector, "bridge-b", visit).await;
        ms.create_annotation(authed(
            &inspector,
            pb::CreateAnnotationRequest {
                parent: insp.name,
                annotation: Some(annotation(square(0.0, 0.0, 0.3), pb::DefectType::Corrosion)),
                annotation_id: "c1".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap();
    }
    let all = ms
        .list_annotations(authed(
            &manager,
            pb::ListAnnotationsRequest {
                parent: "sites/bridge-b/inspections/-".into(),
                structure: "sites/bridge-b/structures/bridge".into(),
                ..Default::default()
            },
        ))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(all.annotations.len(), 2);
    let err = ms
        .create_annotation(authed(
            &manager,
            pb::CreateAnnotationRequest {
                parent: "sites/bridge-b/inspections/2025".into(),
                annotation: Some(annotation(square(0.0, 0.0, 0.3), pb::DefectType::Corrosion)),
                annotation_id: String::new(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    sb.stop().await;
}
