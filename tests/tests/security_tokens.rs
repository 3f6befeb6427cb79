//! Token lifecycle (issue 13, finding 3 and 9): tokens expire (default and
//! maximum lifetime), a revocation on any replica reaches new calls within
//! the token cache time and closes open streams with UNAUTHENTICATED, and
//! failed authentications are throttled per source address.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::session_service_client::SessionServiceClient;
use sim_tests::session::{hello, join, outbound};
use sim_tests::*;
use tonic::Code;

const SITE: &str = "t";

fn ts(t: chrono::DateTime<chrono::Utc>) -> prost_types::Timestamp {
    prost_types::Timestamp { seconds: t.timestamp(), nanos: t.timestamp_subsec_nanos() as i32 }
}

fn new_token(expire: Option<chrono::DateTime<chrono::Utc>>) -> pb::CreateTokenRequest {
    pb::CreateTokenRequest {
        token: Some(pb::Token {
            role: pb::Role::Inspector as i32,
            sites: vec![SITE.into()],
            expire_time: expire.map(ts),
            ..Default::default()
        }),
    }
}

async fn get_site(sb: &Sandbox, tok: &str) -> Result<pb::Site, tonic::Status> {
    sb.map_store()
        .get_site(authed(tok, pb::GetSiteRequest { name: format!("sites/{SITE}") }))
        .await
        .map(|r| r.into_inner())
}

#[tokio::test]
async fn tokens_expire_with_a_default_and_a_maximum_lifetime() {
    let day = 24 * 3600;
    let sb = Sandbox::start_with(&[
        "--token-default-ttl-secs",
        &(2 * day).to_string(),
        "--token-max-ttl-secs",
        &(10 * day).to_string(),
    ])
    .await;
    site(&sb, SITE).await;
    let now = chrono::Utc::now();
    // Default lifetime when none is asked for.
    let t = sb.admin().create_token(authed(BOOTSTRAP, new_token(None))).await.unwrap().into_inner();
    let exp = t.token.unwrap().expire_time.expect("an expire_time").seconds;
    assert!((exp - (now.timestamp() + 2 * day as i64)).abs() < 60, "{exp}");
    // Beyond the maximum, or in the past: INVALID_ARGUMENT naming the field.
    for bad in [now + chrono::Duration::days(11), now - chrono::Duration::seconds(5)] {
        let err = sb.admin().create_token(authed(BOOTSTRAP, new_token(Some(bad)))).await.unwrap_err();
        assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
        assert!(err.message().starts_with("token.expire_time"), "{err:?}");
    }
    // A token that expires works until then, and not after.
    let short = now + chrono::Duration::milliseconds(1500);
    let t = sb.admin().create_token(authed(BOOTSTRAP, new_token(Some(short)))).await.unwrap().into_inner();
    get_site(&sb, &t.secret).await.unwrap();
    let until = (short - chrono::Utc::now()).to_std().unwrap_or_default() + Duration::from_millis(200);
    tokio::time::sleep(until).await;
    let err = get_site(&sb, &t.secret).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated, "{err:?}");
    assert!(err.message().contains("expired"), "{err:?}");
    sb.stop().await;
}

