//! A participant's outgoing queue, the only buffer between the session and
//! one gRPC response stream. Nothing in it is unbounded:
//!
//! - sequenced events and direct replies: a queue of at most `capacity`
//!   messages. When it is full the participant is stalled; the session then
//!   replaces the whole queue with one fresh snapshot ([`Outbox::reset`]).
//! - poses: one slot per sending participant holding only its latest pose; a
//!   newer pose overwrites an undelivered one (counted in [`Stats`]). Waiting
//!   poses leave as one [`pb::PoseBatch`], at most one batch per
//!   `pose_interval` (0 = as soon as the stream asks), so an all-to-all
//!   session of N participants costs each receiver a few messages per frame
//!   instead of N-1 (the message, not the pose, is what costs CPU).
//!
//! Pushing never waits, so a stalled client never delays the others.

use std::collections::{HashMap, VecDeque};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use futures::Stream;
use sim_proto::v1 as pb;
use tokio::sync::Notify;
use tonic::Status;

/// Counters of the service, for benchmarks and logs.
#[derive(Debug, Default)]
pub struct Stats {
    /// Poses overwritten in a slot before they were sent (coalesced).
    pub(crate) coalesced_poses: AtomicU64,
    /// Poses handed to a response stream.
    pub(crate) delivered_poses: AtomicU64,
    /// Pose batches handed to a response stream.
    pub(crate) pose_batches: AtomicU64,
    /// Stalled participants whose queue was replaced by a snapshot.
    pub(crate) resyncs: AtomicU64,
}

impl Stats {
    pub fn coalesced_poses(&self) -> u64 {
        self.coalesced_poses.load(Ordering::Relaxed)
    }
    pub fn delivered_poses(&self) -> u64 {
        self.delivered_poses.load(Ordering::Relaxed)
    }
    pub fn pose_batches(&self) -> u64 {
        self.pose_batches.load(Ordering::Relaxed)
    }
    pub fn resyncs(&self) -> u64 {
        self.resyncs.load(Ordering::Relaxed)
    }
}

/// The queue is full: the participant does not keep up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Full;

#[derive(Debug, Default)]
struct Inner {
    events: VecDeque<pb::JoinResponse>,
    /// The latest undelivered pose per sender, encoded once and shared with
    /// the other receivers in the same frame.
    poses: HashMap<Arc<str>, pb::EncodedPose>,
    /// Senders with a pose waiting, oldest first (fair between senders).
    pose_order: VecDeque<Arc<str>>,
    /// `Some(final status)` once closed; the stream ends after the queue drains.
    closed: Option<Option<Status>>,
    /// When the last pose batch left.
    last_batch: Option<Instant>,
}

/// Most poses in one batch (bounds one message's size: ~100 B per pose).
const MAX_POSES_PER_BATCH: usize = 512;

/// See the module docs.
#[derive(Debug)]
pub(crate) struct Outbox {
    inner: Mutex<Inner>,
    notify: Notify,
    capacity: usize,
    pose_interval: Duration,
    stats: Arc<Stats>,
}

/// The response stream of one participant.
pub(crate) type ResponseStream = Pin<Box<dyn Stream<Item = Result<pb::JoinResponse, Status>> + Send>>;

