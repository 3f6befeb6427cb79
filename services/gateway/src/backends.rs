//! Connections to the backends and the health watch that mirrors each
//! backend's health into the gateway's own health service.

use std::time::Duration;

use tonic::transport::{Channel, Endpoint};
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::health_check_response::ServingStatus as PbStatus;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::server::HealthReporter;
use tonic_health::ServingStatus;

use crate::{Config, Error};
use sim_proto::service_names as names;

/// How often backend health is polled.
const HEALTH_INTERVAL: Duration = Duration::from_secs(2);

/// One lazily connected channel per backend.
#[derive(Debug, Clone)]
pub struct Backends {
    pub map_store: Channel,
    pub localization: Channel,
    pub segmentation: Channel,
    pub session: Channel,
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
        Ok(Self {
            map_store: channel(&config.map_store_url)?,
            localization: channel(&config.localization_url)?,
            segmentation: channel(&config.segmentation_url)?,
            session: channel(&config.session_url)?,
        })
    }

    /// Polls every backend's `grpc.health.v1` and reports its service through
    /// the gateway's health service.
    pub fn spawn_health_watch(&self, reporter: HealthReporter) {
        let list = [
            (names::MAP_STORE, self.map_store.clone()),
            (names::LOCALIZATION, self.localization.clone()),
            (names::SEGMENTATION, self.segmentation.clone()),
            (names::SESSION, self.session.clone()),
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
