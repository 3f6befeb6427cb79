//! Map store gRPC service: a thin layer over [`sim_store`] implementing
//! `sim.v1.MapStoreService`.
//!
//! Every RPC verifies the signed principal, then validates its request into a
//! typed value (names parsed, the caller's site checked, the payload checked),
//! calls one store function and converts the row (`service.rs` lists every
//! RPC). Errors map to gRPC codes in [`error`], once.

pub mod error;

mod assets;
mod changes;
mod export;
mod service;
mod validate;
mod wire;

use std::sync::Arc;

use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::map_store_service_server::MapStoreServiceServer;
use sim_store::{LocalObjects, Store};

pub use error::Error;

/// Command-line / environment configuration of the map store server.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "sim-map-store", about = "SIM map store gRPC server")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,
    /// Listen address.
    #[arg(long, env = sim_kit::env::MAP_STORE_ADDR, default_value = "127.0.0.1:50052")]
    pub listen: String,
    /// PostgreSQL URL.
    #[arg(long, env = sim_kit::env::DATABASE_URL, default_value = "postgres://sim:sim@127.0.0.1:5432/sim")]
    pub database_url: String,
    /// Maximum pooled database connections.
    #[arg(long, env = sim_kit::env::DATABASE_MAX_CONNECTIONS, default_value_t = 16)]
    pub database_max_connections: u32,
    /// Object store for assets: a local directory (`file:///path` or a path).
    #[arg(long, env = sim_kit::env::OBJECT_STORE, default_value = "./target/sim-objects")]
    pub object_store: String,
}

/// State shared by all RPC handlers.
#[derive(Debug)]
struct Svc {
    store: Store,
    verifier: Verifier,
}

/// The `MapStoreService` implementation. Cheap to clone.
#[derive(Debug, Clone)]
pub struct MapStore(Arc<Svc>);

impl Svc {
    /// The verified caller of `req`.
    fn caller<T>(&self, req: &tonic::Request<T>) -> Result<sim_kit::Principal, Error> {
        Ok(self.verifier.principal(req)?)
    }
}

impl MapStore {
    /// A service over `store`, trusting principals signed for `verifier`.
    pub fn new(store: Store, verifier: Verifier) -> MapStore {
        MapStore(Arc::new(Svc { store, verifier }))
    }
}

/// Opens the store `config` describes: connects, opens the object store and
/// applies migrations.
pub async fn open_store(config: &Config) -> Result<Store, Error> {
    let objects = LocalObjects::open(&config.object_store).await?;
    let store = Store::connect_with(&config.database_url, config.database_max_connections, Arc::new(objects)).await?;
    store.migrate().await?;
    Ok(store)
}

/// Connects, migrates and returns a server with the map store service added.
pub async fn build(config: &Config, verifier: Verifier) -> Result<SimServer, Error> {
    let store = open_store(config).await?;
    Ok(build_with_store(store, verifier, config.server.serve_options()))
}

/// A server over an existing store (shared pool: the all-in-one binary, tests).
pub fn build_with_store(store: Store, verifier: Verifier, options: sim_kit::ServeOptions) -> SimServer {
    let max = options.max_message_bytes;
    add_to(SimServer::new("map-store", options), store, verifier, max)
}

/// Adds the map store service to an existing server (all-in-one binary).
pub fn add_to(server: SimServer, store: Store, verifier: Verifier, max_message_bytes: usize) -> SimServer {
    let svc = MapStoreServiceServer::new(MapStore::new(store, verifier))
        .max_decoding_message_size(max_message_bytes)
        .max_encoding_message_size(max_message_bytes);
    server.add_service(svc)
}

/// Runs the server until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let server = build(&config, verifier).await?;
    let (listener, addr) = sim_kit::server::bind(&config.listen).await?;
    tracing::info!(addr = %addr, "map_store.listening");
    server.serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
