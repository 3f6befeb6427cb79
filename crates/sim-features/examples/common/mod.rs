//! Shared by the examples.

/// On-CPU time of the calling thread, seconds (robust to other load on the
/// machine; NaN where `/proc/thread-self/schedstat` is missing).
pub fn cpu_time() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-9)
}
