//! `simctl`: the SIM command-line client. Talks to the gateway with a bearer
//! token (flags > `SIM_TOKEN`/`SIM_ENDPOINT` > config file, see
//! [`config`]). Output is a table for people or `--json` (one JSON document)
//! for scripts. Exit codes are stable (see [`exit`]).

mod cli;
mod client;
mod commands;
mod config;
mod exit;
mod json;
mod table;
mod upload;

use clap::Parser;

#[tokio::main(flavor = "current_thread")]
async fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    match commands::run(args).await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("simctl: error: {e}");
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
