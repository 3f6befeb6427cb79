//! One participant's stream: reads its messages in order, answers errors on
//! the stream, and leaves the session when the stream ends.

use std::sync::Arc;

use sim_kit::convert;
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use tokio::sync::mpsc;
use tonic::{Status, Streaming};
use tracing::Instrument as _;

use crate::bus::BusEvent;
use crate::frames::{self, Frame};
use crate::hub::Hub;
use crate::outbox::Outbox;
use crate::session::{Member, Session};
use crate::{Error, ops, validate};

/// A participant that has joined.
#[derive(Debug, Clone)]
pub struct Joined {
    pub session: Arc<Session>,
    pub participant: pb::Participant,
    pub kind: pb::ParticipantKind,
    pub frame: Frame,
    /// The alignment giving `frame`, if any.
    pub alignment: Option<String>,
    /// The latest pose sent before the participant was aligned.
    pub held_pose: Option<pb::PoseSample>,
}

impl Joined {
    pub fn id(&self) -> &str {
        &self.participant.participant_id
    }
}

/// See the module docs.
#[derive(Debug)]
pub struct Connection {
    pub hub: Arc<Hub>,
    pub principal: Principal,
    pub outbox: Arc<Outbox>,
    pub conn: u64,
    pub joined: Option<Joined>,
    /// Realignment requests from the session (superseded alignments).
    realign_tx: mpsc::Sender<String>,
    realign_rx: Option<mpsc::Receiver<String>>,
    /// Annotation and robot operations, run in order by the connection's
    /// operation worker so that a map store round trip never holds back the
    /// participant's poses.
    ops_tx: Option<mpsc::Sender<(In, Joined)>>,
}

/// Operations of one participant waiting for the map store; a participant
/// that sends faster than the store answers is slowed down (its stream is
/// not read) instead of queueing without bound.
const OPS_QUEUE: usize = 64;

/// Realignments queued for one connection (they are rare: loop closures).
const REALIGN_QUEUE: usize = 8;

impl Connection {
    pub fn new(hub: Arc<Hub>, principal: Principal, outbox: Arc<Outbox>) -> Self {
        let conn = hub.conn_id();
        let (realign_tx, realign_rx) = mpsc::channel(REALIGN_QUEUE);
        Self { hub, principal, outbox, conn, joined: None, realign_tx, realign_rx: Some(realign_rx), ops_tx: None }
    }

    /// Starts the worker that runs this participant's operations in order.
    fn spawn_ops_worker(&mut self) -> tokio::task::JoinHandle<()> {
        let (tx, mut rx) = mpsc::channel::<(In, Joined)>(OPS_QUEUE);
        self.ops_tx = Some(tx);
        let (hub, principal, outbox) = (self.hub.clone(), self.principal.clone(), self.outbox.clone());
        tokio::spawn(
            async move {
                while let Some((msg, j)) = rx.recv().await {
                    let cx = ops::Ctx { hub: &hub, principal: &principal, outbox: &outbox };
                    let (op_id, res) = match msg {
                        In::Annotation(op) => (op.operation_id.clone(), ops::annotation(&cx, &j, op).await),
                        In::RobotTarget(t) => (t.target_id.clone(), ops::robot_target(&cx, &j, t).await),
                        In::RobotStatus(s) => (s.target_id.clone(), ops::robot_status(&cx, &j, s).await),
                        _ => continue,
                    };
                    if let Err(e) = res {
                        tracing::debug!(error = %e, "operation refused");
                        outbox.error(e, &op_id);
                    }
                }
            }
            .in_current_span(),
        )
    }

