//! Environment variables read only by the session service (the shared ones are
//! in [`sim_kit::env`]). Each is also a CLI flag; flags override variables.

/// NATS server URL for fan-out between replicas (`nats://127.0.0.1:4222`).
/// Empty (the default) = the in-process bus: one replica only.
pub const NATS_URL: &str = "SIM_NATS_URL";
/// First subject token and stream-name prefix on NATS (default `sim`), so
/// deployments sharing one NATS server never see each other's sessions.
pub const NATS_PREFIX: &str = "SIM_NATS_PREFIX";
/// Events kept per session for `resume_after_seq` (default 1024). Also the
/// `max_messages` of each session's JetStream stream with the NATS bus.
pub const REPLAY_LOG: &str = "SIM_SESSION_REPLAY_LOG";
/// Undelivered sequenced events queued per participant before it is treated
/// as stalled: its queue is dropped and it gets a fresh snapshot (default 512).
pub const OUTBOX_EVENTS: &str = "SIM_SESSION_OUTBOX_EVENTS";
/// Seconds an empty session (no local participant) is kept before its state
/// and replay log are dropped (default 300).
pub const IDLE_SECS: &str = "SIM_SESSION_IDLE_SECS";
/// Milliseconds between two pose batches to one participant (default 4).
/// Waiting poses (the latest of each sender) leave together, so a large
/// session costs each receiver at most 1000/N messages per second; 0 sends
/// as fast as the receiver reads.
pub const POSE_INTERVAL_MS: &str = "SIM_SESSION_POSE_INTERVAL_MS";
