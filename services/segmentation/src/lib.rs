//! The segmentation and measurement service (thesis Ch. 3, §4.4): seeded
//! interactive segmentation and ray-cast measurement of defect boundaries.
//!
//! Each call is validate ([`validate`]: the typed request) → the library
//! (`sim-segment` for `Segment`, `sim-measure` for `Measure`) → the response
//! ([`proto_conv`], the one place `sim.v1` messages meet library types).
//! `Measure` ray casts the boundary onto the request's mesh or a site map's
//! PLY mesh asset, read from the map store as the caller ([`map_surface`],
//! loaded once per asset with its BVH), and optionally stores the result as an
//! annotation. `Segment` runs a named backend ([`backends`]) on the blocking
//! pool, keeping decoded images for the next rounds ([`segment`]).

mod backends;
mod error;
mod map_surface;
mod proto_conv;
mod segment;
mod service;
mod validate;

use clap::Parser;
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::segmentation_service_server::SegmentationServiceServer;

pub use error::Error;
/// The segmentation library this service runs, re-exported for clients of the
/// service crate (the demo's click simulation, codecs and metrics).
pub use sim_segment;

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

    /// Segmentation backend for requests that name none (`default`, `grabcut`,
    /// `geo-grabcut`, `geo-grabcut-accurate`, `geodesic`, `superpixel`, `thin`,
    /// or `onnx` with a manifest).
    #[arg(long, env = env::SEGMENTATION_BACKEND, default_value = backends::DEFAULT)]
    pub backend: String,

    /// ONNX model manifest (JSON, see `sim_segment::onnx::Manifest`); enables
    /// the `onnx` backend, loaded on first use.
    #[arg(long, env = env::SEGMENTATION_MODEL_MANIFEST)]
    pub model_manifest: Option<std::path::PathBuf>,

    /// Largest site-map mesh asset (PLY) that `Measure` with `surface = map` loads, bytes.
    #[arg(long, env = env::SEGMENTATION_MAX_MESH_BYTES, default_value_t = 256 * 1024 * 1024)]
    pub max_mesh_bytes: u64,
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
    backends::Backends::new(&config.backend, config.model_manifest.clone())
        .check_default()
        .map_err(anyhow::Error::msg)?;
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
