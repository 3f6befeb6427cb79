//! A participant's outgoing queue, the only buffer between the session and
//! one gRPC response stream. Nothing in it is unbounded:
//!
//! - sequenced events and direct replies: a queue of at most `capacity`
//!   messages. When it is full the participant is stalled; the session then
//!   replaces the whole queue with one fresh snapshot ([`Outbox::reset`]).
//! - poses: one slot per sending participant holding only its latest pose; a
//!   newer pose overwrites an undelivered one (counted in [`Stats`]).
//!
//! Pushing never waits, so a stalled client never delays the others.

use std::collections::{HashMap, VecDeque};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use futures::Stream;
use sim_proto::v1 as pb;
use tokio::sync::Notify;
use tonic::Status;

/// Counters of the service, for benchmarks and logs.
#[derive(Debug, Default)]
pub struct Stats {
    /// Poses overwritten in a slot before they were sent (coalesced).
    pub coalesced_poses: AtomicU64,
    /// Poses handed to a response stream.
    pub delivered_poses: AtomicU64,
    /// Stalled participants whose queue was replaced by a snapshot.
    pub resyncs: AtomicU64,
}

impl Stats {
    pub fn coalesced_poses(&self) -> u64 {
        self.coalesced_poses.load(Ordering::Relaxed)
    }
    pub fn delivered_poses(&self) -> u64 {
        self.delivered_poses.load(Ordering::Relaxed)
    }
    pub fn resyncs(&self) -> u64 {
        self.resyncs.load(Ordering::Relaxed)
    }
}

/// The queue is full: the participant does not keep up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Full;

#[derive(Debug, Default)]
struct Inner {
    events: VecDeque<pb::JoinResponse>,
    poses: HashMap<String, pb::ParticipantPose>,
    /// Senders with a pose waiting, oldest first (fair between senders).
    pose_order: VecDeque<String>,
    /// `Some(final status)` once closed; the stream ends after the queue drains.
    closed: Option<Option<Status>>,
}

/// See the module docs.
#[derive(Debug)]
pub struct Outbox {
    inner: Mutex<Inner>,
    notify: Notify,
    capacity: usize,
    stats: Arc<Stats>,
}

/// The response stream of one participant.
pub type ResponseStream = Pin<Box<dyn Stream<Item = Result<pb::JoinResponse, Status>> + Send>>;

