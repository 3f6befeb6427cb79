//! `sim`: the whole SIM backend in one process.

use clap::Parser;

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
