//! One live session (one inspection) as seen by one replica: the state folded
//! from the bus events, the bounded replay log, and this replica's members.
//!
//! All state changes happen in [`Sink::on_event`] in seq order, under one lock,
//! so a snapshot taken under that lock is exactly the state at its seq and
//! every later event reaches the new member's outbox after it.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use sim_kit::names::{AlignmentName, InspectionName, MapName};
use sim_proto::v1 as pb;
use sim_proto::v1::join_response::Message;

use crate::Error;
use crate::bus::{BusEvent, Sink, Topic};
use crate::frames::{self, Frame, Pose};
use crate::outbox::Outbox;

/// Distinct receiver frames whose converted pose is reused within one fan-out.
const MAX_FRAMES_CACHED: usize = 16;

/// Robot statuses kept for snapshots (latest per target).
const MAX_ROBOT_STATES: usize = 256;

/// What is fixed about a session once opened.
#[derive(Debug)]
pub(crate) struct Info {
    /// `{site}.{inspection}`: the bus key.
    pub key: String,
    pub inspection: InspectionName,
    /// The inspection's map, if it has one.
    pub map: Option<MapName>,
    /// Name of m_r: the map's frame, or else the first alignment's target frame.
    pub reference_frame: OnceLock<String>,
    /// Panoramas of the map (in m_r) when the session was opened.
    pub panoramas: Vec<pb::Panorama>,
}

impl Info {
    /// The bus key of an inspection's session.
    pub(crate) fn key(inspection: &InspectionName) -> String {
        format!("{}.{}", inspection.site(), inspection.inspection())
    }
}

/// A participant connected to this replica.
#[derive(Debug)]
pub(crate) struct Member {
    /// Connection id: a reconnect replaces the member, and only the current
    /// connection may detach it.
    pub conn: u64,
    pub subject: String,
    pub participant: pb::Participant,
    pub frame: Frame,
    /// The alignment giving `frame`, if any.
    pub alignment: Option<AlignmentName>,
    /// Tells the member's connection to move to another alignment (when its
    /// alignment is superseded by a recompute).
    pub realign: tokio::sync::mpsc::Sender<AlignmentName>,
    pub outbox: Arc<Outbox>,
}

#[derive(Debug, Default)]
struct State {
    last_seq: u64,
    /// Highest seq no longer in the log.
    evicted_upto: u64,
    log: VecDeque<(u64, BusEvent)>,
    roster: BTreeMap<String, pb::Participant>,
    /// Latest pose per participant, in m_r.
    poses: HashMap<String, Pose>,
    /// Annotations in m_r with the seq of the event that last set them.
    annotations: HashMap<String, (pb::Annotation, u64)>,
    /// Deleted annotations with the seq of the deletion.
    tombstones: HashMap<String, u64>,
    /// Highest annotation version announced by an event (idempotent retries).
    announced: HashMap<String, i64>,
    robot_states: VecDeque<pb::RobotStatus>,
    /// Panoramas localized since the session opened (in m_r), by name.
    panoramas_added: BTreeMap<String, pb::Panorama>,
    members: HashMap<String, Member>,
    /// Set when the hub drops the session; attaching then fails.
    closed: bool,
}

/// See the module docs.
#[derive(Debug)]
pub(crate) struct Session {
    pub info: Info,
    state: Mutex<State>,
    replay_capacity: usize,
    topic: OnceLock<Arc<dyn Topic>>,
}