    /// Serves the stream until the client ends it, it is refused or replaced.
    pub async fn run(mut self, mut inbound: Streaming<pb::JoinRequest>) {
        let span = tracing::info_span!("session.connection.run", conn = self.conn, subject = %self.principal.subject);
        let mut realign_rx = self.realign_rx.take().unwrap_or_else(|| mpsc::channel(1).1);
        async {
            let worker = self.spawn_ops_worker();
            while !self.outbox.is_closed() {
                let msg = tokio::select! {
                    msg = inbound.message() => msg,
                    Some(name) = realign_rx.recv() => {
                        // The alignment this participant used was superseded.
                        if let Err(e) = self.realign(&name).await {
                            tracing::warn!(error = %e, alignment = %name, "could not move to the superseding alignment");
                            self.outbox.error(e, "");
                        }
                        continue;
                    }
                };
                match msg {
                    Ok(Some(req)) => {
                        if let Err(status) = self.handle(req).await {
                            self.outbox.close(Some(status));
                        }
                    }
                    Ok(None) => break,
                    Err(status) => {
                        tracing::debug!(error = %status, "stream ended by the client");
                        break;
                    }
                }
            }
            // Operations already read are finished (stored, acknowledged,
            // announced) before the participant leaves.
            self.ops_tx = None;
            let _ = worker.await;
            self.leave().await;
            self.outbox.close(None);
        }
        .instrument(span)
        .await
    }

    /// One message; `Err` ends the stream with that status.
    async fn handle(&mut self, req: pb::JoinRequest) -> Result<(), Status> {
        let Some(msg) = req.message else {
            self.outbox.error(Error::invalid("JoinRequest: no message set"), "");
            return Ok(());
        };
        if let In::Hello(h) = msg {
            return self.hello(h).await;
        }
        if self.joined.is_none() {
            self.outbox.error(Error::invalid("the first message of a session stream must be hello"), "");
            return Ok(());
        }
        let (op_id, res) = match msg {
            In::Hello(_) => return Ok(()),
            In::Pose(p) => (String::new(), self.pose(p).await),
            In::Alignment(name) => (String::new(), self.realign(&name).await),
            other => return self.operation(other).await,
        };
        if let Err(e) = res {
            tracing::debug!(error = %e, "message refused");
            self.outbox.error(e, &op_id);
        }
        Ok(())
    }

    /// Hands an annotation or robot message, with the participant as it is
    /// now (its frame), to the operation worker.
    async fn operation(&self, msg: In) -> Result<(), Status> {
        let (Some(j), Some(tx)) = (self.joined.as_ref(), self.ops_tx.as_ref()) else { return Ok(()) };
        if tx.send((msg, j.clone())).await.is_err() {
            return Err(Status::internal("the operation worker stopped"));
        }
        Ok(())
    }

    async fn hello(&mut self, h: pb::Hello) -> Result<(), Status> {
        if self.joined.is_some() {
            self.outbox
                .error(Error::FailedPrecondition("already joined: hello may be sent only once per stream".into()), "");
            return Ok(());
        }
        let h = match validate::hello(&h) {
            Ok(h) => h,
            Err(e) => {
                self.outbox.error(e, "");
                return Ok(());
            }
        };
        // Refusing the site ends the stream.
        self.principal.require_site(&h.site)?;
        let span = tracing::info_span!("session.connection.join", inspection = %h.inspection, device = %h.device_id);
        match self.join(h).instrument(span).await {
            Ok(j) => self.joined = Some(j),
            Err(e) => self.outbox.error(e, ""),
        }
        Ok(())
    }

    async fn join(&self, h: validate::Hello) -> Result<Joined, Error> {
        let store = &self.hub.store;
        let session = self.hub.open(&h.site, &h.inspection_id, &h.inspection, &self.principal).await?;
        let frame = self.resolve_frame(&session, &h.local_frame, h.alignment.as_deref()).await?;
        let listed_at = session.last_seq();
        let fresh = store.list_annotations(&self.principal, &h.inspection).await?;
        let participant = pb::Participant {
            participant_id: h.device_id.clone(),
            kind: h.kind as i32,
            device_id: h.device_id.clone(),
            display_name: h.display_name.clone(),
            principal: self.principal.subject.clone(),
            aligned: frame.aligned(),
        };
        let member = Member {
            conn: self.conn,
            subject: self.principal.subject.clone(),
            participant: participant.clone(),
            frame: frame.clone(),
            alignment: h.alignment.clone(),
            realign: self.realign_tx.clone(),
            outbox: self.outbox.clone(),
        };
        let resumed = session.attach(member, h.resume_after_seq, fresh, listed_at)?;
        tracing::info!(resumed, aligned = frame.aligned(), "participant joined");
        let joined =
            Joined { session, participant, kind: h.kind, frame, alignment: h.alignment.clone(), held_pose: None };
        let ev = BusEvent::new(joined.id(), "", Out::ParticipantJoined(joined.participant.clone()));
        if let Err(e) = joined.session.topic()?.publish(ev).await {
            // Joined locally; the others learn of it with the next event.
            self.outbox.error(e, "");
        }
        Ok(joined)
    }

