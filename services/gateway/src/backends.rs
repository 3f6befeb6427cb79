//! Connections to the backends and the health watch that mirrors each
//! backend's health into the gateway's own health service.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use tonic::transport::{Channel, Endpoint};
use tonic_health::ServingStatus;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus as PbStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::server::HealthReporter;

use sim_kit::server::LocalService;

use crate::{Config, Error};
use sim_proto::service_names as names;

/// How often backend health is polled.
const HEALTH_INTERVAL: Duration = Duration::from_secs(2);

/// A few lazily connected channels per backend (health is polled through
/// them), and where each backend's proxied calls go.
#[derive(Debug, Clone)]
pub struct Backends {
    pub map_store: Pool,
    pub localization: Pool,
    pub segmentation: Pool,
    pub session: Pool,
}

/// Backends running in the gateway's own process (the all-in-one `sim`
/// binary), called in process instead of over their listeners.
#[derive(Debug, Clone, Default)]
pub struct LocalBackends {
    pub map_store: Option<LocalService>,
    pub localization: Option<LocalService>,
    pub segmentation: Option<LocalService>,
    pub session: Option<LocalService>,
}

/// Where the gateway forwards one backend's calls.
#[derive(Debug, Clone)]
pub enum Upstream {
    /// Over HTTP/2 to the backend's listener.
    Remote(Pool),
    /// To the backend's service stack in this process
    /// ([`sim_kit::server::SimServer::local_service`]): the request and
    /// response bodies are handed over as they are, with no second HTTP/2 hop.
    Local(LocalService),
}

impl Upstream {
    pub(crate) fn new(pool: &Pool, local: Option<&LocalService>) -> Self {
        match local {
            Some(svc) => Self::Local(svc.clone()),
            None => Self::Remote(pool.clone()),
        }
    }
}

/// Several HTTP/2 connections to one backend, handed out round robin per
/// call. Every frame of every stream on one connection goes through that
/// connection's single task: with one connection, a session of 100
/// participants streaming poses through the gateway is serialised on one
/// core (and one stalled read delays every stream); spread over a few, the
/// runtime's workers share the load (Envoy keeps a pool per worker likewise).
#[derive(Debug, Clone)]
pub struct Pool {
    channels: Arc<[Channel]>,
    next: Arc<AtomicUsize>,
}

impl Pool {
    fn connect(url: &str, n: u16) -> Result<Self, Error> {
        let channels = (0..n.max(1)).map(|_| channel(url)).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { channels: channels.into(), next: Arc::new(AtomicUsize::new(0)) })
    }

    /// The channel for the next call.
    pub fn pick(&self) -> Channel {
        let i = self.next.fetch_add(1, Ordering::Relaxed) % self.channels.len();
        self.channels[i].clone()
    }

    /// Number of connections.
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// Always false: a pool has at least one connection.
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }
}

fn channel(url: &str) -> Result<Channel, Error> {
    let ep = Endpoint::from_shared(url.to_string())
        .map_err(|source| Error::BackendUrl { url: url.to_string(), source })?
        .connect_timeout(Duration::from_secs(3))
        .tcp_nodelay(true)
        .http2_keep_alive_interval(Duration::from_secs(20));
    // Lazy: the gateway starts (and reports NOT_SERVING) before its backends.
    Ok(ep.connect_lazy())
}

impl Backends {
    pub fn connect(config: &Config) -> Result<Self, Error> {
        let n = config.backend_connections;
        Ok(Self {
            map_store: Pool::connect(&config.map_store_url, n)?,
            localization: Pool::connect(&config.localization_url, n)?,
            segmentation: Pool::connect(&config.segmentation_url, n)?,
            session: Pool::connect(&config.session_url, n)?,
        })
    }

    /// Polls every backend's `grpc.health.v1` and reports its service through
    /// the gateway's health service.
    pub fn spawn_health_watch(&self, reporter: HealthReporter) {
        let list = [
            (names::MAP_STORE, self.map_store.pick()),
            (names::LOCALIZATION, self.localization.pick()),
            (names::SEGMENTATION, self.segmentation.pick()),
            (names::SESSION, self.session.pick()),
        ];
        tokio::spawn(async move {
            loop {
                for (name, ch) in &list {
                    let mut client = HealthClient::new(ch.clone());
                    let req = HealthCheckRequest { service: (*name).to_string() };
                    let status = match tokio::time::timeout(HEALTH_INTERVAL, client.check(req)).await {
                        Ok(Ok(r)) if r.get_ref().status == PbStatus::Serving as i32 => ServingStatus::Serving,
                        _ => ServingStatus::NotServing,
                    };
                    reporter.set_service_status(*name, status).await;
                }
                tokio::time::sleep(HEALTH_INTERVAL).await;
            }
        });
    }
}
