//! The NATS JetStream bus: fan-out between replicas.
//!
//! Per session `{site}.{inspection}`:
//! - events go to the subject `sim.session.{site}.{inspection}`, captured by the
//!   JetStream stream `SIM_SESSION_{site}_{inspection}` (`sim` is the
//!   deployment prefix, `SIM_NATS_PREFIX`) (at most `replay_log`
//!   messages, 24 h). **The JetStream stream sequence is the session seq**: the
//!   publisher learns it from the publish ack, and every replica applies events
//!   from an ordered consumer in stream order, so seqs agree across replicas.
//! - a replica opening a session replays the retained stream first (rebuilding
//!   roster, annotations, robot states and the replay log) before its first
//!   member is attached, so any replica can serve `resume_after_seq`.
//! - poses go to core NATS `sim.session.{site}.{inspection}.poses` (not stored).
//!
//! Known limits: a replica that dies without publishing its members'
//! `ParticipantLeft` leaves them in the roster until the stream forgets the
//! join; poses are delivered through NATS even to members on the same replica.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_nats::jetstream::{self, consumer, stream};
use futures::StreamExt as _;
use futures::future::BoxFuture;
use prost::Message as _;
use sim_proto::v1 as pb;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::Error;
use crate::bus::{Bus, BusEvent, Sink, Topic};

/// How long opening a session may take to replay its stream.
const CATCH_UP: Duration = Duration::from_secs(10);

fn bus_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Bus(format!("nats {what}: {e}"))
}

/// See the module docs.
#[derive(Debug, Clone)]
pub struct NatsBus {
    client: async_nats::Client,
    js: jetstream::Context,
    replay_log: usize,
    /// First subject token and stream-name prefix of this deployment.
    prefix: String,
}

/// The default deployment prefix: subjects `sim.session.*`, streams `SIM_SESSION_*`.
pub const DEFAULT_PREFIX: &str = "sim";

impl NatsBus {
    /// Connects; `prefix` (letters, digits, `-`, `_`) separates deployments
    /// that share one NATS server: subjects `{prefix}.session.{site}.{inspection}`,
    /// streams `{PREFIX}_SESSION_{site}_{inspection}`.
    pub async fn connect_with_prefix(url: &str, replay_log: usize, prefix: &str) -> Result<Self, Error> {
        if prefix.is_empty() || !prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_') {
            return Err(Error::Config(format!("nats prefix {prefix:?}: letters, digits, '-' and '_' only, not empty")));
        }
        let client = async_nats::connect(url).await.map_err(|e| bus_err("connect", e))?;
        let js = jetstream::new(client.clone());
        Ok(Self { client, js, replay_log: replay_log.max(1), prefix: prefix.to_string() })
    }

    fn subject(&self, key: &str) -> String {
        format!("{}.session.{key}", self.prefix)
    }

    fn stream_name(&self, key: &str) -> String {
        format!("{}_SESSION_{}", self.prefix.to_ascii_uppercase().replace('-', "_"), key.replace('.', "_"))
    }
}