    /// The participant's frame: from its alignment, or the identity when its
    /// local frame *is* the reference frame (a VR user or a robot working in
    /// m_r), else unaligned.
    async fn resolve_frame(&self, session: &Session, local: &str, alignment: Option<&str>) -> Result<Frame, Error> {
        let Some(name) = alignment else {
            let identity = session.info.reference_frame.get().is_some_and(|rf| rf == local);
            return Ok(Frame { local: local.to_string(), to_ref: identity.then(nalgebra::Isometry3::identity) });
        };
        let a = self.hub.store.get_alignment(&self.principal, name).await?;
        let t = convert::rigid("alignment.transform", a.transform.as_ref())
            .map_err(|e| Error::FailedPrecondition(format!("alignment {name} is unusable: {e}")))?;
        if !session.info.map.is_empty() && !a.map.is_empty() && a.map != session.info.map {
            return Err(Error::FailedPrecondition(format!(
                "alignment {name} is to map {}, the inspection uses {}",
                a.map, session.info.map
            )));
        }
        if t.from_frame != local {
            return Err(Error::invalid(format!(
                "alignment {name} maps from frame {:?}, not the participant's local frame {local:?}",
                t.from_frame
            )));
        }
        let rf = session.info.reference_frame.get_or_init(|| t.to_frame.clone());
        if t.to_frame != *rf {
            return Err(Error::FailedPrecondition(format!(
                "alignment {name} maps into {:?}, the session's reference frame is {rf:?}",
                t.to_frame
            )));
        }
        Ok(Frame { local: local.to_string(), to_ref: Some(t.iso) })
    }

    async fn pose(&mut self, p: pb::PoseSample) -> Result<(), Error> {
        let Some(j) = self.joined.as_mut() else { return Ok(()) };
        validate::pose(&p, &j.frame.local)?;
        let Some(iso) = j.frame.to_ref else {
            j.held_pose = Some(p);
            return Ok(());
        };
        let pose = frames::pose(&p, &iso, j.session.ref_frame())?;
        let pp = pb::ParticipantPose { participant_id: j.id().to_string(), pose: Some(pose) };
        j.session.topic()?.publish_pose(pp).await
    }

    async fn realign(&mut self, name: &str) -> Result<(), Error> {
        let Some(j) = self.joined.as_ref() else { return Ok(()) };
        let name = validate::alignment_name("alignment", name, &j.session.info.site)?;
        let session = j.session.clone();
        let frame = self.resolve_frame(&session, &j.frame.local.clone(), Some(&name)).await?;
        session.realign(j.id(), self.conn, frame.clone(), &name);
        let Some(j) = self.joined.as_mut() else { return Ok(()) };
        j.frame = frame;
        j.alignment = Some(name.clone());
        j.participant.aligned = true;
        let id = j.id().to_string();
        let held = j.held_pose.take();
        let changed = Out::AlignmentChanged(pb::AlignmentChanged { participant_id: id.clone(), aligned: true });
        session.topic()?.publish(BusEvent::new(&id, "", changed)).await?;
        if let Some(p) = held {
            self.pose(p).await?;
        }
        Ok(())
    }

    async fn leave(&mut self) {
        let Some(j) = self.joined.take() else { return };
        if j.session.detach(j.id(), self.conn) {
            let left = Out::ParticipantLeft(pb::ParticipantLeft { participant_id: j.id().to_string() });
            if let Ok(topic) = j.session.topic()
                && let Err(e) = topic.publish(BusEvent::new(j.id(), "", left)).await
            {
                tracing::warn!(error = %e, "could not announce leave");
            }
            tracing::info!(participant = %j.id(), "participant left");
        }
        self.hub.release(&j.session);
    }
}
