//! The one authorization policy (`sim_kit::policy`), walked as a matrix
//! through the gateway: every method of every service × every role × its own
//! site and another site; every operation on a session stream × every role.
//! Also: the README's policy table is the one generated from the policy, and
//! `NotifySiteChange` accepts only internal calls (issue 13, findings 1, 2, 6).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use bytes::Bytes;
use prost::Message as _;
use sim_kit::policy::{self, ROLES};
use sim_kit::principal::Role;
use sim_proto::v1 as pb;
use sim_tests::raw::{self, Outcome};
use sim_tests::*;
use tonic::Code;

const OWN: &str = "own";
const OTHER: &str = "other";

pub fn role_pb(r: Role) -> pb::Role {
    match r {
        Role::Inspector => pb::Role::Inspector,
        Role::RemoteExpert => pb::Role::RemoteExpert,
        Role::Robot => pb::Role::Robot,
        Role::AssetManager => pb::Role::AssetManager,
        Role::Admin => pb::Role::Admin,
    }
}

#[test]
fn readme_policy_table_is_the_generated_one() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let (begin, end) = ("<!-- policy-table:begin -->\n", "<!-- policy-table:end -->");
    let start = readme.find(begin).expect("README has the policy table markers") + begin.len();
    let stop = readme[start..].find(end).expect("end marker") + start;
    let generated = policy::markdown_table();
    assert!(readme[start..stop] == generated, "README policy table is stale; replace it with:\n{generated}");
}

/// A role denial from the gateway (RoleDenied / NotAdmin).
fn role_denied(o: &Outcome) -> bool {
    o.code == Code::PermissionDenied && o.message.starts_with("role ")
}

#[tokio::test]
async fn every_method_role_and_site_follows_the_policy() {
    let sb = Sandbox::start().await;
    site(&sb, OWN).await;
    site(&sb, OTHER).await;
    let mut tokens = Vec::new();
    for role in ROLES {
        tokens.push((role, sb.token(role_pb(role), &[OWN]).await));
    }
    let set = raw::descriptors();
    let mut failures = Vec::new();
    let mut site_checked = 0;
    let rpcs = raw::rpcs();
    assert!(rpcs.len() > 50, "{} rpcs", rpcs.len());
    for rpc in &rpcs {
        let body = |site: &str| match rpc.method.as_str() {
            // A session is joined with a hello naming an inspection of the site.
            "Join" => pb::JoinRequest {
                message: Some(pb::join_request::Message::Hello(sim_tests::session::hello(
                    &format!("sites/{site}/inspections/i"),
                    pb::ParticipantKind::Observer,
                    "d",
                    "f",
                    "",
                ))),
            }
            .encode_to_vec(),
            _ => raw::request_in_site(&set, &rpc.method, &rpc.input, site, 1),
        };
        let (own, other) = (body(OWN), body(OTHER));
        let names_a_site = own != other;
        let every_site = policy::rule_of(&rpc.service, &rpc.method).sites == policy::Sites::All;
        for (role, token) in &tokens {
            let allowed = policy::allows(*role, &rpc.service, &rpc.method);
            for (site, body) in [(OWN, &own), (OTHER, &other)] {
                let o = raw::call(
                    &sb.channel,
                    Some(token),
                    &rpc.service,
                    &rpc.method,
                    vec![Bytes::from(body.clone())],
                    Duration::from_secs(10),
                )
                .await;
                let ok = if !allowed {
                    role_denied(&o)
                } else if every_site {
                    // The tokens are of one site: refused by the site rule.
                    o.code == Code::PermissionDenied && !role_denied(&o)
                } else if site == OWN {
                    !matches!(o.code, Code::PermissionDenied | Code::Unauthenticated | Code::DeadlineExceeded)
                } else if names_a_site {
                    site_checked += 1;
                    // Refused by the site rule, or by validation before any
                    // stored data was touched; never served.
                    matches!(o.code, Code::PermissionDenied | Code::InvalidArgument) && !role_denied(&o)
                } else {
                    !role_denied(&o)
                };
                if !ok {
                    failures.push(format!(
                        "{}/{} as {} on {site}: allowed={allowed} got {:?} {:?}",
                        rpc.service,
                        rpc.method,
                        role.as_str(),
                        o.code,
                        o.message
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} cells differ from the policy:\n{}", failures.len(), failures.join("\n"));
    assert!(site_checked > 150, "too few requests named a site: {site_checked}");
    sb.stop().await;
}

#[tokio::test]
async fn an_admin_of_one_site_neither_reads_another_nor_mints_tokens_for_it() {
    let sb = Sandbox::start().await;
    site(&sb, OWN).await;
    site(&sb, OTHER).await;
    let admin = sb.token(pb::Role::Admin, &[OWN]).await;
    let mut ms = sb.map_store();
    ms.get_site(authed(&admin, pb::GetSiteRequest { name: format!("sites/{OWN}") })).await.unwrap();
    let err = ms.get_site(authed(&admin, pb::GetSiteRequest { name: format!("sites/{OTHER}") })).await.unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    let listed = ms.list_sites(authed(&admin, pb::ListSitesRequest::default())).await.unwrap().into_inner();
    assert_eq!(listed.sites.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), [format!("sites/{OWN}")]);
    let mint = |sites: &[&str]| pb::CreateTokenRequest {
        token: Some(pb::Token {
            role: pb::Role::Inspector as i32,
            sites: sites.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }),
    };
    sb.admin().create_token(authed(&admin, mint(&[OWN]))).await.unwrap();
    for sites in [&[OTHER][..], &["*"][..]] {
        let err = sb.admin().create_token(authed(&admin, mint(sites))).await.unwrap_err();
        assert_eq!(err.code(), Code::PermissionDenied, "{sites:?}: {err:?}");
    }
    let err = sb.admin().list_tokens(authed(&admin, pb::ListTokensRequest::default())).await.unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    sb.stop().await;
}
