//! `sim-segmentation`. `sim-segmentation probe` checks a running server's health (containers).

use clap::Parser;

/// mimalloc instead of glibc malloc: gRPC streaming allocates many small
/// buffers (protobuf messages, HTTP/2 frames) on every worker thread, and
/// glibc's arenas serialise them (session fan-out p99 4x lower, BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> anyhow::Result<std::process::ExitCode> {
    if let Some(code) = sim_kit::probe::maybe_probe(sim_kit::env::SEGMENTATION_ADDR, "127.0.0.1:50054").await {
        return Ok(code);
    }
    sim_segmentation::run(sim_segmentation::Config::parse()).await?;
    Ok(std::process::ExitCode::SUCCESS)
}
