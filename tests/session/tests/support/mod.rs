//! Test harness: the real map store (`sim_map_store` on port 0 against a fresh
//! PostgreSQL database), session servers on port 0, and clients that sign their
//! principal like the gateway does (`sim_client::Sign`).
#![allow(dead_code)]

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Point3, Vector3};
use sim_client::Sign;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_kit::{CancellationToken, ServeOptions};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use sim_proto::v1::session_service_client::SessionServiceClient;
use sim_store::testing::TestDb;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Status, Streaming};

pub const SECRET: &[u8] = b"session-test-secret";
pub const SITE: &str = "s1";
pub const MAP: &str = "sites/s1/maps/m1";

pub fn inspection(id: &str) -> String {
    format!("sites/{SITE}/inspections/{id}")
}

/// Alignments of the test: T_{m_1}^{m_r}, T_{m_2}^{m_r}, T_{odom}^{m_r}.
pub fn a1() -> Isometry3<f64> {
    Isometry3::new(Vector3::new(10.0, -4.0, 0.3), Vector3::new(0.02, -0.01, 0.9))
}
pub fn a2() -> Isometry3<f64> {
    Isometry3::new(Vector3::new(-3.5, 7.25, 1.1), Vector3::new(-0.05, 0.03, -2.4))
}
pub fn a_robot() -> Isometry3<f64> {
    Isometry3::new(Vector3::new(1.0, 2.0, 0.0), Vector3::z() * 0.6)
}

pub fn principal(sites: &[&str]) -> Principal {
    Principal {
        subject: "tokens/t1".into(),
        role: Role::Inspector,
        sites: sites.iter().map(|s| s.to_string()).collect(),
        issued_at: 0,
    }
}

/// A map store client acting as an admin (seeding and reading back).
pub type Store = MapStoreServiceClient<InterceptedService<Channel, Sign>>;

pub struct Harness {
    pub store_url: String,
    admin: Store,
    shutdown: CancellationToken,
    db: Option<TestDb>,
}

impl Harness {
    /// Starts the real map store on a fresh database seeded with site s1,
    /// structure bridge, map m1 (frame m_r), inspections i1..i8 of that map,
    /// alignments a1 (m_1), a2 (m_2), robot (odom) into m_r, and one panorama.
    pub async fn start() -> Harness {
        let db = TestDb::create().await.expect("test database (is PostgreSQL+PostGIS running? SIM_TEST_ADMIN_URL)");
        let server =
            sim_map_store::build_with_store(db.store.clone(), Verifier::new(SECRET.to_vec()), ServeOptions::default());
        let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
        let shutdown = CancellationToken::new();
        tokio::spawn(server.serve(listener, shutdown.clone()));
        let store_url = format!("http://{addr}");
        let channel = Channel::from_shared(store_url.clone()).expect("url").connect().await.expect("connect");
        let admin_principal =
            Principal { subject: "tokens/admin".into(), role: Role::Admin, sites: vec!["*".into()], issued_at: 0 };
        let admin = MapStoreServiceClient::with_interceptor(channel, Sign::new(admin_principal, SECRET));
        let h = Harness { store_url, admin, shutdown, db: Some(db) };
        h.seed().await;
        h
    }

