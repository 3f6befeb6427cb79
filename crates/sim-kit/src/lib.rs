//! The SIM service kit: what every SIM server shares.
//!
//! - [`env`]: every `SIM_*` environment variable name, as constants.
//! - [`config`]: the command-line/env options common to all servers.
//! - [`telemetry`]: tracing initialisation (human or JSON logs).
//! - [`server`]: the tower layer stack, health, reflection and graceful shutdown.
//! - [`principal`]: the caller identity the gateway signs and backends verify.
//! - [`policy`]: the one authorization policy (method × role), as data.
//! - [`names`]: AIP-122 resource-name parsing.
//! - [`convert`]: validated conversion between API messages and nalgebra types.
//! - [`service_error`]: the one error contract and its mapping to `Status`.

pub mod config;
pub mod convert;
pub use sim_env as env;
pub mod limits;
pub mod names;
pub mod policy;
pub mod principal;
pub mod probe;
pub mod server;
pub mod service_error;
pub mod telemetry;

pub use config::ServerArgs;
pub use principal::{Principal, Role};
pub use server::{ServeOptions, serve};
pub use tokio_util::sync::CancellationToken;