impl Outbox {
    pub fn new(capacity: usize, stats: Arc<Stats>) -> Arc<Self> {
        Arc::new(Self { inner: Mutex::new(Inner::default()), notify: Notify::new(), capacity: capacity.max(2), stats })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding this lock leaves plain data behind: keep going.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a message; `Err(Full)` when the participant does not keep up.
    pub fn push(&self, msg: pb::JoinResponse) -> Result<(), Full> {
        let mut inner = self.lock();
        if inner.closed.is_some() {
            return Ok(());
        }
        if inner.events.len() >= self.capacity {
            return Err(Full);
        }
        inner.events.push_back(msg);
        drop(inner);
        self.notify.notify_one();
        Ok(())
    }

    /// A direct reply (ack, error) with seq 0; dropped with a warning if the
    /// participant is stalled (it gets a snapshot on the next event anyway).
    pub fn reply(&self, msg: pb::join_response::Message) {
        if self.push(pb::JoinResponse { seq: 0, message: Some(msg) }).is_err() {
            tracing::warn!("participant stalled, reply dropped");
        }
    }

    /// An in-stream error for `operation_id`.
    pub fn error(&self, err: crate::Error, operation_id: &str) {
        self.reply(pb::join_response::Message::Error(err.to_session_error(operation_id)));
    }

    /// Drops everything queued and queues `msg` (a fresh snapshot) instead.
    pub fn reset(&self, msg: pb::JoinResponse) {
        let mut inner = self.lock();
        inner.events.clear();
        inner.poses.clear();
        inner.pose_order.clear();
        inner.events.push_back(msg);
        drop(inner);
        self.stats.resyncs.fetch_add(1, Ordering::Relaxed);
        self.notify.notify_one();
    }

    /// Offers the latest pose of a participant, replacing an unsent one.
    pub fn offer_pose(&self, pose: pb::ParticipantPose) {
        let mut inner = self.lock();
        if inner.closed.is_some() {
            return;
        }
        let id = pose.participant_id.clone();
        if inner.poses.insert(id.clone(), pose).is_some() {
            self.stats.coalesced_poses.fetch_add(1, Ordering::Relaxed);
        } else {
            inner.pose_order.push_back(id);
        }
        drop(inner);
        self.notify.notify_one();
    }

    /// Ends the stream after what is queued, with `status` as its last item.
    pub fn close(&self, status: Option<Status>) {
        let mut inner = self.lock();
        if inner.closed.is_none() {
            inner.closed = Some(status);
        }
        drop(inner);
        self.notify.notify_one();
    }

    /// Whether the stream was closed (ended, refused, or replaced).
    pub fn is_closed(&self) -> bool {
        self.lock().closed.is_some()
    }

    /// The next item of the response stream, waiting for one.
    async fn next(&self) -> Option<Result<pb::JoinResponse, Status>> {
        loop {
            {
                let mut inner = self.lock();
                if let Some(ev) = inner.events.pop_front() {
                    return Some(Ok(ev));
                }
                while let Some(id) = inner.pose_order.pop_front() {
                    if let Some(p) = inner.poses.remove(&id) {
                        self.stats.delivered_poses.fetch_add(1, Ordering::Relaxed);
                        return Some(Ok(pb::JoinResponse { seq: 0, message: Some(pb::join_response::Message::Pose(p)) }));
                    }
                }
                if let Some(status) = inner.closed.as_mut() {
                    return status.take().map(Err);
                }
            }
            // notify_one stores a permit when nobody waits, so no wakeup is lost.
            self.notify.notified().await;
        }
    }

    /// The response stream draining this outbox.
    pub fn stream(self: Arc<Self>) -> ResponseStream {
        Box::pin(futures::stream::unfold(self, |ob| async move { ob.next().await.map(|item| (item, ob)) }))
    }
}

#[cfg(test)]
mod tests {
    use futures::StreamExt as _;

    use super::*;

    fn pose(id: &str, x: f64) -> pb::ParticipantPose {
        let head = sim_kit::convert::rigid_to_pb("head", "m", &nalgebra::Isometry3::translation(x, 0.0, 0.0));
        pb::ParticipantPose { participant_id: id.into(), pose: Some(pb::PoseSample { head: Some(head), ..Default::default() }) }
    }

    #[tokio::test]
    async fn bounded_queue_coalescing_slots_and_reset() {
        let stats = Arc::new(Stats::default());
        let ob = Outbox::new(2, stats.clone());
        assert!(ob.push(pb::JoinResponse { seq: 1, message: None }).is_ok());
        assert!(ob.push(pb::JoinResponse { seq: 2, message: None }).is_ok());
        assert_eq!(ob.push(pb::JoinResponse { seq: 3, message: None }), Err(Full));
        for x in 0..10 {
            ob.offer_pose(pose("a", f64::from(x)));
        }
        ob.offer_pose(pose("b", 1.0));
        assert_eq!(stats.coalesced_poses(), 9);
        ob.reset(pb::JoinResponse { seq: 9, message: None });
        ob.offer_pose(pose("a", 42.0));
        ob.close(Some(Status::aborted("bye")));
        let items: Vec<_> = ob.clone().stream().collect().await;
        assert_eq!(items.len(), 3, "snapshot, newest pose, final status");
        assert_eq!(items[0].as_ref().map(|r| r.seq).ok(), Some(9));
        assert!(matches!(&items[1], Ok(pb::JoinResponse { message: Some(pb::join_response::Message::Pose(_)), .. })));
        assert!(items[2].is_err());
        assert_eq!(stats.resyncs(), 1);
    }
}
