//! The localization service (thesis Ch. 4-5): spatial anchors, single-shot
//! localization (SSL), multi-shot localization of rigs and panoramas (MSL), and
//! recomputation of alignments after a loop closure, over `sim_localize`.
//!
//! Each RPC validates its request into a typed one (`validate`; images are
//! decoded under the pixel budget and checked against their intrinsics before
//! the map store is asked for anything), calls `sim_localize` on the blocking
//! pool and maps the result (`conv`). Behaviour worth knowing:
//! * `FEATURE_TYPE_UNSPECIFIED` means ORB; anchors record the resolved type and
//!   only anchors of the query's feature type are candidates.
//! * A localization that cannot be trusted is a `NOT_LOCALIZED` response with a
//!   `LocalizationFailure` and a message, not an error.
//! * An `Alignment` is stored whenever `device_id` is non-empty and the query
//!   was localized (proto3 cannot tell an unset `store_alignment` from `false`,
//!   so the device id is the trigger; `store_alignment` is not consulted).
//! * Loop closure (`update`) stores recomputed alignments as new alignments
//!   with derived ids (`{id}-lc{n}`), since the map store has no UpdateAlignment;
//!   live sessions are told (`sessions`) which alignments the new ones
//!   supersede, and of every stored panorama.
//! * The map store is called through `sim_client::MapStoreClient` for the
//!   verified caller; decoded anchors are cached by (name, version).

mod conv;
mod error;
mod service;
mod sessions;
mod store;
mod update;
mod validate;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::Parser;
use sim_client::{MapStoreClient, Secret};
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::SimServer;
use sim_localize::{Engine, Extractors, ModelPaths};
use sim_proto::v1::localization_service_server::LocalizationServiceServer;

pub(crate) use error::Error;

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

    /// Session service URL: live sessions are told of stored panoramas and
    /// recomputed alignments (empty = nobody is told).
    #[arg(long, env = env::SESSION_URL, default_value = "")]
    pub session_url: String,

    /// Largest decoded image, pixels (larger ones get RESOURCE_EXHAUSTED).
    #[arg(long, env = env::MAX_IMAGE_PIXELS, default_value_t = 40_000_000)]
    pub max_image_pixels: u64,

    /// Directory of the learned models (`xfeat/xfeat.onnx`,
    /// `xfeat_lighterglue/xfeat_lighterglue.onnx`).
    #[arg(long, env = env::MODELS_DIR, default_value = "../shared/models")]
    pub models_dir: String,

    /// Matcher of XFeat queries that name none: `auto` = mutual NN, and
    /// LighterGlue for an anchor where mutual NN finds too few matches.
    #[arg(long, env = env::LOCALIZATION_XFEAT_MATCHER, value_enum, default_value_t = XFeatMatcher::Auto)]
    pub xfeat_matcher: XFeatMatcher,

    /// Build a map's decoded-anchor cache and retrieval vocabulary when its
    /// anchors are created, not on its first query (`false`: on first query).
    #[arg(long, env = env::LOCALIZATION_WARM_MAPS, default_value_t = true, action = clap::ArgAction::Set)]
    pub warm_maps: bool,
}

/// The configured matcher of XFeat queries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum XFeatMatcher {
    MutualNn,
    Lighterglue,
    Auto,
}

impl XFeatMatcher {
    fn matcher(self) -> sim_localize::Matcher {
        match self {
            XFeatMatcher::MutualNn => sim_localize::Matcher::MutualNn,
            XFeatMatcher::Lighterglue => sim_localize::Matcher::LighterGlue,
            XFeatMatcher::Auto => sim_localize::Matcher::Auto,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Self::parse_from(["sim-localization"])
    }
}

/// Builds the localization server. A map store URL that is not a valid
/// endpoint fails every call with INTERNAL ([`run`] refuses to start).
pub fn build(config: &Config, verifier: Verifier) -> SimServer {
    let engine = Engine::new(Extractors::new(model_paths(config)), config.max_image_pixels);
    let secret = Secret::new(verifier.secret().to_vec());
    let max = config.server.max_message_bytes;
    let store = store::MapStore::new(MapStoreClient::connect_lazy(&config.map_store_url, secret.clone(), max));
    let sessions = sessions::Sessions::new(&config.session_url, secret);
    let svc = service::Localization::new(verifier, max, Arc::new(engine), Arc::new(store), sessions)
        .with_xfeat_matcher(config.xfeat_matcher.matcher())
        .with_warm_maps(config.warm_maps);
    SimServer::new("localization", config.server.serve_options())
        .add_service(LocalizationServiceServer::new(svc).max_decoding_message_size(max))
}

/// The models directory as configured when it exists, else the workspace's
/// `../shared/models` (so tests and benches run from any directory); ONNX
/// Runtime from `ORT_DYLIB_PATH`, else the project-local copy under
/// `.local/ort` if present.
fn model_paths(config: &Config) -> ModelPaths {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut models_dir = PathBuf::from(&config.models_dir);
    if !models_dir.is_dir() {
        let ws = manifest.join("../../../shared/models");
        if ws.is_dir() {
            models_dir = ws;
        }
    }
    let ort_dylib = std::env::var_os(env::ORT_DYLIB_PATH).map(PathBuf::from).or_else(|| {
        let p = manifest.join("../../.local/ort/onnxruntime/capi/libonnxruntime.so.1.31.1");
        p.is_file().then_some(p)
    });
    ModelPaths { models_dir, ort_dylib }
}

/// Runs the service until SIGINT/SIGTERM.
pub async fn run(config: Config) -> anyhow::Result<()> {
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let verifier = Verifier::new(config.server.internal_secret_bytes());
    // A bad map store URL is a configuration error: refuse to start.
    MapStoreClient::connect_lazy(&config.map_store_url, Secret::new(Vec::new()), config.server.max_message_bytes)?;
    let (listener, _) = sim_kit::server::bind(&config.listen).await?;
    build(&config, verifier).serve(listener, sim_kit::server::shutdown_on_signal()).await?;
    Ok(())
}