impl Bus for NatsBus {
    fn open<'a>(&'a self, key: &'a str, sink: Arc<dyn Sink>) -> BoxFuture<'a, Result<Arc<dyn Topic>, Error>> {
        Box::pin(async move {
            let subject = self.subject(key);
            let pose_subject = format!("{subject}.poses");
            let stream = self
                .js
                .get_or_create_stream(stream::Config {
                    name: self.stream_name(key),
                    subjects: vec![subject.clone()],
                    max_messages: self.replay_log as i64,
                    max_age: Duration::from_secs(24 * 3600),
                    ..Default::default()
                })
                .await
                .map_err(|e| bus_err("stream", e))?;
            let state = stream.get_info().await.map_err(|e| bus_err("stream info", e))?.state;
            let first = state.first_sequence.max(1);
            sink.on_start(first - 1);

            let poses = self.client.subscribe(pose_subject.clone()).await.map_err(|e| bus_err("subscribe", e))?;
            let consumer = stream
                .create_consumer(consumer::pull::OrderedConfig {
                    filter_subject: subject.clone(),
                    deliver_policy: consumer::DeliverPolicy::All,
                    ..Default::default()
                })
                .await
                .map_err(|e| bus_err("consumer", e))?;
            let mut messages = consumer.messages().await.map_err(|e| bus_err("consumer", e))?;

            let (applied_tx, mut applied) = watch::channel(first - 1);
            let event_sink = sink.clone();
            let events = tokio::spawn(async move {
                while let Some(msg) = messages.next().await {
                    let msg = match msg {
                        Ok(m) => m,
                        Err(e) => {
                            tracing::warn!(error = %e, "session event stream error");
                            continue;
                        }
                    };
                    let Ok(seq) = msg.info().map(|i| i.stream_sequence) else { continue };
                    match BusEvent::decode(msg.payload.as_ref()) {
                        Ok(ev) => event_sink.on_event(seq, &ev),
                        Err(e) => tracing::warn!(error = %e, seq, "undecodable session event skipped"),
                    }
                    let _ = applied_tx.send(seq);
                }
            });
            let pose_task = tokio::spawn(async move {
                let mut poses = poses;
                while let Some(msg) = poses.next().await {
                    if let Ok(p) = pb::ParticipantPose::decode(msg.payload.as_ref()) {
                        sink.on_pose(&p);
                    }
                }
            });
            let topic = NatsTopic {
                js: self.js.clone(),
                client: self.client.clone(),
                subject,
                pose_subject,
                tasks: Mutex::new(vec![events, pose_task]),
            };
            // Replay what the stream retains before anyone is attached.
            let last = state.last_sequence;
            let caught_up = tokio::time::timeout(CATCH_UP, applied.wait_for(|s| *s >= last)).await;
            if !matches!(caught_up, Ok(Ok(_))) {
                topic.close();
                return Err(Error::Bus(format!("could not replay session stream up to seq {last}")));
            }
            let topic: Arc<dyn Topic> = Arc::new(topic);
            Ok(topic)
        })
    }

    fn publish_if_live<'a>(&'a self, key: &'a str, event: BusEvent) -> BoxFuture<'a, Result<Option<u64>, Error>> {
        Box::pin(async move {
            // A session is live somewhere iff a replica created its stream;
            // publishing to a subject no stream captures gets no ack.
            let name = self.stream_name(key);
            if self.js.get_stream(&name).await.is_err() {
                return Ok(None);
            }
            let ack = self
                .js
                .publish(self.subject(key), event.encode_to_vec().into())
                .await
                .map_err(|e| bus_err("publish", e))?
                .await
                .map_err(|e| bus_err("publish ack", e))?;
            Ok(Some(ack.sequence))
        })
    }
}

#[derive(Debug)]
struct NatsTopic {
    js: jetstream::Context,
    client: async_nats::Client,
    subject: String,
    pose_subject: String,
    tasks: Mutex<Vec<JoinHandle<()>>>,
}

impl Topic for NatsTopic {
    fn publish(&self, event: BusEvent) -> BoxFuture<'_, Result<u64, Error>> {
        Box::pin(async move {
            let ack = self
                .js
                .publish(self.subject.clone(), event.encode_to_vec().into())
                .await
                .map_err(|e| bus_err("publish", e))?
                .await
                .map_err(|e| bus_err("publish ack", e))?;
            Ok(ack.sequence)
        })
    }

    fn publish_pose(&self, pose: pb::ParticipantPose) -> BoxFuture<'_, Result<(), Error>> {
        Box::pin(async move {
            self.client
                .publish(self.pose_subject.clone(), pose.encode_to_vec().into())
                .await
                .map_err(|e| bus_err("publish pose", e))
        })
    }

    fn close(&self) {
        for t in self.tasks.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
            t.abort();
        }
    }
}
