//! Database, resources and token of `sim-bench session`.

use anyhow::Context as _;
use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_client::AdminServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

/// Creates an empty database `sim_bench_<random>`; returns its URL and name.
pub async fn fresh_database(admin: &str) -> anyhow::Result<(String, String)> {
    let name = format!("sim_bench_{}", uuid::Uuid::new_v4().simple());
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(admin)
        .await
        .with_context(|| format!("cannot connect to {admin}"))?;
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await?;
    let (base, _) =
        admin.rsplit_once('/').ok_or_else(|| anyhow::anyhow!("admin URL {admin:?} has no database part"))?;
    Ok((format!("{base}/{name}"), name))
}

/// Best effort: drops the benchmark database.
pub async fn drop_database(admin: &str, name: &str) {
    let sql = format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)");
    let res = match <sqlx::PgConnection as sqlx::Connection>::connect(admin).await {
        Ok(mut conn) => sqlx::query(sqlx::AssertSqlSafe(sql)).execute(&mut conn).await.map(|_| ()),
        Err(e) => Err(e),
    };
    if let Err(e) = res {
        eprintln!("could not drop database {name}: {e}");
    }
}

/// A request carrying `authorization: Bearer <token>`.
pub fn authed<T>(token: &str, msg: T) -> anyhow::Result<Request<T>> {
    let mut r = Request::new(msg);
    r.metadata_mut().insert("authorization", MetadataValue::try_from(format!("Bearer {token}"))?);
    Ok(r)
}

fn site(s: usize) -> String {
    format!("bench-{s}")
}

pub fn inspection(s: usize) -> String {
    format!("sites/{}/inspections/live", site(s))
}

pub fn alignment(s: usize, q: usize) -> String {
    format!("sites/{}/alignments/q{q}", site(s))
}

/// Site, structure, map (frame m_r), inspection, alignments m_q1/m_q2 -> m_r.
pub async fn session(ch: &Channel, boot: &str, s: usize) -> anyhow::Result<()> {
    let mut ms = MapStoreServiceClient::new(ch.clone());
    let parent = format!("sites/{}", site(s));
    let site_msg = pb::Site { display_name: site(s), ..Default::default() };
    ms.create_site(authed(
        boot,
        pb::CreateSiteRequest { site: Some(site_msg), site_id: site(s), request_id: String::new() },
    )?)
    .await?;
    let structure =
        pb::Structure { display_name: "bridge".into(), structure_type: "bridge".into(), ..Default::default() };
    ms.create_structure(authed(
        boot,
        pb::CreateStructureRequest {
            parent: parent.clone(),
            structure: Some(structure),
            structure_id: "bridge".into(),
            request_id: String::new(),
        },
    )?)
    .await?;
    let map = pb::Map {
        display_name: "slam".into(),
        kind: pb::MapKind::PointCloud as i32,
        frame: "m_r".into(),
        ..Default::default()
    };
    ms.create_map(authed(
        boot,
        pb::CreateMapRequest {
            parent: parent.clone(),
            map: Some(map),
            map_id: "main".into(),
            request_id: String::new(),
        },
    )?)
    .await?;
    let inspection = pb::Inspection {
        structure: format!("{parent}/structures/bridge"),
        map: format!("{parent}/maps/main"),
        display_name: "live".into(),
        ..Default::default()
    };
    ms.create_inspection(authed(
        boot,
        pb::CreateInspectionRequest {
            parent: parent.clone(),
            inspection: Some(inspection),
            inspection_id: "live".into(),
            request_id: String::new(),
        },
    )?)
    .await?;
    for q in 1..=2usize {
        let iso = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(q as f64, -0.5 * q as f64, 0.2),
            nalgebra::Vector3::new(0.1, 0.3 * q as f64, 0.05),
        );
        let a = pb::Alignment {
            map: format!("{parent}/maps/main"),
            device_id: format!("q{q}"),
            transform: Some(convert::rigid_to_pb(&format!("m_q{q}"), "m_r", &iso)),
            inlier_count: 100,
            ..Default::default()
        };
        ms.create_alignment(authed(
            boot,
            pb::CreateAlignmentRequest {
                parent: parent.clone(),
                alignment: Some(a),
                alignment_id: format!("q{q}"),
                request_id: String::new(),
            },
        )?)
        .await?;
    }
    Ok(())
}

/// One inspector token for every benchmark site.
pub async fn token(ch: &Channel, boot: &str, sessions: usize) -> anyhow::Result<String> {
    let token = pb::Token {
        display_name: "sim-bench".into(),
        role: pb::Role::Inspector as i32,
        sites: (0..sessions).map(site).collect(),
        ..Default::default()
    };
    let resp = AdminServiceClient::new(ch.clone())
        .create_token(authed(boot, pb::CreateTokenRequest { token: Some(token) })?)
        .await?;
    Ok(resp.into_inner().secret)
}
