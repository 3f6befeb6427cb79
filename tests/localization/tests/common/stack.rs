//! The localization service and the real map store on a fresh PostgreSQL
//! database, both on real gRPC servers bound to port 0, called with a signed
//! admin principal (what the gateway would forward).

use sim_client::Sign;
use sim_kit::CancellationToken;
use sim_kit::principal::{Principal, Role, Verifier, random_secret};
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_client::LocalizationServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

pub struct Stack {
    pub loc: LocalizationServiceClient<InterceptedService<Channel, Sign>>,
    pub store: MapStoreServiceClient<InterceptedService<Channel, Sign>>,
    /// `sites/s1/maps/m1`.
    pub map: String,
    stop: CancellationToken,
    db: sim_store::testing::TestDb,
}

async fn channel(addr: std::net::SocketAddr) -> Channel {
    Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap()
}

impl Stack {
    /// Map store + localization (pixel budget `max_pixels`), site `s1`, map `m1`.
    pub async fn start(max_pixels: u64) -> Stack {
        let db = sim_store::testing::TestDb::create().await.expect("PostgreSQL test database (set SIM_TEST_ADMIN_URL)");
        let secret = random_secret();
        let verifier = Verifier::new(secret.clone());
        let stop = CancellationToken::new();
        let (ms_l, ms_a) = sim_kit::server::bind("127.0.0.1:0").await.unwrap();
        let ms = sim_map_store::build_with_store(db.store.clone(), verifier.clone(), sim_kit::ServeOptions::default());
        tokio::spawn(ms.serve(ms_l, stop.clone()));
        let cfg = sim_localization::Config {
            map_store_url: format!("http://{ms_a}"),
            max_image_pixels: max_pixels,
            ..Default::default()
        };
        let (lo_l, lo_a) = sim_kit::server::bind("127.0.0.1:0").await.unwrap();
        tokio::spawn(sim_localization::build(&cfg, verifier).serve(lo_l, stop.clone()));
        let admin = Principal { subject: "tests".into(), role: Role::Admin, sites: vec!["*".into()], issued_at: 0 };
        let sign = Sign::new(admin, &secret);
        let store = MapStoreServiceClient::with_interceptor(channel(ms_a).await, sign.clone())
            .max_decoding_message_size(64 << 20);
        let loc = LocalizationServiceClient::with_interceptor(channel(lo_a).await, sign)
            .max_decoding_message_size(64 << 20)
            .max_encoding_message_size(64 << 20);
        let mut s = Stack { loc, store, map: String::new(), stop, db };
        let site = pb::Site { display_name: "s".into(), ..Default::default() };
        let req = pb::CreateSiteRequest { site: Some(site), site_id: "s1".into(), request_id: String::new() };
        s.store.create_site(req).await.unwrap();
        let map = pb::Map {
            display_name: "m".into(),
            kind: pb::MapKind::PointCloud as i32,
            frame: "m_r".into(),
            ..Default::default()
        };
        let req = pb::CreateMapRequest {
            parent: "sites/s1".into(),
            map: Some(map),
            map_id: "m1".into(),
            request_id: String::new(),
        };
        s.map = s.store.create_map(req).await.unwrap().into_inner().name;
        s
    }

    /// Stops the servers and drops the database.
    pub async fn finish(self) {
        self.stop.cancel();
        self.db.drop_db().await.unwrap();
    }
}
