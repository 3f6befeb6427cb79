//! `sim-session`. `sim-session probe` checks a running server's health (containers).

use clap::Parser;

#[tokio::main]
async fn main() -> anyhow::Result<std::process::ExitCode> {
    if let Some(code) = sim_kit::probe::maybe_probe(sim_kit::env::SESSION_ADDR, "127.0.0.1:50055").await {
        return Ok(code);
    }
    sim_session::run(sim_session::Config::parse()).await?;
    Ok(std::process::ExitCode::SUCCESS)
}