    async fn seed(&self) {
        let mut s = self.store();
        let parent = format!("sites/{SITE}");
        let site = pb::Site { display_name: SITE.into(), ..Default::default() };
        s.create_site(pb::CreateSiteRequest { site: Some(site), site_id: SITE.into(), request_id: String::new() })
            .await
            .expect("site");
        let structure =
            pb::Structure { display_name: "bridge".into(), structure_type: "bridge".into(), ..Default::default() };
        s.create_structure(pb::CreateStructureRequest {
            parent: parent.clone(),
            structure: Some(structure),
            structure_id: "bridge".into(),
            request_id: String::new(),
        })
        .await
        .expect("structure");
        let map = pb::Map {
            display_name: "m1".into(),
            kind: pb::MapKind::PointCloud as i32,
            frame: "m_r".into(),
            ..Default::default()
        };
        s.create_map(pb::CreateMapRequest {
            parent: parent.clone(),
            map: Some(map),
            map_id: "m1".into(),
            request_id: String::new(),
        })
        .await
        .expect("map");
        for id in ["i1", "i2", "i3", "i4", "i5", "i6", "i7", "i8"] {
            self.create_inspection(id).await;
        }
        for (id, from, iso) in [("a1", "m_1", a1()), ("a2", "m_2", a2()), ("robot", "odom", a_robot())] {
            self.create_alignment(id, from, &iso).await;
        }
        let pano = Isometry3::new(Vector3::new(5.0, 5.0, 1.5), Vector3::z() * 0.3);
        let p = pb::Panorama {
            pose: Some(rigid("pano", "m_r", &pano)),
            camera: Some(pb::EquirectangularIntrinsics { width: 2048, height: 1024 }),
            ..Default::default()
        };
        s.create_panorama(pb::CreatePanoramaRequest {
            parent: MAP.into(),
            panorama: Some(p),
            panorama_id: "p1".into(),
            request_id: String::new(),
        })
        .await
        .expect("panorama");
    }

    /// An admin client of the map store.
    pub fn store(&self) -> Store {
        self.admin.clone()
    }

    /// Creates inspection `id` of map m1.
    pub async fn create_inspection(&self, id: &str) {
        let i = pb::Inspection {
            structure: format!("sites/{SITE}/structures/bridge"),
            map: MAP.into(),
            display_name: id.into(),
            ..Default::default()
        };
        self.store()
            .create_inspection(pb::CreateInspectionRequest {
                parent: format!("sites/{SITE}"),
                inspection: Some(i),
                inspection_id: id.into(),
                request_id: String::new(),
            })
            .await
            .expect("inspection");
    }

    /// Creates alignment `id`: T_{from}^{m_r} = `iso`, to map m1.
    pub async fn create_alignment(&self, id: &str, from: &str, iso: &Isometry3<f64>) {
        let a = pb::Alignment {
            map: MAP.into(),
            device_id: id.into(),
            transform: Some(rigid(from, "m_r", iso)),
            inlier_count: 100,
            ..Default::default()
        };
        self.store()
            .create_alignment(pb::CreateAlignmentRequest {
                parent: format!("sites/{SITE}"),
                alignment: Some(a),
                alignment_id: id.into(),
                request_id: String::new(),
            })
            .await
            .expect("alignment");
    }

    /// The annotations stored for inspection `id` (in m_r).
    pub async fn annotations(&self, id: &str) -> Vec<pb::Annotation> {
        let req = pb::ListAnnotationsRequest { parent: inspection(id), page_size: 1000, ..Default::default() };
        self.store().list_annotations(req).await.expect("list annotations").into_inner().annotations
    }

    pub fn config(&self) -> sim_session::Config {
        sim_session::Config { map_store_url: self.store_url.clone(), ..Default::default() }
    }

    /// Starts a session server with the in-process bus `bus`.
    pub async fn session(
        &self,
        config: sim_session::Config,
        bus: Arc<dyn sim_session::bus::Bus>,
    ) -> (String, Arc<sim_session::Stats>) {
        let built = sim_session::build_with_bus(&config, Verifier::new(SECRET.to_vec()), bus).expect("build");
        let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
        tokio::spawn(built.server.serve(listener, self.shutdown.clone()));
        (format!("http://{addr}"), built.stats)
    }

    /// Stops the servers and drops the database.
    pub async fn stop(mut self) {
        self.shutdown.cancel();
        if let Some(db) = self.db.take() {
            db.drop_db().await.expect("drop the test database");
        }
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        self.shutdown.cancel();
    }
}

pub fn hello(insp: &str, kind: pb::ParticipantKind, device: &str, frame: &str, alignment: &str) -> pb::Hello {
    pb::Hello {
        inspection: inspection(insp),
        kind: kind as i32,
        device_id: device.into(),
        display_name: device.into(),
        local_frame: frame.into(),
        alignment: if alignment.is_empty() { String::new() } else { format!("sites/{SITE}/alignments/{alignment}") },
        resume_after_seq: 0,
    }
}

