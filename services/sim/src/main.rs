//! `sim`: the whole SIM backend in one process.

use clap::Parser;

/// mimalloc instead of glibc malloc: gRPC streaming allocates many small
/// buffers (protobuf messages, HTTP/2 frames) on every worker thread, and
/// glibc's arenas serialise them (session fan-out p99 4x lower, BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let config = sim::Config::parse();
    sim_kit::telemetry::init(config.server.log_format(), &config.server.log_filter);
    let stack = sim::Stack::start(&config).await?;
    println!("sim: gateway listening on {}", stack.gateway_addr);
    let shutdown = sim_kit::server::shutdown_on_signal();
    shutdown.cancelled().await;
    stack.stop().await;
    Ok(())
}
