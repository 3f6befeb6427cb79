//! The session service (thesis §5.4 synchronization module, §4.5 robot
//! control): one bidirectional `Join` stream per participant; every spatial
//! value a participant sends is in its local frame m_i, held in the reference
//! map frame m_r, and delivered to each participant in its own frame.
//!
//! - [`connection`]: one stream: hello, poses, alignment, errors on the stream.
//! - [`ops`]: annotation operations through the map store; robot targets/status.
//! - [`session`]: a session's state folded from its events, replay log, members.
//! - [`outbox`]: bounded per-participant queues with coalescing pose slots.
//! - [`bus`]: fan-out between replicas: [`bus::InProcessBus`] or [`nats::NatsBus`].
//! - [`notify`]: `NotifySiteChange`: panoramas and superseded alignments to live sessions.
//! - [`frames`]: the frame conversions; [`validate`]: message validation.
//! - [`store`]: the map store calls, on `sim_client`.

pub mod bus;
mod connection;
mod error;
mod frames;
mod hub;
pub mod nats;
mod notify;
mod ops;
mod outbox;
mod service;
mod session;
mod store;
mod validate;

use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::session_service_server::SessionServiceServer;

pub use error::Error;
pub use outbox::Stats;

/// Session service configuration.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim-session", about = "SIM session service: live collaboration in one shared frame")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,

    /// Address to listen on.
    #[arg(long, env = sim_kit::env::SESSION_ADDR, default_value = "127.0.0.1:50055")]
    pub listen: String,

    /// Map store URL (inspections, alignments, annotations, panoramas).
    #[arg(long, env = sim_kit::env::MAP_STORE_URL, default_value = "http://127.0.0.1:50052")]
    pub map_store_url: String,

    /// NATS URL for fan-out between replicas (`nats://127.0.0.1:4222`); empty =
    /// in-process bus (one replica).
    #[arg(long, env = sim_kit::env::NATS_URL, default_value = "")]
    pub nats_url: String,

    /// Deployment prefix of NATS subjects and streams (letters, digits, '-', '_').
    #[arg(long, env = sim_kit::env::NATS_PREFIX, default_value = nats::DEFAULT_PREFIX)]
    pub nats_prefix: String,

    /// Events kept per session for resuming clients (`resume_after_seq`); also
    /// the `max_messages` of each session's JetStream stream.
    #[arg(long, env = sim_kit::env::SESSION_REPLAY_LOG, default_value_t = 1024)]
    pub replay_log: usize,

    /// Undelivered events per participant before it is treated as stalled: its
    /// queue is dropped and it gets a fresh snapshot.
    #[arg(long, env = sim_kit::env::SESSION_OUTBOX_EVENTS, default_value_t = 512)]
    pub outbox_events: usize,

    /// Milliseconds between two pose batches to one participant: waiting poses
    /// (the latest of each sender) leave together, so a large session costs
    /// each receiver at most 1000/N messages per second; 0 sends as fast as
    /// the receiver reads.
    #[arg(long, env = sim_kit::env::SESSION_POSE_INTERVAL_MS, default_value_t = 4)]
    pub pose_interval_ms: u64,

    /// Seconds an empty session (no local participant) is kept before its state
    /// and replay log are dropped.
    #[arg(long, env = sim_kit::env::SESSION_IDLE_SECS, default_value_t = 300)]
    pub idle_secs: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self::parse_from(["sim-session"])
    }
}

/// A built server and its counters.
#[derive(Debug)]
pub struct Built {
    pub server: SimServer,
    pub stats: Arc<Stats>,
}

/// Builds the session server with the bus the config names.
pub async fn build(config: &Config, verifier: Verifier) -> Result<SimServer, Error> {
    Ok(build_parts(config, verifier).await?.server)
}

/// Like [`build`], also returning the counters (coalesced poses, resyncs).
pub async fn build_parts(config: &Config, verifier: Verifier) -> Result<Built, Error> {
    let bus: Arc<dyn bus::Bus> = if config.nats_url.is_empty() {
        Arc::new(bus::InProcessBus::with_retention(config.replay_log))
    } else {
        Arc::new(nats::NatsBus::connect_with_prefix(&config.nats_url, config.replay_log, &config.nats_prefix).await?)
    };
    build_with_bus(config, verifier, bus)
}

/// Builds the session server on a given bus (tests share one [`bus::InProcessBus`]
/// between servers to run several replicas in one process).
pub fn build_with_bus(config: &Config, verifier: Verifier, bus: Arc<dyn bus::Bus>) -> Result<Built, Error> {
    let max = config.server.max_message_bytes;
    let secret = sim_client::Secret::new(verifier.secret());
    let store = store::MapStore::new(sim_client::MapStoreClient::connect_lazy(&config.map_store_url, secret, max)?);
    let limits = hub::Limits {
        replay_log: config.replay_log.max(1),
        outbox_events: config.outbox_events.max(2),
        pose_interval: Duration::from_millis(config.pose_interval_ms),
        idle: Duration::from_secs(config.idle_secs),
    };
    let hub = hub::Hub::new(store, bus, limits);
    let stats = hub.stats.clone();
    let svc = service::Sessions::new(verifier, hub);
    let server = SimServer::new("session", config.server.serve_options())
        .add_service(SessionServiceServer::new(svc).max_decoding_message_size(max));
    Ok(Built { server, stats })
}

/// Runs the service until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).await?.serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
