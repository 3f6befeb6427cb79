//! Test harness: a fresh database, the map store server on port 0, and clients
//! that sign a principal like the gateway does.
#![allow(dead_code)]

use std::net::SocketAddr;

use sim_client::Sign;
use sim_kit::principal::Verifier;
use sim_kit::{CancellationToken, Principal, Role, ServeOptions};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use sim_store::testing::TestDb;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

pub const SECRET: &[u8] = b"test-internal-secret";

pub type Client = MapStoreServiceClient<InterceptedService<Channel, Sign>>;

pub struct Harness {
    pub db: Option<TestDb>,
    pub addr: SocketAddr,
    shutdown: CancellationToken,
    channel: Channel,
}

impl Harness {
    pub async fn start() -> Harness {
        let db = TestDb::create().await.expect("test database (is PostgreSQL+PostGIS running?)");
        let server =
            sim_map_store::build_with_store(db.store.clone(), Verifier::new(SECRET.to_vec()), ServeOptions::default());
        let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
        let shutdown = CancellationToken::new();
        let token = shutdown.clone();
        tokio::spawn(async move {
            let _ = server.serve(listener, token).await;
        });
        let channel = Channel::from_shared(format!("http://{addr}")).expect("uri").connect().await.expect("connect");
        Harness { db: Some(db), addr, shutdown, channel }
    }

    pub fn client_as(&self, principal: Option<Principal>) -> Client {
        MapStoreServiceClient::with_interceptor(self.channel.clone(), Sign::maybe(principal, SECRET))
            .max_decoding_message_size(64 * 1024 * 1024)
    }

    /// An admin client.
    pub fn admin(&self) -> Client {
        self.client_as(Some(principal(Role::Admin, &["*"])))
    }

    pub async fn stop(mut self) {
        self.shutdown.cancel();
        if let Some(db) = self.db.take() {
            db.drop_db().await.expect("drop test db");
        }
    }
}

pub fn principal(role: Role, sites: &[&str]) -> Principal {
    Principal {
        subject: format!("tokens/test-{}", role.as_str()),
        role,
        sites: sites.iter().map(|s| s.to_string()).collect(),
        issued_at: 0,
    }
}

pub fn v3(x: f64, y: f64, z: f64) -> pb::Vector3 {
    pb::Vector3 { x, y, z }
}

pub fn pose(from: &str, to: &str, t: [f64; 3]) -> pb::RigidTransform {
    pb::RigidTransform {
        from_frame: from.into(),
        to_frame: to.into(),
        rotation: Some(pb::Quaternion { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }),
        translation: Some(v3(t[0], t[1], t[2])),
    }
}

pub fn code<T: std::fmt::Debug>(r: Result<tonic::Response<T>, tonic::Status>) -> tonic::Code {
    match r {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(s) => s.code(),
    }
}

pub async fn site(c: &mut Client, id: &str) -> pb::Site {
    c.create_site(pb::CreateSiteRequest {
        site: Some(pb::Site { display_name: id.into(), ..Default::default() }),
        site_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("create site")
    .into_inner()
}

pub async fn map(c: &mut Client, site: &str, id: &str) -> pb::Map {
    c.create_map(pb::CreateMapRequest {
        parent: format!("sites/{site}"),
        map: Some(pb::Map { frame: "m_r".into(), kind: pb::MapKind::PointCloud as i32, ..Default::default() }),
        map_id: id.into(),
        request_id: String::new(),
    })
    .await
    .expect("create map")
    .into_inner()
}
