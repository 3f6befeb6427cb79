//! Options shared by every SIM server. Each service flattens [`ServerArgs`] into
//! its own `clap` config, so `--help` lists every option with its `SIM_*`
//! variable and default. Precedence: defaults, then variables, then flags.

use std::time::Duration;

use clap::{Args, ValueEnum};

use crate::env;
use crate::server::ServeOptions;
use crate::telemetry::LogFormat;

/// Logging, limits and the internal secret, common to all servers.
#[derive(Debug, Clone, Args)]
pub struct ServerArgs {
    /// Log format.
    #[arg(long, env = env::LOG_FORMAT, value_enum, default_value_t = LogFormatArg::Human)]
    pub log_format: LogFormatArg,

    /// Log filter (tracing env-filter syntax).
    #[arg(long = "log", env = env::LOG, default_value = "info")]
    pub log_filter: String,

    /// Per-request timeout, seconds.
    #[arg(long, env = env::REQUEST_TIMEOUT_SECS, default_value_t = 60)]
    pub request_timeout_secs: u64,

    /// Maximum requests in flight per server.
    #[arg(long, env = env::CONCURRENCY_LIMIT, default_value_t = 256)]
    pub concurrency_limit: usize,

    /// Maximum decoded gRPC message size, bytes.
    #[arg(long, env = env::MAX_MESSAGE_BYTES, default_value_t = 64 * 1024 * 1024)]
    pub max_message_bytes: usize,

    /// Secret shared by the gateway and backends to sign caller identities.
    #[arg(long, env = env::INTERNAL_SECRET, default_value = "", hide_env_values = true)]
    pub internal_secret: String,

    /// Grace period for in-flight calls on shutdown, seconds.
    #[arg(long, env = env::SHUTDOWN_GRACE_SECS, default_value_t = 10)]
    pub shutdown_grace_secs: u64,

    /// Gateway: how long a verified token is trusted before the token table
    /// is asked again, ms; a revoked token stops working on every replica
    /// within this, and open streams of it are closed.
    #[arg(long, env = env::TOKEN_CACHE_MS, default_value_t = 1000)]
    pub token_cache_ms: u64,

    /// Gateway: lifetime of a new token that asks for none, seconds (30 days).
    #[arg(long, env = env::TOKEN_DEFAULT_TTL_SECS, default_value_t = 30 * 24 * 3600)]
    pub token_default_ttl_secs: u64,

    /// Gateway: longest lifetime a new token may ask for, seconds (365 days).
    #[arg(long, env = env::TOKEN_MAX_TTL_SECS, default_value_t = 365 * 24 * 3600)]
    pub token_max_ttl_secs: u64,

    /// Gateway: failed authentications per source address per minute; beyond
    /// it calls from that address are RESOURCE_EXHAUSTED until the minute ends.
    #[arg(long, env = env::AUTH_FAILURES_PER_MINUTE, default_value_t = 60)]
    pub auth_failures_per_minute: u32,
}

/// CLI spelling of [`LogFormat`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormatArg {
    Human,
    Json,
}

impl ServerArgs {
    /// The server stack options these args describe.
    pub fn serve_options(&self) -> ServeOptions {
        ServeOptions {
            request_timeout: Duration::from_secs(self.request_timeout_secs.max(1)),
            concurrency_limit: self.concurrency_limit.max(1),
            max_message_bytes: self.max_message_bytes.max(1024),
            shutdown_grace: Duration::from_secs(self.shutdown_grace_secs),
        }
    }

    /// The chosen log format.
    pub fn log_format(&self) -> LogFormat {
        match self.log_format {
            LogFormatArg::Human => LogFormat::Human,
            LogFormatArg::Json => LogFormat::Json,
        }
    }

    /// The internal secret as bytes; a random per-process secret when unset
    /// (right for the all-in-one `sim` binary and tests, wrong across
    /// containers, where it must be configured).
    pub fn internal_secret_bytes(&self) -> Vec<u8> {
        if self.internal_secret.is_empty() {
            crate::principal::random_secret()
        } else {
            self.internal_secret.as_bytes().to_vec()
        }
    }
}

impl Default for ServerArgs {
    fn default() -> Self {
        Self {
            log_format: LogFormatArg::Human,
            log_filter: "info".into(),
            request_timeout_secs: 60,
            concurrency_limit: 256,
            max_message_bytes: 64 * 1024 * 1024,
            internal_secret: String::new(),
            shutdown_grace_secs: 10,
            token_cache_ms: 1000,
            token_default_ttl_secs: 30 * 24 * 3600,
            token_max_ttl_secs: 365 * 24 * 3600,
            auth_failures_per_minute: 60,
        }
    }
}
