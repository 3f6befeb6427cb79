//! The segmentation and measurement service (thesis Ch. 3, §4.4): seeded
//! interactive segmentation and ray-cast measurement of defect boundaries.
//!
//! Requests are fully validated here ([`validate`]). `Measure` ray casts the
//! boundary onto the request's mesh or a site map's PLY mesh asset from the
//! map store ([`map_surface`], loaded once per asset with its BVH) ([`measure`],
//! Algorithm 1, Eq. 3.1-3.5) and optionally stores the result as an annotation
//! ([`store`]); `Segment` runs a seeded backend of `sim-segment` on the blocking
//! pool ([`segment`]), keeping decoded images for the next rounds.

pub mod error;
pub mod map_surface;
pub mod measure;
pub mod proto_conv;
pub mod segment;
pub mod service;
pub mod store;
pub mod validate;

use clap::Parser;
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_proto::v1::segmentation_service_server::SegmentationServiceServer;

pub use error::Error;
/// The segmentation library this service runs, re-exported for clients of the
/// service crate (the demo's click simulation and metrics).
pub use sim_segment;

/// Environment variable: backend used when a `SegmentRequest` names none
/// (`default`, `grabcut`, `geo-grabcut`, `geo-grabcut-accurate`, `geodesic`,
/// `superpixel`, `thin`, or `onnx` with a manifest). Default `default`.
pub const BACKEND_ENV: &str = "SIM_SEGMENTATION_BACKEND";
/// Environment variable: path of an ONNX model JSON manifest (see
/// `sim_segment::onnx::Manifest`); enables the `onnx` backend, loaded on first use.
pub const MODEL_MANIFEST_ENV: &str = "SIM_SEGMENTATION_MODEL_MANIFEST";
/// Environment variable: largest site-map mesh asset `Measure` downloads, bytes.
pub const MAX_MESH_BYTES_ENV: &str = "SIM_SEGMENTATION_MAX_MESH_BYTES";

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

    /// Segmentation backend for requests that name none.
    #[arg(long, env = BACKEND_ENV, default_value = segment::backends::DEFAULT)]
    pub backend: String,

    /// ONNX model manifest (JSON); enables the `onnx` backend.
    #[arg(long, env = MODEL_MANIFEST_ENV)]
    pub model_manifest: Option<std::path::PathBuf>,

    /// Largest site-map mesh asset (PLY) that `Measure` with `surface = map` loads, bytes.
    #[arg(long, env = MAX_MESH_BYTES_ENV, default_value_t = 256 * 1024 * 1024)]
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
    segment::Backends::new(&config.backend, config.model_manifest.clone())
        .check_default()
        .map_err(anyhow::Error::msg)?;
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
