//! One participant's stream: reads its messages in order, answers errors on
//! the stream, and leaves the session when the stream ends.

use std::sync::Arc;

use sim_kit::convert;
use sim_kit::names::AlignmentName;
use sim_kit::policy::{self, StreamOp};
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use tokio::sync::mpsc;
use tonic::Streaming;
use tracing::Instrument as _;

use crate::bus::BusEvent;
use crate::frames::{Frame, Pose};
use crate::hub::Hub;
use crate::outbox::Outbox;
use crate::session::{Member, Session};
use crate::{Error, ops, validate};

/// A participant that has joined.
#[derive(Debug, Clone)]
pub(crate) struct Joined {
    pub session: Arc<Session>,
    pub participant: pb::Participant,
    pub kind: pb::ParticipantKind,
    pub frame: Frame,
    /// The alignment giving `frame`, if any.
    pub alignment: Option<AlignmentName>,
    /// The latest pose sent before the participant was aligned (in m_i).
    pub held_pose: Option<Pose>,
}

impl Joined {
    pub(crate) fn id(&self) -> &str {
        &self.participant.participant_id
    }
}

/// See the module docs.
#[derive(Debug)]
pub(crate) struct Connection {
    hub: Arc<Hub>,
    principal: Principal,
    outbox: Arc<Outbox>,
    conn: u64,
    joined: Option<Joined>,
    /// Realignment requests from the session (superseded alignments).
    realign_tx: mpsc::Sender<AlignmentName>,
    realign_rx: Option<mpsc::Receiver<AlignmentName>>,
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
    pub(crate) fn new(hub: Arc<Hub>, principal: Principal, outbox: Arc<Outbox>) -> Self {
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
                        outbox.error(&e, &op_id);
                    }
                }
            }
            .in_current_span(),
        )
    }

    /// Serves the stream until the client ends it, it is refused or replaced.
    pub(crate) async fn run(mut self, mut inbound: Streaming<pb::JoinRequest>) {
        let span = tracing::info_span!("session.connection.run", conn = self.conn, subject = %self.principal.subject);
        let mut realign_rx = self.realign_rx.take().unwrap_or_else(|| mpsc::channel(1).1);
        async {
            let worker = self.spawn_ops_worker();
            while !self.outbox.is_closed() {
                let msg = tokio::select! {
                    msg = inbound.message() => msg,
                    Some(name) = realign_rx.recv() => {
                        // The alignment this participant used was superseded.
                        if let Err(e) = self.realign(name.clone()).await {
                            tracing::warn!(error = %e, alignment = %name, "could not move to the superseding alignment");
                            self.outbox.error(&e, "");
                        }
                        continue;
                    }
                };
                match msg {
                    Ok(Some(req)) => {
                        if let Err(e) = self.handle(req).await {
                            self.outbox.close(Some(e));
                        }
                    }
                    Ok(None) => break,
                    Err(status) => {
                        // An undecodable or oversized message ends the stream
                        // with that status (issue 13, finding 8), not OK.
                        if let Some(e) = Error::from_inbound(&status) {
                            tracing::info!(error = %e, "stream ended on a bad message");
                            self.outbox.close(Some(e));
                        } else {
                            tracing::debug!(error = %status, "stream ended by the client");
                        }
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

    /// One message; `Err` ends the stream with that error.
    async fn handle(&mut self, req: pb::JoinRequest) -> Result<(), Error> {
        let Some(msg) = req.message else {
            self.outbox.error(&Error::invalid("JoinRequest: no message set"), "");
            return Ok(());
        };
        if let In::Hello(h) = msg {
            return self.hello(h).await;
        }
        let Some(j) = self.joined.as_ref() else {
            self.outbox.error(&Error::invalid("the first message of a session stream must be hello"), "");
            return Ok(());
        };
        if let Some(op) = stream_op(&msg)
            && let Err(e) = self.require(op)
        {
            tracing::info!(role = self.principal.role.as_str(), op = op.as_str(), "stream operation denied by role");
            self.outbox.error(&e, operation_id(&msg));
            return Ok(());
        }
        let res = match msg {
            In::Hello(_) => return Ok(()),
            In::Pose(p) => self.pose(p).await,
            In::Alignment(name) => match validate::alignment_name("alignment", &name, j.session.info.inspection.site())
            {
                Ok(name) => self.realign(name).await,
                Err(e) => Err(e),
            },
            other => return self.operation(other).await,
        };
        if let Err(e) = res {
            tracing::debug!(error = %e, "message refused");
            self.outbox.error(&e, "");
        }
        Ok(())
    }

    /// [`Error::RoleDenied`] unless the participant's role (from its signed
    /// principal, not the kind it declared) may run `op`.
    fn require(&self, op: StreamOp) -> Result<(), Error> {
        if policy::allows_op(self.principal.role, op) {
            Ok(())
        } else {
            Err(Error::RoleDenied { role: self.principal.role.as_str(), op: op.as_str() })
        }
    }

    /// Hands an annotation or robot message, with the participant as it is
    /// now (its frame), to the operation worker.
    async fn operation(&self, msg: In) -> Result<(), Error> {
        let (Some(j), Some(tx)) = (self.joined.as_ref(), self.ops_tx.as_ref()) else { return Ok(()) };
        tx.send((msg, j.clone())).await.map_err(|_| Error::WorkerStopped)
    }

    async fn hello(&mut self, h: pb::Hello) -> Result<(), Error> {
        if self.joined.is_some() {
            self.outbox.error(&Error::AlreadyJoined, "");
            return Ok(());
        }
        let h = match validate::hello(h) {
            Ok(h) => h,
            Err(e) => {
                self.outbox.error(&e, "");
                return Ok(());
            }
        };
        // Refusing the site ends the stream.
        self.principal.require_site(h.inspection.site())?;
        // Robot targets go to ROBOT participants: only a robot's token may be one.
        if h.kind == pb::ParticipantKind::Robot
            && let Err(e) = self.require(StreamOp::RobotStatus)
        {
            self.outbox.error(&e, "");
            return Ok(());
        }
        let span = tracing::info_span!("session.connection.join", inspection = %h.inspection, device = %h.device_id);
        match self.join(h).instrument(span).await {
            Ok(j) => self.joined = Some(j),
            Err(e) => self.outbox.error(&e, ""),
        }
        Ok(())
    }

    async fn join(&self, h: validate::Hello) -> Result<Joined, Error> {
        let store = &self.hub.store;
        let session = self.hub.open(&h.inspection, &self.principal).await?;
        let frame = self.resolve_frame(&session, &h.local_frame, h.alignment.as_ref()).await?;
        let listed_at = session.last_seq();
        let fresh = store.list_annotations(&self.principal, &h.inspection).await?;
        let participant = pb::Participant {
            participant_id: h.device_id.clone(),
            kind: h.kind as i32,
            device_id: h.device_id.clone(),
            display_name: h.display_name.clone(),
            principal: self.principal.subject.clone(),
            aligned: frame.is_aligned(),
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
        tracing::info!(resumed, aligned = frame.is_aligned(), "participant joined");
        let joined = Joined { session, participant, kind: h.kind, frame, alignment: h.alignment, held_pose: None };
        let ev = BusEvent::new(joined.id(), "", Out::ParticipantJoined(joined.participant.clone()));
        if let Err(e) = joined.session.topic()?.publish(ev).await {
            // Joined locally; the others learn of it with the next event.
            self.outbox.error(&e, "");
        }
        Ok(joined)
    }

    /// The participant's frame: from its alignment, or the identity when its
    /// local frame *is* the reference frame (a VR user or a robot working in
    /// m_r), else unaligned.
    async fn resolve_frame(
        &self,
        session: &Session,
        local: &str,
        alignment: Option<&AlignmentName>,
    ) -> Result<Frame, Error> {
        let Some(name) = alignment else {
            let reference = session.info.reference_frame.get().is_some_and(|rf| rf == local);
            return Ok(if reference { Frame::reference(local) } else { Frame::unaligned(local) });
        };
        let a = self.hub.store.get_alignment(&self.principal, name).await?;
        // T_{m_i}^{m_r}
        let t = convert::rigid("alignment.transform", a.transform.as_ref())
            .map_err(|e| Error::Unusable { resource: format!("alignment {name}"), reason: e.to_string() })?;
        if let Some(map) = &session.info.map
            && !a.map.is_empty()
            && a.map != map.to_string()
        {
            return Err(Error::AlignmentOtherMap {
                alignment: name.clone(),
                map: a.map,
                inspection_map: map.to_string(),
            });
        }
        if t.from_frame != local {
            return Err(Error::AlignmentOtherSource {
                alignment: name.clone(),
                from: t.from_frame,
                local: local.to_string(),
            });
        }
        let rf = session.info.reference_frame.get_or_init(|| t.to_frame.clone());
        if t.to_frame != *rf {
            return Err(Error::AlignmentOtherTarget {
                alignment: name.clone(),
                into: t.to_frame,
                reference: rf.clone(),
            });
        }
        Ok(Frame::aligned(t))
    }

    async fn pose(&mut self, p: pb::PoseSample) -> Result<(), Error> {
        let Some(j) = self.joined.as_mut() else { return Ok(()) };
        let pose = validate::pose(&p, j.frame.local())?;
        if !j.frame.is_aligned() {
            j.held_pose = Some(pose);
            return Ok(());
        }
        self.publish_pose(pose).await
    }

    /// X^{m_r} = T_{m_i}^{m_r} X^{m_i}, to everyone (an unaligned sender's pose is dropped).
    async fn publish_pose(&self, pose: Pose) -> Result<(), Error> {
        let Some(j) = self.joined.as_ref() else { return Ok(()) };
        let Some(to_ref) = j.frame.local_to_ref() else { return Ok(()) };
        let pose = pose.moved(to_ref)?.into_pb();
        let pp = pb::ParticipantPose { participant_id: j.id().to_string(), pose: Some(pose) };
        j.session.topic()?.publish_pose(pp).await
    }

    async fn realign(&mut self, name: AlignmentName) -> Result<(), Error> {
        let Some(j) = self.joined.as_ref() else { return Ok(()) };
        let session = j.session.clone();
        let local = j.frame.local().to_string();
        let frame = self.resolve_frame(&session, &local, Some(&name)).await?;
        session.realign(j.id(), self.conn, frame.clone(), &name);
        let Some(j) = self.joined.as_mut() else { return Ok(()) };
        j.frame = frame;
        j.alignment = Some(name);
        j.participant.aligned = true;
        let id = j.id().to_string();
        let held = j.held_pose.take();
        let changed = Out::AlignmentChanged(pb::AlignmentChanged { participant_id: id.clone(), aligned: true });
        session.topic()?.publish(BusEvent::new(&id, "", changed)).await?;
        if let Some(p) = held {
            self.publish_pose(p).await?;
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

/// The policy's name of what `msg` does (`None` for hello and empty messages).
fn stream_op(msg: &In) -> Option<StreamOp> {
    use sim_proto::v1::annotation_operation::Operation;
    Some(match msg {
        In::Hello(_) => return None,
        In::Pose(_) => StreamOp::Pose,
        In::Alignment(_) => StreamOp::Alignment,
        In::Annotation(op) => match op.operation {
            Some(Operation::Create(_)) => StreamOp::AnnotationCreate,
            Some(Operation::Update(_)) => StreamOp::AnnotationUpdate,
            Some(Operation::Delete(_)) => StreamOp::AnnotationDelete,
            None => return None,
        },
        In::RobotTarget(_) => StreamOp::RobotTarget,
        In::RobotStatus(_) => StreamOp::RobotStatus,
    })
}

/// The operation id a refusal of `msg` is reported under.
fn operation_id(msg: &In) -> &str {
    match msg {
        In::Annotation(op) => &op.operation_id,
        In::RobotTarget(t) => &t.target_id,
        In::RobotStatus(s) => &s.target_id,
        _ => "",
    }
}
