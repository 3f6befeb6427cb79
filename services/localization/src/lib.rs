//! The localization service (thesis Ch. 4-5): spatial anchors, single-shot
//! localization (SSL), multi-shot localization of rigs and panoramas (MSL), and
//! recomputation of alignments after a loop closure.
//!
//! Requests are fully validated here ([`validate`]); the vision pipeline that
//! answers them is not built yet, so valid requests get `UNIMPLEMENTED` naming
//! the missing capability — never a made-up pose.

pub mod error;
pub mod service;
pub mod validate;

use clap::Parser;
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::localization_service_server::LocalizationServiceServer;

pub use error::Error;

/// Localization service configuration.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim-localization", about = "SIM localization service: anchors, SSL, MSL, panoramas")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,

    /// Address to listen on.
    #[arg(long, env = env::LOCALIZATION_ADDR, default_value = "127.0.0.1:50053")]
    pub listen: String,

    /// Map store URL (anchors and alignments are stored there).
    #[arg(long, env = env::MAP_STORE_URL, default_value = "http://127.0.0.1:50052")]
    pub map_store_url: String,

    /// Largest decoded image, pixels (larger ones get RESOURCE_EXHAUSTED).
    #[arg(long, env = env::MAX_IMAGE_PIXELS, default_value_t = 40_000_000)]
    pub max_image_pixels: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self::parse_from(["sim-localization"])
    }
}

/// Builds the localization server.
pub fn build(config: &Config, verifier: Verifier) -> SimServer {
    let svc = service::Localization::new(verifier, config.server.max_message_bytes);
    SimServer::new("localization", config.server.serve_options())
        .add_service(LocalizationServiceServer::new(svc).max_decoding_message_size(config.server.max_message_bytes))
}

/// Runs the service until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
