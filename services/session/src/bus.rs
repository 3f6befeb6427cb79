//! Fan-out of session events between the replicas of the service.
//!
//! A [`Bus`] carries, per session, two kinds of traffic:
//! - **events** (joins, leaves, alignment changes, annotation events, robot
//!   targets and statuses): totally ordered, each given the session sequence
//!   number by the bus on publish, delivered to every replica's [`Sink`] in seq
//!   order exactly once;
//! - **poses**: best effort, unordered, never sequenced or logged.
//!
//! Spatial values on the bus are in the reference frame m_r; each replica
//! converts them into its own participants' frames. [`InProcessBus`] (the
//! default) serves one process; [`crate::nats::NatsBus`] spans replicas.

use std::collections::HashMap;
use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{SystemTime, UNIX_EPOCH};

use futures::future::BoxFuture;
use sim_proto::v1 as pb;

use crate::Error;

/// One sequenced session event as carried on the bus (prost-encoded on NATS).
#[derive(Clone, PartialEq, prost::Message)]
pub struct BusEvent {
    /// Participant the event is addressed to; empty = everyone.
    #[prost(string, tag = "1")]
    pub to: String,
    /// Participant that caused it.
    #[prost(string, tag = "2")]
    pub from: String,
    /// The event (its `seq` is unused: the bus assigns it), spatial values in m_r.
    #[prost(message, optional, tag = "3")]
    pub body: Option<pb::JoinResponse>,
}

impl BusEvent {
    pub fn new(from: &str, to: &str, msg: pb::join_response::Message) -> Self {
        Self { to: to.to_string(), from: from.to_string(), body: Some(pb::JoinResponse { seq: 0, message: Some(msg) }) }
    }

    pub fn message(&self) -> Option<&pb::join_response::Message> {
        self.body.as_ref().and_then(|b| b.message.as_ref())
    }
}

/// What a replica does with the traffic of one session.
pub trait Sink: Send + Sync + 'static {
    /// Called once before any event: the seq of the last event published
    /// before this subscription whose content the sink will not see.
    fn on_start(&self, start_seq: u64);
    /// Events, in seq order.
    fn on_event(&self, seq: u64, event: &BusEvent);
    /// Poses (in m_r).
    fn on_pose(&self, pose: &pb::ParticipantPose);
}

/// The subscription of one replica to one session.
pub trait Topic: Send + Sync + fmt::Debug {
    /// Publishes an event; returns its session seq.
    fn publish(&self, event: BusEvent) -> BoxFuture<'_, Result<u64, Error>>;
    /// Publishes a pose (in m_r), best effort.
    fn publish_pose(&self, pose: pb::ParticipantPose) -> BoxFuture<'_, Result<(), Error>>;
    /// Ends the subscription.
    fn close(&self);
}

/// A session event bus (see the module docs).
pub trait Bus: Send + Sync + fmt::Debug + 'static {
    /// Subscribes `sink` to the session `key` (`{site}.{inspection}`).
    fn open<'a>(&'a self, key: &'a str, sink: Arc<dyn Sink>) -> BoxFuture<'a, Result<Arc<dyn Topic>, Error>>;
    /// Publishes an event to the session `key` if it is live on some replica
    /// (without subscribing); `Ok(None)` when it is not.
    fn publish_if_live<'a>(&'a self, key: &'a str, event: BusEvent) -> BoxFuture<'a, Result<Option<u64>, Error>>;
}

/// The in-process bus: every replica is in this process (tests can share one
/// bus between several servers to act as several replicas). Like a JetStream
/// stream it retains the last `retain` events of a topic and replays them to a
/// replica that subscribes later, so its roster and log are complete.
#[derive(Debug, Clone)]
pub struct InProcessBus {
    topics: Arc<Mutex<HashMap<String, Arc<LocalTopic>>>>,
    retain: usize,
}

impl Default for InProcessBus {
    fn default() -> Self {
        Self::with_retention(1024)
    }
}

struct TopicState {
    seq: u64,
    next_sink: u64,
    sinks: Vec<(u64, Arc<dyn Sink>)>,
    retained: std::collections::VecDeque<(u64, BusEvent)>,
}

