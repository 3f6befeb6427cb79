//! Offline checks of the deployment descriptions and the API: the compose
//! file parses (`docker-compose config`, no engine needed) and the protos pass
//! `buf lint`. Both tools are installed by scripts/setup.sh; without them the
//! tests print a skip line, except under CI=true where they fail.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

fn tool(name: &str, path: Option<String>) -> Option<String> {
    let p = path.unwrap_or_else(|| name.to_string());
    if Command::new(&p).arg("--version").output().is_ok_and(|o| o.status.success()) {
        return Some(p);
    }
    assert!(!ci(), "{name} is required under CI=true (scripts/setup.sh installs it)");
    println!("skipped: {name} not installed (run scripts/test to install it)");
    None
}

#[test]
fn compose_file_is_valid() {
    let Some(dc) = tool("docker-compose", None) else { return };
    let out = Command::new(dc)
        .current_dir(root())
        .env("SIM_INTERNAL_SECRET", "x")
        .env("SIM_BOOTSTRAP_TOKEN", "y")
        .args(["-f", "docker-compose.yml", "config", "-q"])
        .output()
        .expect("run docker-compose");
    assert!(out.status.success(), "docker-compose config failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(root().join("docker-compose.yml")).expect("compose file");
    for svc in ["gateway", "map-store", "localization", "segmentation", "session", "postgis"] {
        assert!(text.contains(&format!("\n  {svc}:")), "compose describes {svc}");
    }
    let dockerfile = std::fs::read_to_string(root().join("deploy/Dockerfile")).expect("Dockerfile");
    for target in ["gateway", "map-store", "localization", "segmentation", "session"] {
        assert!(dockerfile.contains(&format!(" AS {target}\n")), "Dockerfile has target {target}");
    }
}

#[test]
fn protos_pass_buf_lint() {
    let Some(buf) = tool("buf", std::env::var("SIM_BUF").ok()) else { return };
    let out = Command::new(buf).current_dir(root().join("proto")).arg("lint").output().expect("run buf");
    assert!(
        out.status.success(),
        "buf lint failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