impl Outbox {
    /// An outbox of at most `capacity` events that sends waiting poses at
    /// most once per `pose_interval`.
    pub(crate) fn new(capacity: usize, pose_interval: Duration, stats: Arc<Stats>) -> Arc<Self> {
        Arc::new(Self {
            inner: Mutex::new(Inner::default()),
            notify: Notify::new(),
            capacity: capacity.max(2),
            pose_interval,
            stats,
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding this lock leaves plain data behind: keep going.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a message; `Err(Full)` when the participant does not keep up.
    pub(crate) fn push(&self, msg: pb::JoinResponse) -> Result<(), Full> {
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
    pub(crate) fn reply(&self, msg: pb::join_response::Message) {
        if self.push(pb::JoinResponse { seq: 0, message: Some(msg) }).is_err() {
            tracing::warn!("participant stalled, reply dropped");
        }
    }

    /// An in-stream error for `operation_id`.
    pub(crate) fn error(&self, err: &crate::Error, operation_id: &str) {
        self.reply(pb::join_response::Message::Error(err.to_session_error(operation_id)));
    }

    /// Drops everything queued and queues `msg` (a fresh snapshot) instead.
    pub(crate) fn reset(&self, msg: pb::JoinResponse) {
        let mut inner = self.lock();
        inner.events.clear();
        inner.poses.clear();
        inner.pose_order.clear();
        inner.events.push_back(msg);
        drop(inner);
        self.stats.resyncs.fetch_add(1, Ordering::Relaxed);
        self.notify.notify_one();
    }

    /// Offers the latest pose of participant `from`, replacing an unsent one.
    /// Only the first waiting pose wakes the stream: it then sleeps until the
    /// batch is due, so a busy session does not wake every receiver for every
    /// pose.
    pub(crate) fn offer_pose(&self, from: &Arc<str>, pose: pb::EncodedPose) {
        let mut inner = self.lock();
        if inner.closed.is_some() {
            return;
        }
        if inner.poses.insert(from.clone(), pose).is_some() {
            self.stats.coalesced_poses.fetch_add(1, Ordering::Relaxed);
            return;
        }
        inner.pose_order.push_back(from.clone());
        let first = inner.pose_order.len() == 1;
        drop(inner);
        if first {
            self.notify.notify_one();
        }
    }

    /// Ends the stream after what is queued, with `error` (as a status) as its last item.
    pub(crate) fn close(&self, error: Option<crate::Error>) {
        let mut inner = self.lock();
        if inner.closed.is_none() {
            inner.closed = Some(error.map(Status::from));
        }
        drop(inner);
        self.notify.notify_one();
    }

    /// Whether the stream was closed (ended, refused, or replaced).
    pub(crate) fn is_closed(&self) -> bool {
        self.lock().closed.is_some()
    }

    /// The next item of the response stream, waiting for one. Events go
    /// first; then the waiting poses as one batch, once `pose_interval` has
    /// passed since the previous batch.
    async fn next(&self) -> Option<Result<pb::JoinResponse, Status>> {
        loop {
            let wait_until = {
                let mut inner = self.lock();
                if let Some(ev) = inner.events.pop_front() {
                    return Some(Ok(ev));
                }
                let now = Instant::now();
                let due = inner.last_batch.map_or(now, |t| t + self.pose_interval);
                if !inner.pose_order.is_empty() && due <= now {
                    return Some(Ok(self.take_batch(&mut inner, now)));
                }
                if let Some(status) = inner.closed.as_mut() {
                    return status.take().map(Err);
                }
                (!inner.pose_order.is_empty()).then_some(due)
            };
            // notify_one stores a permit when nobody waits, so no wakeup is lost.
            match wait_until {
                Some(due) => {
                    let _ = tokio::time::timeout_at(due.into(), self.notify.notified()).await;
                }
                None => self.notify.notified().await,
            }
        }
    }

    /// Moves up to [`MAX_POSES_PER_BATCH`] waiting poses, oldest sender first,
    /// into one message.
    fn take_batch(&self, inner: &mut Inner, now: Instant) -> pb::JoinResponse {
        let n = inner.pose_order.len().min(MAX_POSES_PER_BATCH);
        let mut encoded = Vec::with_capacity(n);
        while encoded.len() < n {
            let Some(id) = inner.pose_order.pop_front() else { break };
            if let Some(p) = inner.poses.remove(&id) {
                encoded.push(p);
            }
        }
        inner.last_batch = Some(now);
        self.stats.delivered_poses.fetch_add(encoded.len() as u64, Ordering::Relaxed);
        self.stats.pose_batches.fetch_add(1, Ordering::Relaxed);
        pb::JoinResponse {
            seq: 0,
            message: Some(pb::join_response::Message::Poses(pb::PoseBatch { poses: vec![], encoded })),
        }
    }

    /// The response stream draining this outbox.
    pub(crate) fn stream(self: Arc<Self>) -> ResponseStream {
        Box::pin(futures::stream::unfold(self, |ob| async move { ob.next().await.map(|item| (item, ob)) }))
    }
}

#[cfg(test)]
mod tests {
    use futures::StreamExt as _;

    use super::*;

    fn pose(id: &str, x: f64) -> (Arc<str>, pb::EncodedPose) {
        let head = sim_kit::convert::rigid_to_pb("head", "m", &nalgebra::Isometry3::translation(x, 0.0, 0.0));
        (
            Arc::from(id),
            pb::EncodedPose::new(&pb::ParticipantPose {
                participant_id: id.into(),
                pose: Some(pb::PoseSample { head: Some(head), ..Default::default() }),
            }),
        )
    }

    fn offer(ob: &Outbox, (id, p): (Arc<str>, pb::EncodedPose)) {
        ob.offer_pose(&id, p);
    }

    /// The poses of a batch as a client decodes them.
    fn decoded(b: &pb::PoseBatch) -> Vec<pb::ParticipantPose> {
        b.encoded.iter().map(|e| e.decode().expect("valid encoding")).chain(b.poses.iter().cloned()).collect()
    }

    #[tokio::test]
    async fn bounded_queue_coalescing_slots_and_reset() {
        let stats = Arc::new(Stats::default());
        let ob = Outbox::new(2, Duration::ZERO, stats.clone());
        assert!(ob.push(pb::JoinResponse { seq: 1, message: None }).is_ok());
        assert!(ob.push(pb::JoinResponse { seq: 2, message: None }).is_ok());
        assert_eq!(ob.push(pb::JoinResponse { seq: 3, message: None }), Err(Full));
        for x in 0..10 {
            offer(&ob, pose("a", f64::from(x)));
        }
        offer(&ob, pose("b", 1.0));
        assert_eq!(stats.coalesced_poses(), 9);
        ob.reset(pb::JoinResponse { seq: 9, message: None });
        offer(&ob, pose("a", 42.0));
        ob.close(Some(crate::Error::Replaced));
        let items: Vec<_> = ob.clone().stream().collect().await;
        assert_eq!(items.len(), 3, "snapshot, newest pose, final status");
        assert_eq!(items[0].as_ref().map(|r| r.seq).ok(), Some(9));
        match &items[1] {
            Ok(pb::JoinResponse { message: Some(pb::join_response::Message::Poses(b)), .. }) => {
                let poses = decoded(b);
                assert_eq!(poses.len(), 1);
                assert_eq!(
                    poses[0].pose.as_ref().and_then(|p| p.head.as_ref()).and_then(|h| h.translation).map(|t| t.x),
                    Some(42.0)
                );
            }
            other => panic!("expected a pose batch, got {other:?}"),
        }
        assert!(items[2].is_err());
        assert_eq!(stats.resyncs(), 1);
    }

    #[tokio::test]
    async fn waiting_poses_leave_as_one_batch_per_interval() {
        let stats = Arc::new(Stats::default());
        let ob = Outbox::new(8, Duration::from_millis(40), stats.clone());
        offer(&ob, pose("a", 1.0));
        let mut stream = ob.clone().stream();
        let first = stream.next().await;
        assert!(
            matches!(first, Some(Ok(pb::JoinResponse { message: Some(pb::join_response::Message::Poses(ref b)), .. })) if b.len() == 1)
        );
        // Within the interval: three senders, one of them twice.
        let t0 = Instant::now();
        for (id, x) in [("a", 2.0), ("b", 1.0), ("c", 1.0), ("a", 3.0)] {
            offer(&ob, pose(id, x));
        }
        // An event is not held back by the pose interval.
        ob.push(pb::JoinResponse { seq: 5, message: None }).ok();
        assert_eq!(stream.next().await.and_then(Result::ok).map(|r| r.seq), Some(5), "events go before waiting poses");
        match stream.next().await {
            Some(Ok(pb::JoinResponse { message: Some(pb::join_response::Message::Poses(b)), .. })) => {
                let poses = decoded(&b);
                let ids: Vec<_> = poses.iter().map(|p| p.participant_id.as_str()).collect();
                assert_eq!(ids, ["a", "b", "c"], "one pose per sender, oldest sender first");
            }
            other => panic!("expected a pose batch, got {other:?}"),
        }
        assert!(t0.elapsed() >= Duration::from_millis(35), "the second batch waits for the interval");
        assert_eq!((stats.delivered_poses(), stats.pose_batches(), stats.coalesced_poses()), (4, 2, 1));
    }
}