struct LocalTopic {
    state: Mutex<TopicState>,
}

impl fmt::Debug for LocalTopic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let st = lock(&self.state);
        f.debug_struct("LocalTopic").field("seq", &st.seq).field("sinks", &st.sinks.len()).finish()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl InProcessBus {
    pub fn new() -> Self {
        Self::default()
    }

    /// A bus retaining the last `retain` events per topic.
    pub fn with_retention(retain: usize) -> Self {
        Self { topics: Arc::default(), retain: retain.max(1) }
    }
}

/// Sequence numbers of a new in-process topic start at the creation time in
/// microseconds, so a session re-created after it idled out never reuses the
/// seqs a reconnecting client still holds.
fn epoch_seq() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

impl Bus for InProcessBus {
    fn open<'a>(&'a self, key: &'a str, sink: Arc<dyn Sink>) -> BoxFuture<'a, Result<Arc<dyn Topic>, Error>> {
        Box::pin(async move {
            // The map lock is held until the sink is registered, so `close`
            // cannot drop the topic in between.
            let mut topics = lock(&self.topics);
            let topic = topics
                .entry(key.to_string())
                .or_insert_with(|| {
                    Arc::new(LocalTopic {
                        state: Mutex::new(TopicState {
                            seq: epoch_seq(),
                            next_sink: 0,
                            sinks: Vec::new(),
                            retained: Default::default(),
                        }),
                    })
                })
                .clone();
            let id = {
                let mut st = lock(&topic.state);
                let first = st.retained.front().map_or(st.seq + 1, |(s, _)| *s);
                sink.on_start(first - 1);
                for (seq, ev) in &st.retained {
                    sink.on_event(*seq, ev);
                }
                st.next_sink += 1;
                let id = st.next_sink;
                st.sinks.push((id, sink));
                id
            };
            drop(topics);
            let handle: Arc<dyn Topic> = Arc::new(LocalHandle {
                bus: self.clone(),
                key: key.to_string(),
                topic,
                sink_id: id,
                retain: self.retain,
            });
            Ok(handle)
        })
    }

    fn publish_if_live<'a>(&'a self, key: &'a str, event: BusEvent) -> BoxFuture<'a, Result<Option<u64>, Error>> {
        let topic = lock(&self.topics).get(key).cloned();
        let seq = topic.map(|t| t.publish(event, self.retain));
        Box::pin(async move { Ok(seq) })
    }
}

impl LocalTopic {
    /// Assigns the next seq and hands the event to every sink. Sinks run under
    /// the topic lock, so every replica sees one order.
    fn publish(&self, event: BusEvent, retain: usize) -> u64 {
        let mut st = lock(&self.state);
        st.seq += 1;
        let seq = st.seq;
        for (_, sink) in &st.sinks {
            sink.on_event(seq, &event);
        }
        st.retained.push_back((seq, event));
        while st.retained.len() > retain {
            st.retained.pop_front();
        }
        seq
    }
}

struct LocalHandle {
    bus: InProcessBus,
    key: String,
    topic: Arc<LocalTopic>,
    sink_id: u64,
    retain: usize,
}

impl fmt::Debug for LocalHandle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LocalHandle").field("key", &self.key).field("sink_id", &self.sink_id).finish()
    }
}

impl Topic for LocalHandle {
    fn publish(&self, event: BusEvent) -> BoxFuture<'_, Result<u64, Error>> {
        let seq = self.topic.publish(event, self.retain);
        Box::pin(async move { Ok(seq) })
    }

    fn publish_pose(&self, pose: pb::ParticipantPose) -> BoxFuture<'_, Result<(), Error>> {
        let sinks: Vec<Arc<dyn Sink>> = lock(&self.topic.state).sinks.iter().map(|(_, s)| s.clone()).collect();
        for sink in sinks {
            sink.on_pose(&pose);
        }
        Box::pin(async { Ok(()) })
    }

    fn close(&self) {
        let mut topics = lock(&self.bus.topics);
        let mut st = lock(&self.topic.state);
        st.sinks.retain(|(id, _)| *id != self.sink_id);
        if st.sinks.is_empty() {
            topics.remove(&self.key);
        }
    }
}