/// A token deleted by another gateway replica (straight from the table, as
/// that replica's DeleteToken does) stops working here within the cache time.
#[tokio::test]
async fn a_revocation_on_another_replica_reaches_new_calls_within_the_cache_time() {
    let sb = Sandbox::start_with(&["--token-cache-ms", "300"]).await;
    let url = sb.database_url.clone();
    site(&sb, SITE).await;
    let t = sb.admin().create_token(authed(BOOTSTRAP, new_token(None))).await.unwrap().into_inner();
    get_site(&sb, &t.secret).await.unwrap();
    let id = t.token.unwrap().name.trim_start_matches("tokens/").to_string();
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(&url).await.unwrap();
    sqlx::query("DELETE FROM api_tokens WHERE id = $1").bind(&id).execute(&mut conn).await.unwrap();
    let start = Instant::now();
    loop {
        match get_site(&sb, &t.secret).await {
            Err(e) if e.code() == Code::Unauthenticated => break,
            other => assert!(start.elapsed() < Duration::from_secs(5), "still accepted: {other:?}"),
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    sb.stop().await;
}

/// Finding 3: a Join stream opened before DeleteToken kept sending poses; now
/// it is closed with UNAUTHENTICATED and the participant leaves the session.
#[tokio::test]
async fn open_streams_of_a_revoked_token_are_closed() {
    for mode in BACKEND_CALLS {
        closed(mode).await;
    }
}

async fn closed(mode: &str) {
    let sb = Sandbox::start_with(&["--token-cache-ms", "200", "--backend-calls", mode]).await;
    site(&sb, SITE).await;
    let mut ms = sb.map_store();
    let map = pb::Map {
        display_name: "m".into(),
        kind: pb::MapKind::PointCloud as i32,
        frame: "m_r".into(),
        ..Default::default()
    };
    ms.create_map(authed(
        BOOTSTRAP,
        pb::CreateMapRequest {
            parent: format!("sites/{SITE}"),
            map: Some(map),
            map_id: "main".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();
    let structure = pb::Structure { display_name: "b".into(), structure_type: "bridge".into(), ..Default::default() };
    ms.create_structure(authed(
        BOOTSTRAP,
        pb::CreateStructureRequest {
            parent: format!("sites/{SITE}"),
            structure: Some(structure),
            structure_id: "b".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();
    let insp = pb::Inspection {
        structure: format!("sites/{SITE}/structures/b"),
        map: format!("sites/{SITE}/maps/main"),
        display_name: "v".into(),
        ..Default::default()
    };
    let insp = ms
        .create_inspection(authed(
            BOOTSTRAP,
            pb::CreateInspectionRequest {
                parent: format!("sites/{SITE}"),
                inspection: Some(insp),
                inspection_id: "v".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    let mut watcher =
        join(&sb, BOOTSTRAP, hello(&insp.name, pb::ParticipantKind::Observer, "watcher", "w", "")).await.unwrap();
    let t = sb.admin().create_token(authed(BOOTSTRAP, new_token(None))).await.unwrap().into_inner();
    let (tx, out) = outbound(hello(&insp.name, pb::ParticipantKind::VrHeadset, "vr-1", "m_r", ""));
    let mut rx = SessionServiceClient::new(sb.channel.clone()).join(authed(&t.secret, out)).await.unwrap().into_inner();
    assert!(matches!(rx.message().await.unwrap().unwrap().message, Some(Out::Snapshot(_))));
    watcher
        .until("vr-1 joined", |m| matches!(m, Out::ParticipantJoined(p) if p.participant_id == "vr-1").then_some(()))
        .await;
    sb.admin().delete_token(authed(BOOTSTRAP, pb::DeleteTokenRequest { name: t.token.unwrap().name })).await.unwrap();
    // The stream ends with UNAUTHENTICATED (poses keep being sent meanwhile).
    let sender = tokio::spawn(async move {
        while tx.send(pb::JoinRequest { message: Some(In::Pose(pb::PoseSample::default())) }).await.is_ok() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let end = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match rx.message().await {
                Ok(Some(_)) => continue,
                Ok(None) => return Code::Ok,
                Err(s) => return s.code(),
            }
        }
    })
    .await
    .expect("the stream must be closed");
    assert_eq!(end, Code::Unauthenticated);
    watcher
        .until("vr-1 left", |m| matches!(m, Out::ParticipantLeft(p) if p.participant_id == "vr-1").then_some(()))
        .await;
    sender.abort();
    drop(watcher);
    sb.stop().await;
}

/// Finding 9: wrong tokens were tried at ~1,000/s unthrottled.
#[tokio::test]
async fn failed_authentications_are_throttled_with_retry_information() {
    let sb = Sandbox::start_with(&["--auth-failures-per-minute", "5"]).await;
    site(&sb, SITE).await;
    for _ in 0..5 {
        assert_eq!(get_site(&sb, "wrong").await.unwrap_err().code(), Code::Unauthenticated);
    }
    let err = get_site(&sb, "wrong").await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{err:?}");
    let pushback: u64 = err.metadata().get("grpc-retry-pushback-ms").unwrap().to_str().unwrap().parse().unwrap();
    assert!(pushback > 0 && pushback <= 60_000, "{pushback}");
    // The AdminService is throttled the same way.
    let err = sb.admin().who_am_i(authed("wrong", pb::WhoAmIRequest {})).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{err:?}");
    sb.stop().await;
}
