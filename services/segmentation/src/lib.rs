//! The segmentation and measurement service (thesis Ch. 3, §4.4): seeded
//! interactive segmentation and ray-cast measurement of defect boundaries.
//!
//! Requests are fully validated here ([`validate`]). `Measure` ray casts the
//! boundary onto the request's mesh ([`measure`], Algorithm 1, Eq. 3.1-3.5) and
//! optionally stores the result as an annotation ([`store`]); `Segment` still
//! answers `UNIMPLEMENTED`.

pub mod error;
pub mod measure;
pub mod proto_conv;
pub mod service;
pub mod store;
pub mod validate;

use clap::Parser;
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::segmentation_service_server::SegmentationServiceServer;

pub use error::Error;

/// Segmentation service configuration.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim-segmentation", about = "SIM segmentation and measurement service")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,

    /// Address to listen on.
    #[arg(long, env = env::SEGMENTATION_ADDR, default_value = "127.0.0.1:50054")]
    pub listen: String,

    /// Map store URL (site meshes, stored annotations).
    #[arg(long, env = env::MAP_STORE_URL, default_value = "http://127.0.0.1:50052")]
    pub map_store_url: String,

    /// Largest decoded image, pixels (larger ones get RESOURCE_EXHAUSTED).
    #[arg(long, env = env::MAX_IMAGE_PIXELS, default_value_t = 40_000_000)]
    pub max_image_pixels: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self::parse_from(["sim-segmentation"])
    }
}

/// Builds the segmentation server.
pub fn build(config: &Config, verifier: Verifier) -> SimServer {
    let svc = service::Segmentation::new(verifier, config);
    SimServer::new("segmentation", config.server.serve_options())
        .add_service(SegmentationServiceServer::new(svc).max_decoding_message_size(config.server.max_message_bytes))
}

/// Runs the service until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
