//! Test harness: an in-memory map store, session servers on port 0, and
//! clients that sign their principal through a tonic interceptor like the gateway.
#![allow(dead_code)]

pub mod memory_map_store;

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Point3, Vector3};
use sim_kit::CancellationToken;
use sim_kit::principal::{PRINCIPAL_HEADER, Principal, Role, SIGNATURE_HEADER, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::map_store_service_server::MapStoreServiceServer;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tokio::sync::mpsc;
use tokio_stream::wrappers::{ReceiverStream, TcpListenerStream};
use tonic::service::Interceptor;
use tonic::{Request, Status, Streaming};

use memory_map_store::MemoryMapStore;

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

/// Signs the principal into every call, as the gateway does.
#[derive(Clone)]
pub struct Sign(pub Option<Principal>);

impl Interceptor for Sign {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(p) = &self.0 {
            let mut h = http::HeaderMap::new();
            p.sign_into(SECRET, &mut h);
            for key in [PRINCIPAL_HEADER, SIGNATURE_HEADER] {
                let v = h.get(key).and_then(|v| v.to_str().ok()).unwrap_or_default();
                req.metadata_mut().insert(key, v.parse().map_err(|_| Status::internal("header"))?);
            }
        }
        Ok(req)
    }
}

pub struct Harness {
    pub store: MemoryMapStore,
    pub store_url: String,
    pub shutdown: CancellationToken,
}

impl Harness {
    /// Starts the in-memory map store seeded with site s1, map m1 (frame m_r),
    /// inspections i1..i3, alignments a1, a2, robot, and one panorama.
    pub async fn start() -> Harness {
        let store = MemoryMapStore::new(Verifier::new(SECRET.to_vec()));
        for id in ["i1", "i2", "i3", "i4", "i5", "i6", "i7", "i8"] {
            store.put_inspection(pb::Inspection { name: inspection(id), map: MAP.into(), ..Default::default() });
        }
        store.put_map(pb::Map { name: MAP.into(), frame: "m_r".into(), ..Default::default() });
        for (id, from, iso) in [("a1", "m_1", a1()), ("a2", "m_2", a2()), ("robot", "odom", a_robot())] {
            store.put_alignment(pb::Alignment {
                name: format!("sites/{SITE}/alignments/{id}"),
                map: MAP.into(),
                transform: Some(sim_kit::convert::rigid_to_pb(from, "m_r", &iso)),
                ..Default::default()
            });
        }
        let pano = Isometry3::new(Vector3::new(5.0, 5.0, 1.5), Vector3::z() * 0.3);
        store.put_panorama(pb::Panorama {
            name: format!("{MAP}/panoramas/p1"),
            pose: Some(sim_kit::convert::rigid_to_pb("pano", "m_r", &pano)),
            ..Default::default()
        });
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        let shutdown = CancellationToken::new();
        let svc = MapStoreServiceServer::new(store.clone());
        let stop = shutdown.clone();
        tokio::spawn(async move {
            let _ = tonic::transport::Server::builder()
                .add_service(svc)
                .serve_with_incoming_shutdown(TcpListenerStream::new(listener), async move { stop.cancelled().await })
                .await;
        });
        Harness { store, store_url: format!("http://{addr}"), shutdown }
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
        self.serve(built).await
    }

    pub async fn serve(&self, built: sim_session::Built) -> (String, Arc<sim_session::Stats>) {
        let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
        let shutdown = self.shutdown.clone();
        tokio::spawn(built.server.serve(listener, shutdown));
        (format!("http://{addr}"), built.stats)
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
    let mut client = SessionServiceClient::with_interceptor(channel, Sign(p));
    let (tx, rx) = mpsc::channel(4096);
    let resp = client.join(ReceiverStream::new(rx)).await?;
    Ok(Client { tx, rx: resp.into_inner() })
}

impl Client {
    pub async fn join(url: &str, h: pb::Hello) -> (Client, pb::Snapshot, u64) {
        let mut c = connect(url, Some(principal(&[SITE]))).await.expect("join");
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
