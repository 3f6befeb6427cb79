//! `<binary> probe`: a container health check that asks the server's own
//! `grpc.health.v1` endpoint, so compose and Kubernetes need no extra tool.

use std::time::Duration;

use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

/// If the first CLI argument is `probe`, checks the health of the server
/// listening at `$addr_env` (or `default_addr`) and returns the process exit
/// code (0 serving, 1 otherwise); returns `None` for a normal start.
pub async fn maybe_probe(addr_env: &str, default_addr: &str) -> Option<std::process::ExitCode> {
    if std::env::args().nth(1).as_deref() != Some("probe") {
        return None;
    }
    let addr = std::env::var(addr_env).unwrap_or_else(|_| default_addr.to_string());
    let addr = addr.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]");
    let ok = async {
        let ch = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).ok()?.connect().await.ok()?;
        let resp = HealthClient::new(ch).check(HealthCheckRequest { service: String::new() }).await.ok()?;
        Some(resp.into_inner().status == 1)
    };
    let serving = tokio::time::timeout(Duration::from_secs(3), ok).await.ok().flatten().unwrap_or(false);
    println!("{addr}: {}", if serving { "SERVING" } else { "NOT SERVING" });
    Some(if serving { std::process::ExitCode::SUCCESS } else { std::process::ExitCode::FAILURE })
}
