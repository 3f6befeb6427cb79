//! Session participants for the end-to-end tests: join through the gateway
//! with a real token, wait for messages.

use std::time::Duration;

use nalgebra::Isometry3;
use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Response, Status, Streaming};

use crate::{Sandbox, authed};

/// How long [`Peer::until`] and the first message wait.
pub const WAIT: Duration = Duration::from_secs(20);

/// One joined participant: its outbound sender, inbound stream and snapshot.
#[derive(Debug)]
pub struct Peer {
    pub tx: mpsc::Sender<pb::JoinRequest>,
    pub rx: Streaming<pb::JoinResponse>,
    pub snapshot: pb::Snapshot,
}

impl Peer {
    pub async fn send(&self, m: In) {
        self.tx.send(pb::JoinRequest { message: Some(m) }).await.unwrap();
    }

    /// The first message `f` accepts, skipping others; panics on an in-stream
    /// error, the end of the stream or after [`WAIT`].
    pub async fn until<T>(&mut self, what: &str, mut f: impl FnMut(Out) -> Option<T>) -> T {
        let deadline = tokio::time::Instant::now() + WAIT;
        loop {
            let msg = tokio::time::timeout_at(deadline, self.rx.message())
                .await
                .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
                .unwrap_or_else(|e| panic!("stream failed waiting for {what}: {e}"))
                .unwrap_or_else(|| panic!("stream ended waiting for {what}"));
            if let Some(Out::Error(e)) = &msg.message {
                panic!("session error while waiting for {what}: {e:?}");
            }
            if let Some(t) = msg.message.and_then(&mut f) {
                return t;
            }
        }
    }
}

/// A `Hello` for `inspection` (`resume_after_seq` 0).
pub fn hello(inspection: &str, kind: pb::ParticipantKind, device: &str, frame: &str, alignment: &str) -> pb::Hello {
    pb::Hello {
        inspection: inspection.into(),
        kind: kind as i32,
        device_id: device.into(),
        display_name: device.into(),
        local_frame: frame.into(),
        alignment: alignment.into(),
        resume_after_seq: 0,
    }
}

/// An outbound stream that starts with `hello`.
pub fn outbound(h: pb::Hello) -> (mpsc::Sender<pb::JoinRequest>, ReceiverStream<pb::JoinRequest>) {
    let (tx, rx) = mpsc::channel(64);
    tx.try_send(pb::JoinRequest { message: Some(In::Hello(h)) }).unwrap();
    (tx, ReceiverStream::new(rx))
}

/// Waits for the snapshot; the status if the stream was refused.
pub async fn peer(
    tx: mpsc::Sender<pb::JoinRequest>,
    resp: Result<Response<Streaming<pb::JoinResponse>>, Status>,
) -> Result<Peer, Status> {
    let mut rx = resp?.into_inner();
    let first = tokio::time::timeout(WAIT, rx.message()).await.expect("no first message")?;
    match first.and_then(|m| m.message) {
        Some(Out::Snapshot(snapshot)) => Ok(Peer { tx, rx, snapshot }),
        other => panic!("expected a snapshot first, got {other:?}"),
    }
}

/// Joins through the gateway with a real token.
pub async fn join(sb: &Sandbox, token: &str, h: pb::Hello) -> Result<Peer, Status> {
    let (tx, out) = outbound(h);
    let resp = SessionServiceClient::new(sb.channel.clone()).join(authed(token, out)).await;
    peer(tx, resp).await
}

/// The isometry of a transform the service sent (valid by construction).
pub fn iso_of(t: &pb::RigidTransform) -> Isometry3<f64> {
    convert::rigid("t", Some(t)).unwrap().iso
}
