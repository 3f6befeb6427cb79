//! Authentication and authorization at the gateway and the backends.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use sim_tests::*;
use tonic::transport::Channel;
use tonic::{Code, Request};

#[tokio::test]
async fn tokens_roles_and_sites_are_enforced() {
    for mode in BACKEND_CALLS {
        enforced(mode).await;
    }
}

/// The checks, with the gateway reaching its backends in `mode`.
async fn enforced(mode: &str) {
    let sb = Sandbox::start_with(&["--backend-calls", mode]).await;
    site(&sb, "site-a").await;
    site(&sb, "site-b").await;
    let mut ms = sb.map_store();
    let get = |name: &str| pb::GetSiteRequest { name: name.into() };

    // No token / malformed / unknown token: UNAUTHENTICATED.
    let err = ms.get_site(Request::new(get("sites/site-a"))).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated, "{err:?}");
    let mut r = Request::new(get("sites/site-a"));
    r.metadata_mut().insert("authorization", "Basic abc".parse().unwrap());
    assert_eq!(ms.get_site(r).await.unwrap_err().code(), Code::Unauthenticated);
    let err = ms.get_site(authed("not-a-token", get("sites/site-a"))).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated);

    // A site-scoped token: its site yes, another site PERMISSION_DENIED.
    let tok = sb.token(pb::Role::Inspector, &["site-a"]).await;
    ms.get_site(authed(&tok, get("sites/site-a"))).await.unwrap();
    let err = ms.get_site(authed(&tok, get("sites/site-b"))).await.unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    // Role: an inspector may not create sites or tokens.
    let err = ms
        .create_site(authed(
            &tok,
            pb::CreateSiteRequest { site: Some(pb::Site::default()), site_id: "x".into(), request_id: String::new() },
        ))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied);
    let err = sb
        .admin()
        .create_token(authed(&tok, pb::CreateTokenRequest { token: Some(pb::Token::default()) }))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied);
    // Listing sites shows only the token's sites.
    let sites = ms.list_sites(authed(&tok, pb::ListSitesRequest::default())).await.unwrap().into_inner();
    assert_eq!(sites.sites.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["sites/site-a"]);

    // WhoAmI reflects the stored token.
    let me = sb.admin().who_am_i(authed(&tok, pb::WhoAmIRequest {})).await.unwrap().into_inner();
    assert_eq!(me.role, pb::Role::Inspector as i32);
    assert_eq!(me.sites, vec!["site-a".to_string()]);

    // A deleted token stops working (after the cache TTL at most; the gateway
    // clears its cache on delete).
    sb.admin().delete_token(authed(BOOTSTRAP, pb::DeleteTokenRequest { name: me.subject.clone() })).await.unwrap();
    let err = ms.get_site(authed(&tok, get("sites/site-a"))).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated);

    // Backends trust only the gateway: a direct call, even with a forged
    // principal header, is UNAUTHENTICATED.
    let direct = Channel::from_shared(format!("http://{}", sb.stack.map_store_addr)).unwrap().connect().await.unwrap();
    let mut direct = MapStoreServiceClient::new(direct);
    let mut r = Request::new(get("sites/site-a"));
    r.metadata_mut().insert("x-sim-principal", "eyJzdWJqZWN0IjoiYWRtaW4ifQ==".parse().unwrap());
    r.metadata_mut().insert("x-sim-principal-sig", "00".parse().unwrap());
    assert_eq!(direct.get_site(r).await.unwrap_err().code(), Code::Unauthenticated);
    sb.stop().await;
}
