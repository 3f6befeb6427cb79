//! The SIM gateway: the single gRPC endpoint of the system.
//!
//! Every call is authenticated with a bearer token ([`auth`]), checked against
//! the caller's role, and forwarded unchanged to the backend that serves its
//! gRPC service ([`proxy`], a transparent HTTP/2 proxy by service path: no
//! per-RPC copy of the API lives here). The verified principal travels to the
//! backend signed in metadata. Health and reflection for every service are
//! answered here; backend health is polled ([`backends`]). The gateway itself
//! serves `sim.v1.AdminService` (tokens) ([`admin`]).
//!
//! **Architecture Invariant:** the gateway never decodes API messages of the
//! backends; adding an RPC to a backend needs no change here.

mod admin;
mod auth;
pub mod backends;
mod error;
mod proxy;
mod watch;

use std::sync::Arc;

use clap::Parser;
use sim_kit::env;
use sim_kit::server::SimServer;
use sim_proto::v1::admin_service_server::AdminServiceServer;

/// Gateway configuration: defaults, then `SIM_*` variables, then flags.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim-gateway", about = "SIM gateway: the one gRPC endpoint of the system")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,

    /// Address to listen on.
    #[arg(long, env = env::GATEWAY_ADDR, default_value = "127.0.0.1:50051")]
    pub listen: String,

    /// PostgreSQL URL holding the token table.
    #[arg(long, env = env::DATABASE_URL, default_value = "postgres://sim:sim@127.0.0.1:5432/sim")]
    pub database_url: String,

    /// Bootstrap admin bearer token (accepted besides stored tokens; empty = none).
    #[arg(long, env = env::BOOTSTRAP_TOKEN, default_value = "", hide_env_values = true)]
    pub bootstrap_token: String,

    /// Map store backend URL.
    #[arg(long, env = env::MAP_STORE_URL, default_value = "http://127.0.0.1:50052")]
    pub map_store_url: String,

    /// Localization backend URL.
    #[arg(long, env = env::LOCALIZATION_URL, default_value = "http://127.0.0.1:50053")]
    pub localization_url: String,

    /// Segmentation backend URL.
    #[arg(long, env = env::SEGMENTATION_URL, default_value = "http://127.0.0.1:50054")]
    pub segmentation_url: String,

    /// Session backend URL.
    #[arg(long, env = env::SESSION_URL, default_value = "http://127.0.0.1:50055")]
    pub session_url: String,

    /// HTTP/2 connections to each backend; calls are spread over them round
    /// robin. One connection is one connection task, so every frame of every
    /// stream on it is handled on one core at a time; a busy session of
    /// streaming participants needs several.
    #[arg(long, env = env::GATEWAY_BACKEND_CONNECTIONS, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub backend_connections: u16,
}

pub use error::Error;

/// Builds the gateway server. `secret` signs principals for the backends.
pub async fn build(config: &Config, store: sim_store::Store, secret: Vec<u8>) -> Result<SimServer, Error> {
    build_with(config, store, secret, &backends::LocalBackends::default()).await
}

/// [`build`], calling the backends in `local` in process instead of over
/// their URLs (their health is still polled at the URLs).
pub async fn build_with(
    config: &Config,
    store: sim_store::Store,
    secret: Vec<u8>,
    local: &backends::LocalBackends,
) -> Result<SimServer, Error> {
    use backends::Upstream;
    let settings = auth::Settings::from_args(&config.server);
    let auth = Arc::new(auth::Authenticator::new(store, &config.bootstrap_token, secret, settings));
    let b = backends::Backends::connect(config)?;
    let server = SimServer::new("gateway", config.server.serve_options());
    let admin = AdminServiceServer::new(admin::Admin::new(auth.clone(), admin::Lifetimes::from_args(&config.server)))
        .max_decoding_message_size(config.server.max_message_bytes);
    let server = server
        .add_service(admin)
        .add_unreported_service(proxy::Proxy::<proxy::MapStore>::new(
            Upstream::new(&b.map_store, local.map_store.as_ref()),
            auth.clone(),
        ))
        .add_unreported_service(proxy::Proxy::<proxy::Localization>::new(
            Upstream::new(&b.localization, local.localization.as_ref()),
            auth.clone(),
        ))
        .add_unreported_service(proxy::Proxy::<proxy::Segmentation>::new(
            Upstream::new(&b.segmentation, local.segmentation.as_ref()),
            auth.clone(),
        ))
        .add_unreported_service(proxy::Proxy::<proxy::Session>::new(
            Upstream::new(&b.session, local.session.as_ref()),
            auth,
        ));
    b.spawn_health_watch(server.health_reporter());
    Ok(server)
}

/// Runs the gateway until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let store = sim_store::Store::connect(&config.database_url, 4).await?;
    let secret = config.server.internal_secret_bytes();
    let server = build(&config, store, secret).await?;
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    server.serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