impl Session {
    pub(crate) fn new(info: Info, replay_capacity: usize) -> Self {
        Self {
            info,
            state: Mutex::new(State::default()),
            replay_capacity: replay_capacity.max(1),
            topic: OnceLock::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(crate) fn set_topic(&self, topic: Arc<dyn Topic>) {
        let _ = self.topic.set(topic);
    }

    pub(crate) fn topic(&self) -> Result<&Arc<dyn Topic>, Error> {
        self.topic.get().ok_or_else(|| Error::Bus("session is not subscribed".into()))
    }

    /// The seq of the last applied event.
    pub(crate) fn last_seq(&self) -> u64 {
        self.lock().last_seq
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.lock().members.is_empty()
    }

    /// Marks the session closed if it has no member; returns whether it did.
    pub(crate) fn close_if_empty(&self) -> bool {
        let mut st = self.lock();
        if st.members.is_empty() {
            st.closed = true;
        }
        st.closed
    }

    /// The roster entry of a participant (any replica).
    pub(crate) fn participant(&self, id: &str) -> Option<pb::Participant> {
        self.lock().roster.get(id).cloned()
    }

    /// Whether an event already announced `name` at `version` or later.
    pub(crate) fn announced(&self, name: &str, version: i64) -> bool {
        self.lock().announced.get(name).is_some_and(|v| *v >= version)
    }

    /// Whether an event announced the deletion of `name`.
    pub(crate) fn deleted(&self, name: &str) -> bool {
        self.lock().tombstones.contains_key(name)
    }

    /// Adds a member. `fresh` is the store's annotation list, read after
    /// `listed_at` was the last seq. With a covered `resume_after` the member
    /// gets the missed events, else a snapshot. Returns whether it resumed.
    pub(crate) fn attach(
        &self,
        member: Member,
        resume_after: u64,
        fresh: Vec<pb::Annotation>,
        listed_at: u64,
    ) -> Result<bool, Error> {
        let mut st = self.lock();
        if st.closed {
            return Err(Error::SessionClosed);
        }
        st.merge(fresh, listed_at);
        let id = member.participant.participant_id.clone();
        if let Some(old) = st.members.get(&id) {
            if old.subject != member.subject {
                return Err(Error::ParticipantTaken(id));
            }
            old.outbox.close(Some(Error::Replaced));
        }
        let resumed = resume_after > 0 && resume_after >= st.evicted_upto && resume_after <= st.last_seq;
        if resumed {
            for (seq, ev) in st.log.iter().filter(|(s, _)| *s > resume_after) {
                if let Some(msg) = view(&member, *seq, ev)
                    && member.outbox.push(msg).is_err()
                {
                    member.outbox.reset(snapshot(&self.info, &st, &member));
                    break;
                }
            }
        } else {
            // A fresh outbox is never full.
            let _ = member.outbox.push(snapshot(&self.info, &st, &member));
        }
        offer_poses(&st, &member);
        st.members.insert(id, member);
        Ok(resumed)
    }

    /// Removes the member if `conn` is still its connection.
    pub(crate) fn detach(&self, id: &str, conn: u64) -> bool {
        let mut st = self.lock();
        if st.members.get(id).is_some_and(|m| m.conn == conn) {
            st.members.remove(id);
            true
        } else {
            false
        }
    }

    /// Gives a member a (new) alignment; it gets a fresh snapshot in its new frame.
    pub(crate) fn realign(&self, id: &str, conn: u64, frame: Frame, alignment: &AlignmentName) {
        let mut st = self.lock();
        let Some(mut m) = st.members.remove(id) else { return };
        if m.conn == conn {
            m.participant.aligned = frame.is_aligned();
            m.frame = frame;
            m.alignment = Some(alignment.clone());
            let snap = snapshot(&self.info, &st, &m);
            if m.outbox.push(snap.clone()).is_err() {
                m.outbox.reset(snap);
            }
            offer_poses(&st, &m);
        }
        st.members.insert(id.to_string(), m);
    }
}

impl Sink for Session {
    fn on_start(&self, start_seq: u64) {
        let mut st = self.lock();
        st.last_seq = start_seq;
        st.evicted_upto = start_seq;
    }

    fn on_event(&self, seq: u64, ev: &BusEvent) {
        let mut st = self.lock();
        if seq <= st.last_seq {
            return; // redelivery
        }
        st.apply(seq, ev);
        st.last_seq = seq;
        st.log.push_back((seq, ev.clone()));
        while st.log.len() > self.replay_capacity {
            if let Some((s, _)) = st.log.pop_front() {
                st.evicted_upto = s;
            }
        }
        let st = &*st;
        for m in st.members.values() {
            if let Some(msg) = view(m, seq, ev)
                && m.outbox.push(msg).is_err()
            {
                tracing::warn!(participant = %m.participant.participant_id, "participant stalled, resynchronising");
                m.outbox.reset(snapshot(&self.info, st, m));
            }
        }
        if let Some(Message::AlignmentSuperseded(s)) = ev.message()
            && let (Ok(old), Ok(new)) = (
                AlignmentName::parse("old_alignment", &s.old_alignment),
                AlignmentName::parse("new_alignment", &s.new_alignment),
            )
        {
            for m in st.members.values().filter(|m| m.alignment.as_ref() == Some(&old)) {
                if m.realign.try_send(new.clone()).is_err() {
                    tracing::warn!(participant = %m.participant.participant_id, alignment = %new, "realignment not queued");
                }
            }
        }
    }

    fn on_pose(&self, pose: &pb::ParticipantPose) {
        // Validated once (outside the lock), converted once per receiver frame.
        let Some(Ok(sample)) = pose.pose.as_ref().map(Pose::parse) else { return };
        let mut st = self.lock();
        if !st.roster.contains_key(&pose.participant_id) {
            return; // left already
        }
        st.poses.insert(pose.participant_id.clone(), sample);
        let st = &*st;
        let Some(sample) = st.poses.get(&pose.participant_id) else { return };
        // Members that share a frame (same local frame and alignment) get the
        // same converted pose: convert once per distinct frame, share it.
        let from: Arc<str> = Arc::from(pose.participant_id.as_str());
        let mut converted: Vec<(&Frame, Option<pb::EncodedPose>)> = Vec::new();
        for m in st.members.values().filter(|m| m.participant.participant_id != pose.participant_id) {
            let p = match converted.iter().find(|(f, _)| **f == m.frame) {
                Some((_, p)) => p.clone(),
                None => {
                    // Encoded once here, sent as these bytes to every receiver in this frame.
                    let p = pose_for(m, &pose.participant_id, sample).map(|p| pb::EncodedPose::new(&p));
                    if converted.len() < MAX_FRAMES_CACHED {
                        converted.push((&m.frame, p.clone()));
                    }
                    p
                }
            };
            if let Some(p) = p {
                m.outbox.offer_pose(&from, p);
            }
        }
    }
}

impl State {
    fn apply(&mut self, seq: u64, ev: &BusEvent) {
        use pb::annotation_event::Event;
        match ev.message() {
            Some(Message::ParticipantJoined(p)) => {
                self.roster.insert(p.participant_id.clone(), p.clone());
            }
            Some(Message::ParticipantLeft(l)) => {
                self.roster.remove(&l.participant_id);
                self.poses.remove(&l.participant_id);
            }
            Some(Message::AlignmentChanged(a)) => {
                if let Some(p) = self.roster.get_mut(&a.participant_id) {
                    p.aligned = a.aligned;
                }
                // Poses held in m_r were computed with the old alignment.
                self.poses.remove(&a.participant_id);
            }
            Some(Message::Annotation(pb::AnnotationEvent { event: Some(e) })) => match e {
                Event::Created(a) | Event::Updated(a) => {
                    let v = self.announced.entry(a.name.clone()).or_insert(a.version);
                    *v = (*v).max(a.version);
                    if self.annotations.get(&a.name).is_none_or(|(old, _)| old.version <= a.version) {
                        self.annotations.insert(a.name.clone(), (a.clone(), seq));
                    }
                }
                Event::Deleted(name) => {
                    self.annotations.remove(name);
                    self.announced.remove(name);
                    self.tombstones.insert(name.clone(), seq);
                }
            },
            Some(Message::PanoramaAdded(p)) => {
                self.panoramas_added.insert(p.name.clone(), p.clone());
            }
            Some(Message::RobotStatus(s)) => {
                self.robot_states.retain(|o| o.target_id != s.target_id);
                self.robot_states.push_back(s.clone());
                if self.robot_states.len() > MAX_ROBOT_STATES {
                    self.robot_states.pop_front();
                }
            }
            _ => {}
        }
    }

    /// Takes the store's list as the truth, except for what events changed
    /// after the list was read.
    fn merge(&mut self, fresh: Vec<pb::Annotation>, listed_at: u64) {
        let mut next: HashMap<String, (pb::Annotation, u64)> = HashMap::new();
        for a in fresh {
            if self.tombstones.get(&a.name).is_some_and(|s| *s > listed_at) {
                continue;
            }
            next.insert(a.name.clone(), (a, listed_at));
        }
        for (name, (a, s)) in self.annotations.drain() {
            if s > listed_at && next.get(&name).is_none_or(|(b, _)| b.version < a.version) {
                next.insert(name, (a, s));
            }
        }
        self.annotations = next;
        let floor = self.evicted_upto;
        if self.tombstones.len() > 4096 {
            self.tombstones.retain(|_, s| *s > floor);
        }
    }
}

/// Queues every known pose for a (re)attached member.
fn offer_poses(st: &State, m: &Member) {
    for (id, sample) in st.poses.iter().filter(|(id, _)| **id != m.participant.participant_id) {
        if let Some(p) = pose_for(m, id, sample) {
            m.outbox.offer_pose(&Arc::from(id.as_str()), pb::EncodedPose::new(&p));
        }
    }
}

/// A pose in m_r as member `m` sees it: X^{m_j} = (T_{m_j}^{m_r})^{-1} X^{m_r}
/// (`None` while `m` is unaligned).
fn pose_for(m: &Member, from: &str, sample: &Pose) -> Option<pb::ParticipantPose> {
    let pose = sample.moved(m.frame.ref_to_local()?).ok()?;
    Some(pb::ParticipantPose { participant_id: from.to_string(), pose: Some(pose.into_pb()) })
}

/// The event as member `m` receives it, or `None` if it is not for `m`.
fn view(m: &Member, seq: u64, ev: &BusEvent) -> Option<pb::JoinResponse> {
    use pb::annotation_event::Event;
    let me = &m.participant.participant_id;
    if !ev.to.is_empty() && ev.to != *me {
        return None;
    }
    let msg = match ev.message()? {
        Message::ParticipantJoined(p) if p.participant_id == *me => return None,
        Message::ParticipantLeft(l) if l.participant_id == *me => return None,
        Message::Annotation(pb::AnnotationEvent { event }) => {
            let from_ref = m.frame.ref_to_local()?;
            let event = match event.as_ref()? {
                Event::Created(a) => Event::Created(frames::annotation(a, from_ref)),
                Event::Updated(a) => Event::Updated(frames::annotation(a, from_ref)),
                Event::Deleted(n) => Event::Deleted(n.clone()),
            };
            Message::Annotation(pb::AnnotationEvent { event: Some(event) })
        }
        Message::PanoramaAdded(p) => Message::PanoramaAdded(frames::panorama(p, m.frame.ref_to_local()?)?),
        Message::RobotTarget(t) => {
            let pose = frames::rigid(t.pose.as_ref()?, m.frame.ref_to_local()?)?;
            Message::RobotTarget(pb::RobotTarget { pose: Some(pose), ..t.clone() })
        }
        other => other.clone(),
    };
    Some(pb::JoinResponse { seq, message: Some(msg) })
}

/// The session at its last seq as member `m` sees it; spatial data is held
/// back while `m` is unaligned.
fn snapshot(info: &Info, st: &State, m: &Member) -> pb::JoinResponse {
    let me = &m.participant.participant_id;
    let from = m.frame.ref_to_local();
    let mut participants: Vec<pb::Participant> =
        st.roster.values().filter(|p| p.participant_id != *me).cloned().collect();
    participants.push(m.participant.clone());
    let mut snap = pb::Snapshot {
        participant_id: me.clone(),
        participants,
        robot_states: st.robot_states.iter().cloned().collect(),
        aligned: from.is_some(),
        ..Default::default()
    };
    if let Some(from_ref) = from {
        snap.poses = st.poses.iter().filter(|(id, _)| *id != me).filter_map(|(id, s)| pose_for(m, id, s)).collect();
        let mut annotations: Vec<_> = st.annotations.values().map(|(a, _)| frames::annotation(a, from_ref)).collect();
        annotations.sort_by(|a, b| a.name.cmp(&b.name));
        snap.annotations = annotations;
        let initial = info.panoramas.iter().filter(|p| !st.panoramas_added.contains_key(&p.name));
        snap.panoramas =
            initial.chain(st.panoramas_added.values()).filter_map(|p| frames::panorama(p, from_ref)).collect();
    }
    pb::JoinResponse { seq: st.last_seq, message: Some(Message::Snapshot(snap)) }
}
