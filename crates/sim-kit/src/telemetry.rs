//! Tracing initialisation. Spans are named `svc.component.op`; messages are
//! lowercase with values in fields (Quickwit's CODE_STYLE).

use tracing_subscriber::{EnvFilter, fmt};

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// Human-readable lines for terminals.
    Human,
    /// One JSON object per line for log collectors.
    Json,
}

/// Installs the global subscriber. Safe to call more than once (later calls are
/// ignored), so tests and the all-in-one binary can share it.
pub fn init(format: LogFormat, filter: &str) {
    let filter = EnvFilter::try_new(filter).unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = fmt().with_env_filter(filter).with_target(true);
    let _ = match format {
        LogFormat::Human => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
}
