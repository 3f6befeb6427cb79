//! `sim-map-store`. `sim-map-store probe` checks a running server's health (containers).

use clap::Parser;

/// mimalloc instead of glibc malloc: gRPC streaming allocates many small
/// buffers (protobuf messages, HTTP/2 frames) on every worker thread, and
/// glibc's arenas serialise them (session fan-out p99 4x lower, BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> anyhow::Result<std::process::ExitCode> {
    if let Some(code) = sim_kit::probe::maybe_probe(sim_kit::env::MAP_STORE_ADDR, "127.0.0.1:50052").await {
        return Ok(code);
    }
    sim_map_store::run(sim_map_store::Config::parse()).await?;
    Ok(std::process::ExitCode::SUCCESS)
}
