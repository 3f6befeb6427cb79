//! Test support for the end-to-end suite: a fresh database per test run and
//! the whole stack on port 0 (after Quickwit's `cluster_sandbox.rs`).

#![allow(clippy::unwrap_used, missing_debug_implementations)]

pub mod images;
pub mod internal;
pub mod raw;
pub mod session;

use clap::Parser;
use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_client::AdminServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

/// Admin URL used to create per-run databases.
pub fn admin_url() -> String {
    std::env::var(sim_kit::env::TEST_ADMIN_URL).unwrap_or_else(|_| "postgres://sim:sim@127.0.0.1:5432/postgres".into())
}

/// Creates an empty database `sim_e2e_<random>` and returns its URL.
pub async fn fresh_database() -> String {
    let admin = admin_url();
    let name = format!("sim_e2e_{}", uuid::Uuid::new_v4().simple());
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(&admin)
        .await
        .unwrap_or_else(|e| panic!("cannot connect to {admin} (run scripts/test to set up PostgreSQL): {e}"));
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await.unwrap();
    let (base, _) = admin.rsplit_once('/').unwrap();
    format!("{base}/{name}")
}

pub const BOOTSTRAP: &str = "test-bootstrap-token";

/// A running stack plus a channel to its gateway.
pub struct Sandbox {
    pub stack: sim::Stack,
    pub channel: Channel,
    pub objects: std::path::PathBuf,
    /// The sandbox's own database (to act as another replica would).
    pub database_url: String,
}

/// Both ways the all-in-one gateway reaches its backends (`--backend-calls`):
/// tests of the gateway's behaviour run under each.
pub const BACKEND_CALLS: [&str; 2] = ["in-process", "grpc"];

impl Sandbox {
    /// Starts all services on port 0 against a fresh database.
    pub async fn start() -> Sandbox {
        Self::start_with(&[]).await
    }

    /// Like [`Sandbox::start`] with extra `sim` CLI flags (e.g. limits).
    pub async fn start_with(flags: &[&str]) -> Sandbox {
        let db = fresh_database().await;
        let database_url = db.clone();
        let objects = std::env::temp_dir().join(format!("sim-objects-{}", uuid::Uuid::new_v4().simple()));
        let mut argv = vec![
            "sim".to_string(),
            "--listen".into(),
            "127.0.0.1:0".into(),
            "--database-url".into(),
            db,
            "--database-max-connections".into(),
            "4".into(),
            "--object-store".into(),
            objects.display().to_string(),
            "--bootstrap-token".into(),
            BOOTSTRAP.into(),
            "--log".into(),
            "warn".into(),
            // Each sandbox is its own deployment: sessions must not meet other
            // tests' (or earlier runs') sessions of the same ids on a shared
            // JetStream, so the stack uses the in-process bus.
            "--nats-url=".into(),
        ];
        argv.extend(flags.iter().map(|s| s.to_string()));
        let config = sim::Config::parse_from(argv);
        let stack = sim::Stack::start(&config).await.unwrap();
        let channel = Channel::from_shared(format!("http://{}", stack.gateway_addr)).unwrap().connect().await.unwrap();
        Sandbox { stack, channel, objects, database_url }
    }

    pub fn map_store(&self) -> MapStoreServiceClient<Channel> {
        MapStoreServiceClient::new(self.channel.clone())
    }

    pub fn admin(&self) -> AdminServiceClient<Channel> {
        AdminServiceClient::new(self.channel.clone())
    }

    /// Mints a real token through the AdminService.
    pub async fn token(&self, role: pb::Role, sites: &[&str]) -> String {
        let resp = self
            .admin()
            .create_token(authed(
                BOOTSTRAP,
                pb::CreateTokenRequest {
                    token: Some(pb::Token {
                        display_name: format!("{role:?}"),
                        role: role as i32,
                        sites: sites.iter().map(|s| s.to_string()).collect(),
                        ..Default::default()
                    }),
                },
            ))
            .await
            .unwrap();
        resp.into_inner().secret
    }

    pub async fn stop(self) {
        self.stack.stop().await;
        let _ = std::fs::remove_dir_all(&self.objects);
    }
}

/// A request carrying `authorization: Bearer <token>`.
pub fn authed<T>(token: &str, msg: T) -> Request<T> {
    let mut r = Request::new(msg);
    r.metadata_mut().insert("authorization", MetadataValue::try_from(format!("Bearer {token}")).unwrap());
    r
}

pub fn v(x: f64, y: f64, z: f64) -> pb::Vector3 {
    pb::Vector3 { x, y, z }
}

/// Creates site `id` (admin).
pub async fn site(sb: &Sandbox, id: &str) -> pb::Site {
    sb.map_store()
        .create_site(authed(
            BOOTSTRAP,
            pb::CreateSiteRequest {
                site: Some(pb::Site { display_name: id.into(), ..Default::default() }),
                site_id: id.into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner()
}

/// A square boundary of side `s` at `(x, 0, z)` in frame `m_r`.
pub fn square(x: f64, z: f64, s: f64) -> pb::annotation::Geometry {
    pb::annotation::Geometry::Boundary(pb::Polygon3 {
        frame: "m_r".into(),
        exterior: Some(pb::Ring3 {
            points: vec![v(x, 0.0, z), v(x + s, 0.0, z), v(x + s, 0.0, z + s), v(x, 0.0, z + s)],
        }),
        holes: vec![],
    })
}
