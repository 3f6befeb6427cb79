//! Sites, structures, elements: CRUD, pagination, idempotency, concurrency,
//! authorization and bad input.

mod common;

use common::*;
use prost_types::FieldMask;
use sim_kit::Role;
use sim_proto::v1 as pb;
use tonic::Code;

#[tokio::test]
async fn sites_structures_elements() {
    let h = Harness::start().await;
    let mut c = h.admin();

    // CRUD round trip.
    let created = c
        .create_site(pb::CreateSiteRequest {
            site: Some(pb::Site {
                display_name: "Bridge A".into(),
                description: "over the river".into(),
                location: Some(pb::LatLng { latitude: 47.5, longitude: 8.25 }),
                ..Default::default()
            }),
            site_id: "bridge-a".into(),
            request_id: "req-1".into(),
        })
        .await
        .expect("create")
        .into_inner();
    assert_eq!(created.name, "sites/bridge-a");
    assert_eq!(created.version, 1);
    assert_eq!(created.location, Some(pb::LatLng { latitude: 47.5, longitude: 8.25 }));
    let got = c.get_site(pb::GetSiteRequest { name: "sites/bridge-a".into() }).await.expect("get").into_inner();
    assert_eq!(got, created);

    // Idempotent retry: same request_id returns the same site, no duplicate.
    let retry = c
        .create_site(pb::CreateSiteRequest {
            site: Some(pb::Site::default()),
            site_id: "bridge-a".into(),
            request_id: "req-1".into(),
        })
        .await
        .expect("retry")
        .into_inner();
    assert_eq!(retry, created);
    // Same id without the request id: ALREADY_EXISTS.
    assert_eq!(
        code(
            c.create_site(pb::CreateSiteRequest { site: None, site_id: "bridge-a".into(), request_id: String::new() })
                .await
        ),
        Code::AlreadyExists
    );

    // Update with mask and version; stale version -> ABORTED with the current version.
    let mut s = created.clone();
    s.display_name = "Bridge A (north)".into();
    s.description = "ignored".into();
    let updated = c
        .update_site(pb::UpdateSiteRequest {
            site: Some(s.clone()),
            update_mask: Some(FieldMask { paths: vec!["display_name".into()] }),
        })
        .await
        .expect("update")
        .into_inner();
    assert_eq!(updated.display_name, "Bridge A (north)");
    assert_eq!(updated.description, "over the river");
    assert_eq!(updated.version, 2);
    let stale =
        c.update_site(pb::UpdateSiteRequest { site: Some(s.clone()), update_mask: None }).await.expect_err("stale");
    assert_eq!(stale.code(), Code::Aborted);
    assert_eq!(stale.message(), "version conflict: current version 2");
    let current = stale.metadata().get(sim_kit::service_error::CURRENT_VERSION_HEADER).and_then(|v| v.to_str().ok());
    assert_eq!(current, Some("2"), "the stored version travels as metadata too");
    assert_eq!(
        code(
            c.update_site(pb::UpdateSiteRequest {
                site: Some(updated.clone()),
                update_mask: Some(FieldMask { paths: vec!["nope".into()] })
            })
            .await
        ),
        Code::InvalidArgument
    );
    // Empty mask = all mutable fields (clears location).
    let mut all = updated.clone();
    all.location = None;
    let cleared = c
        .update_site(pb::UpdateSiteRequest { site: Some(all), update_mask: None })
        .await
        .expect("full update")
        .into_inner();
    assert_eq!(cleared.location, None);
    assert_eq!(cleared.version, 3);

    // Pagination: 7 more sites, pages of 3.
    for i in 0..7 {
        site(&mut c, &format!("s{i}")).await;
    }
    let mut names = Vec::new();
    let mut token = String::new();
    let mut pages = 0;
    loop {
        let resp = c
            .list_sites(pb::ListSitesRequest { page_size: 3, page_token: token.clone() })
            .await
            .expect("list")
            .into_inner();
        assert!(resp.sites.len() <= 3);
        names.extend(resp.sites.into_iter().map(|s| s.name));
        pages += 1;
        if resp.next_page_token.is_empty() {
            break;
        }
        token = resp.next_page_token;
    }
    assert_eq!(pages, 3);
    assert_eq!(names.len(), 8);
    assert_eq!(names[0], "sites/bridge-a");
    assert_eq!(
        code(c.list_sites(pb::ListSitesRequest { page_size: 3, page_token: "garbage".into() }).await),
        Code::InvalidArgument
    );

    // A site-limited principal sees only its sites and is denied others.
    let mut limited = h.client_as(Some(principal(Role::Inspector, &["s1", "s3"])));
    let seen = limited.list_sites(pb::ListSitesRequest::default()).await.expect("list").into_inner();
    assert_eq!(seen.sites.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["sites/s1", "sites/s3"]);
    assert_eq!(
        code(limited.get_site(pb::GetSiteRequest { name: "sites/bridge-a".into() }).await),
        Code::PermissionDenied
    );
    let mut anonymous = h.client_as(None);
    assert_eq!(code(anonymous.get_site(pb::GetSiteRequest { name: "sites/s1".into() }).await), Code::Unauthenticated);

    // Bad input.
    assert_eq!(code(c.get_site(pb::GetSiteRequest { name: "site/x".into() }).await), Code::InvalidArgument);
    assert_eq!(code(c.get_site(pb::GetSiteRequest { name: "sites/Bad_Id".into() }).await), Code::InvalidArgument);
    assert_eq!(code(c.get_site(pb::GetSiteRequest { name: "sites/missing".into() }).await), Code::NotFound);
    let bad_loc = c
        .create_site(pb::CreateSiteRequest {
            site: Some(pb::Site {
                location: Some(pb::LatLng { latitude: f64::NAN, longitude: 0.0 }),
                ..Default::default()
            }),
            site_id: "nan".into(),
            request_id: String::new(),
        })
        .await
        .expect_err("nan");
    assert_eq!(bad_loc.code(), Code::InvalidArgument);
    assert!(bad_loc.message().contains("latitude"), "{}", bad_loc.message());
    let long = c
        .create_site(pb::CreateSiteRequest {
            site: Some(pb::Site { display_name: "x".repeat(1000), ..Default::default() }),
            site_id: "long".into(),
            request_id: String::new(),
        })
        .await
        .expect_err("long");
    assert!(long.message().contains("display_name"), "{}", long.message());

    // Structures and elements.
    let st = c
        .create_structure(pb::CreateStructureRequest {
            parent: "sites/bridge-a".into(),
            structure: Some(pb::Structure {
                display_name: "Main span".into(),
                structure_type: "bridge".into(),
                ..Default::default()
            }),
            structure_id: "main".into(),
            request_id: "st-1".into(),
        })
        .await
        .expect("structure")
        .into_inner();
    assert_eq!(st.name, "sites/bridge-a/structures/main");
    let again = c
        .create_structure(pb::CreateStructureRequest {
            parent: "sites/bridge-a".into(),
            structure: None,
            structure_id: "other".into(),
            request_id: "st-1".into(),
        })
        .await
        .expect("idempotent")
        .into_inner();
    assert_eq!(again, st);
    let structures = c
        .list_structures(pb::ListStructuresRequest { parent: "sites/bridge-a".into(), ..Default::default() })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(structures.structures.len(), 1);
    assert_eq!(
        code(
            c.create_structure(pb::CreateStructureRequest {
                parent: "sites/missing".into(),
                structure: None,
                structure_id: "x".into(),
                request_id: String::new()
            })
            .await
        ),
        Code::NotFound
    );
    let mut st2 = st.clone();
    st2.description = "steel".into();
    let st2 = c
        .update_structure(pb::UpdateStructureRequest {
            structure: Some(st2),
            update_mask: Some(FieldMask { paths: vec!["description".into()] }),
        })
        .await
        .expect("update structure")
        .into_inner();
    assert_eq!((st2.description.as_str(), st2.version), ("steel", 2));
    let el = c
        .create_element(pb::CreateElementRequest {
            parent: st.name.clone(),
            element: Some(pb::Element {
                display_name: "Pier 1".into(),
                element_type: "pier".into(),
                ..Default::default()
            }),
            element_id: "pier-1".into(),
            request_id: String::new(),
        })
        .await
        .expect("element")
        .into_inner();
    assert_eq!(el.name, "sites/bridge-a/structures/main/elements/pier-1");
    assert_eq!(c.get_element(pb::GetElementRequest { name: el.name.clone() }).await.expect("get").into_inner(), el);
    let els = c
        .list_elements(pb::ListElementsRequest { parent: st.name.clone(), ..Default::default() })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(els.elements, vec![el.clone()]);
    assert_eq!(
        code(c.delete_element(pb::DeleteElementRequest { name: el.name.clone(), version: 9 }).await),
        Code::Aborted
    );
    c.delete_element(pb::DeleteElementRequest { name: el.name.clone(), version: 1 }).await.expect("delete element");
    assert_eq!(code(c.get_element(pb::GetElementRequest { name: el.name.clone() }).await), Code::NotFound);

    // Cascade: deleting the site deletes its structures.
    c.delete_site(pb::DeleteSiteRequest { name: "sites/bridge-a".into(), version: 0 }).await.expect("delete site");
    assert_eq!(code(c.get_structure(pb::GetStructureRequest { name: st.name.clone() }).await), Code::NotFound);
    assert_eq!(
        code(c.delete_site(pb::DeleteSiteRequest { name: "sites/bridge-a".into(), version: 0 }).await),
        Code::NotFound
    );

    h.stop().await;
}
