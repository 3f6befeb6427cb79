//! `sim-bench`: benchmark commands. Each prints progress and, as its last
//! line, one JSON object with its figures (copied into BENCHMARKS.md).
//!
//! ```text
//! sim-bench localization --dataset DIR [--features orb|sift|xfeat]
//! sim-bench localization --focal-error
//! sim-bench segmentation (--dataset DIR | --rendered-defects) [--backend NAME] [--also NAME..]
//! sim-bench session --participants N --sessions S --hz H --seconds T
//! sim-bench asset [--annotations 100000] [--compare 10000]
//! ```

mod asset;
mod localization;
mod localization_focal;
mod segmentation;
mod segmentation_defects;
mod session;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "sim-bench", about = "SIM benchmark commands (run with --release)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Anchors from even frames, localize odd frames through the service.
    Localization(localization::Args),
    /// The standard click protocol through the Segment RPC.
    Segmentation(segmentation::Args),
    /// Pose and annotation fan-out through real Join streams.
    Session(session::Args),
    /// Asset-manager reads: export of a huge inspection, compare of two large ones.
    Asset(asset::Args),
}

/// mimalloc instead of glibc malloc: gRPC streaming allocates many small
/// buffers (protobuf messages, HTTP/2 frames) on every worker thread, and
/// glibc's arenas serialise them (session fan-out p99 4x lower, BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Localization(a) => localization::run(a).await,
        Command::Segmentation(a) => segmentation::run(a).await,
        Command::Session(a) => session::run(a).await,
        Command::Asset(a) => asset::run(a).await,
    }
}