/// One participant's stream.
pub struct Client {
    pub tx: mpsc::Sender<pb::JoinRequest>,
    pub rx: Streaming<pb::JoinResponse>,
}

pub async fn connect(url: &str, p: Option<Principal>) -> Result<Client, Status> {
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .map_err(|e| Status::unavailable(e.to_string()))?;
    let mut client = SessionServiceClient::with_interceptor(channel, Sign::maybe(p, SECRET));
    let (tx, rx) = mpsc::channel(4096);
    let resp = client.join(ReceiverStream::new(rx)).await?;
    Ok(Client { tx, rx: resp.into_inner() })
}

impl Client {
    pub async fn join(url: &str, h: pb::Hello) -> (Client, pb::Snapshot, u64) {
        // A robot joins with a robot's token (the policy checks the role).
        let mut p = principal(&[SITE]);
        if h.kind == pb::ParticipantKind::Robot as i32 {
            p.role = Role::Robot;
        }
        let mut c = connect(url, Some(p)).await.expect("join");
        c.send(In::Hello(h)).await;
        let r = c.next().await;
        match r.message {
            Some(Out::Snapshot(s)) => (c, s, r.seq),
            other => panic!("expected a snapshot first, got {other:?}"),
        }
    }

    pub async fn send(&self, m: In) {
        self.tx.send(pb::JoinRequest { message: Some(m) }).await.expect("send");
    }

    pub async fn next(&mut self) -> pb::JoinResponse {
        match tokio::time::timeout(Duration::from_secs(10), self.rx.message()).await {
            Ok(Ok(Some(r))) => r,
            other => panic!("no message: {other:?}"),
        }
    }

    /// The next message that is not a pose (poses are coalesced and arrive at any time).
    pub async fn next_event(&mut self) -> pb::JoinResponse {
        loop {
            let r = self.next().await;
            if !matches!(r.message, Some(Out::Poses(_))) {
                return r;
            }
        }
    }

    /// Every non-pose message arriving within `window`.
    pub async fn drain_events(&mut self, window: Duration) -> Vec<pb::JoinResponse> {
        let mut out = Vec::new();
        while let Ok(Ok(Some(r))) = tokio::time::timeout(window, self.rx.message()).await {
            if !matches!(r.message, Some(Out::Poses(_))) {
                out.push(r);
            }
        }
        out
    }

    pub async fn error(&mut self) -> pb::SessionError {
        match self.next_event().await.message {
            Some(Out::Error(e)) => e,
            other => panic!("expected an error, got {other:?}"),
        }
    }
}

pub fn rigid(from: &str, to: &str, iso: &Isometry3<f64>) -> pb::RigidTransform {
    sim_kit::convert::rigid_to_pb(from, to, iso)
}

pub fn iso_of(t: &pb::RigidTransform) -> Isometry3<f64> {
    sim_kit::convert::rigid("t", Some(t)).expect("valid transform").iso
}

pub fn vec3(p: &pb::Vector3) -> Point3<f64> {
    Point3::new(p.x, p.y, p.z)
}

pub fn point_annotation(p: Point3<f64>, notes: &str) -> pb::Annotation {
    pb::Annotation {
        defect_type: pb::DefectType::Spalling as i32,
        geometry: Some(pb::annotation::Geometry::Point(sim_kit::convert::point3_to_pb(&p))),
        notes: notes.into(),
        ..Default::default()
    }
}

pub fn create_op(op: &str, a: pb::Annotation) -> In {
    In::Annotation(pb::AnnotationOperation {
        operation_id: op.into(),
        operation: Some(pb::annotation_operation::Operation::Create(pb::AnnotationCreate {
            annotation_id: String::new(),
            annotation: Some(a),
        })),
    })
}

pub fn point_of(a: &pb::Annotation) -> Point3<f64> {
    match &a.geometry {
        Some(pb::annotation::Geometry::Point(p)) => vec3(p),
        other => panic!("not a point: {other:?}"),
    }
}
