//! The service images, built by `scripts/images` (once per run, from the dev
//! binaries), checked from the inside: every library of each binary resolves in
//! its own root filesystem, the entrypoint answers `--help` and `probe`, the
//! process runs as the non-root user, no compiler or header is in a runtime
//! image; then the whole stack runs from the images (buildah's chroot
//! isolation, host network, the test PostgreSQL) and the demo passes through
//! its gateway with the environment docker-compose.yml gives each service.
//! Without buildah the tests print a skip line; under CI=true they fail.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use sim_tests::images::{self, Container, SERVICES, UID, VISION};

fn check_image(service: &str) {
    let Some(imgs) = images::images() else { return };
    let c = Container::open(imgs, service);
    let entry = c.entrypoint();
    let exe = format!("/usr/local/bin/sim-{service}");
    assert_eq!(entry, std::slice::from_ref(&exe), "{service}: ENTRYPOINT");

    // Non-root: the image's USER, and what a process started in it is.
    assert_eq!(c.user(), format!("{UID}:{UID}"), "{service}: USER");
    let id = c.run(None, &[], &["id", "-u"]);
    assert_eq!(String::from_utf8_lossy(&id.stdout).trim(), UID.to_string(), "{service}: runs as uid {UID}");

    // Every dynamic library resolves inside the image.
    let (text, missing) = images::ldd(&c, &exe);
    assert!(missing.is_empty(), "{service}: unresolved libraries of {exe}: {missing:?}\n{text}");
    let vision = VISION.contains(&service);
    assert_eq!(text.contains("libopencv_core"), vision, "{service}: OpenCV linked only by the vision services\n{text}");
    let env = c.env();
    if vision {
        let ort = env.get(sim_kit::env::ORT_DYLIB_PATH).expect("vision images set ORT_DYLIB_PATH");
        let (text, missing) = images::ldd(&c, ort);
        assert!(missing.is_empty(), "{service}: unresolved libraries of {ort}: {missing:?}\n{text}");
        assert!(env.contains_key(sim_kit::env::MODELS_DIR), "{service}: the models' mount point is set");
    } else {
        let vision_files = c.find(&|p| {
            let name = p.file_name().unwrap().to_string_lossy();
            name.starts_with("libopencv") || name.starts_with("libonnxruntime")
        });
        assert!(
            vision_files.is_empty(),
            "{service}: no OpenCV/ONNX Runtime outside the vision images: {vision_files:?}"
        );
    }

    // The entrypoint runs: --help, and probe (nothing listens on a free port: NOT SERVING, exit 1).
    let help = c.run(None, &[], &[&exe, "--help"]);
    let help_text = String::from_utf8_lossy(&help.stdout);
    assert!(help.status.success() && help_text.contains("Usage"), "{service} --help: {help:?}");
    let addr_var = format!("SIM_{}_ADDR", service.replace('-', "_").to_uppercase());
    assert!(env.contains_key(&addr_var), "{service}: the image sets {addr_var}");
    let free = format!("127.0.0.1:{}", images::free_port());
    let probe = c.run(None, &[(addr_var, free.clone())], &[&exe, "probe"]);
    assert_eq!(probe.status.code(), Some(1), "{service} probe of a closed port fails: {probe:?}");
    assert!(String::from_utf8_lossy(&probe.stdout).contains(&format!("{free}: NOT SERVING")), "{probe:?}");

    // No compiler, assembler, linker or header in a runtime image.
    let tools =
        ["gcc", "g++", "cc", "c++", "clang", "clang++", "cc1", "cc1plus", "rustc", "cargo", "as", "ld", "ld.bfd"];
    let build_files = c.find(&|p| {
        let name = p.file_name().unwrap().to_string_lossy();
        let in_bin = p.parent().is_some_and(|d| d.ends_with("bin") || d.starts_with("/usr/lib/gcc"));
        (in_bin && tools.contains(&name.as_ref()))
            || p.starts_with("/usr/include")
            || [".h", ".hpp", ".hh", ".hxx"].iter().any(|ext| name.ends_with(ext))
    });
    assert!(build_files.is_empty(), "{service}: build tools or headers in the runtime image: {build_files:?}");

    let bytes = c.rootfs_bytes();
    let binary = std::fs::metadata(c.rootfs.join(exe.trim_start_matches('/'))).unwrap().len();
    println!(
        "image {}: {:.1} MB root filesystem ({:.1} MB of it the stripped binary)",
        imgs.name(service),
        bytes as f64 / 1e6,
        binary as f64 / 1e6
    );
}

#[test]
fn gateway_image_is_complete() {
    check_image("gateway");
}

#[test]
fn map_store_image_is_complete() {
    check_image("map-store");
}

#[test]
fn localization_image_is_complete() {
    check_image("localization");
}

#[test]
fn segmentation_image_is_complete() {
    check_image("segmentation");
}

#[test]
fn session_image_is_complete() {
    check_image("session");
}

/// One service running from its image; stopped (SIGTERM, then SIGKILL) on drop.
struct Running {
    container: Container,
    child: std::process::Child,
    pid: u32,
    env: Vec<(String, String)>,
    log: PathBuf,
}

impl Running {
    fn exe(&self) -> String {
        format!("/usr/local/bin/sim-{}", self.container.service)
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// `<entrypoint> probe` in the service's own image until it reports SERVING.
    fn wait_serving(&mut self) {
        let t = Instant::now();
        loop {
            let out = self.container.run(None, &self.env, &[&self.exe(), "probe"]);
            if out.status.success() {
                return;
            }
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!("{} exited ({status}) before serving:\n{}", self.container.service, self.log());
            }
            assert!(t.elapsed() < Duration::from_secs(90), "{} not serving:\n{}", self.container.service, self.log());
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        images::signal(self.pid, "TERM");
        let t = Instant::now();
        while self.child.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(15) {
            std::thread::sleep(Duration::from_millis(50));
        }
        if self.child.try_wait().ok().flatten().is_none() {
            images::signal(self.pid, "KILL");
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Each service as docker-compose.yml describes it, with compose's host names
/// and ports replaced by this machine's: services on 127.0.0.1 at free ports,
/// the test database, the test NATS server. Every variable is kept.
fn stack_services(db: &str, ports: &BTreeMap<&str, u16>) -> BTreeMap<String, images::ComposeService> {
    let compose = images::compose_services("images-test-secret", sim_tests::BOOTSTRAP);
    let nats = std::env::var(sim_kit::env::TEST_NATS_URL)
        .or_else(|_| std::env::var(sim_kit::env::NATS_URL))
        .unwrap_or_else(|_| "nats://127.0.0.1:4222".into());
    let compose_port = |svc: &str| {
        let order = ["gateway", "map-store", "localization", "segmentation", "session"];
        50051 + order.iter().position(|s| *s == svc).unwrap() as u16
    };
    let mut out = BTreeMap::new();
    for (svc, mut compose) in compose {
        for (k, v) in compose.env.iter_mut() {
            for (other, port) in ports {
                *v = v.replace(&format!("http://{other}:{}", compose_port(other)), &format!("http://127.0.0.1:{port}"));
            }
            if *k == format!("SIM_{}_ADDR", svc.replace('-', "_").to_uppercase()) {
                assert_eq!(*v, format!("0.0.0.0:{}", compose_port(&svc)), "{svc}: compose listens on its port");
                *v = format!("127.0.0.1:{}", ports[svc.as_str()]);
            }
            if k == sim_kit::env::DATABASE_URL {
                assert_eq!(v, "postgres://sim:sim@postgis:5432/sim", "{svc}: compose's database");
                *v = db.to_string();
            }
            if k == sim_kit::env::NATS_URL {
                assert_eq!(v, "nats://nats:4222", "{svc}: compose's NATS");
                v.clone_from(&nats);
            }
            for host in ["postgis", "nats", "map-store", "localization", "segmentation", "session", "gateway"] {
                let named = v.contains(&format!("//{host}:")) || v.contains(&format!("@{host}:"));
                assert!(!named, "{svc}: {k}={v} still names the compose host {host}");
            }
        }
        out.insert(svc, compose);
    }
    out
}

/// The memory request of a service's Deployment (deploy/kubernetes/<service>.yaml), bytes.
fn memory_request(service: &str) -> u64 {
    let path = images::root().join(format!("deploy/kubernetes/{service}.yaml"));
    let text = std::fs::read_to_string(&path).unwrap();
    let deployment = serde_yaml_ng::Deserializer::from_str(&text)
        .map(|d| <serde_yaml_ng::Value as serde::Deserialize>::deserialize(d).unwrap())
        .find(|d| d["kind"].as_str() == Some("Deployment"))
        .unwrap();
    let q =
        deployment["spec"]["template"]["spec"]["containers"][0]["resources"]["requests"]["memory"].as_str().unwrap();
    let (n, unit) = q.split_at(q.find(|c: char| !c.is_ascii_digit()).unwrap_or(q.len()));
    let n: u64 = n.parse().unwrap();
    n * match unit {
        "Ki" => 1 << 10,
        "Mi" => 1 << 20,
        "Gi" => 1 << 30,
        "" => 1,
        other => panic!("{service}: memory unit {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stack_from_images_runs_the_demo() {
    let Some(imgs) = tokio::task::spawn_blocking(images::images).await.unwrap() else { return };
    let db = sim_tests::fresh_database().await;
    let ports: BTreeMap<&str, u16> = SERVICES.iter().map(|s| (*s, images::free_port())).collect();
    let services = stack_services(&db, &ports);
    for (svc, c) in &services {
        for (host, _) in &c.binds {
            if !host.is_dir() {
                assert!(std::env::var("CI").as_deref() != Ok("true"), "{} is required under CI=true", host.display());
                println!("skipped: no data ({svc} mounts {}, set SIM_MODELS_DIR)", host.display());
                return;
            }
        }
    }
    let logs = std::env::temp_dir().join(format!("sim-images-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&logs).unwrap();
    let mut running: Vec<Running> = Vec::new();
    for svc in SERVICES {
        let compose = services[svc].clone();
        let env: Vec<(String, String)> = compose.env.into_iter().collect();
        let container = tokio::task::spawn_blocking(move || Container::open(imgs, svc)).await.unwrap();
        if let Some(inside) = container.env().get(sim_kit::env::MODELS_DIR) {
            assert!(compose.binds.iter().any(|(_, c)| c == inside), "{svc}: compose mounts the models at {inside}");
        }
        let log = logs.join(format!("{svc}.log"));
        let child = container.spawn(&env, &compose.binds, &log);
        let exe = format!("/usr/local/bin/sim-{svc}");
        let child_pid = child.id();
        let pid = tokio::task::spawn_blocking(move || images::service_process(child_pid, &exe)).await.unwrap();
        let Some(pid) = pid else {
            panic!("{svc} did not start from its image:\n{}", std::fs::read_to_string(&log).unwrap_or_default())
        };
        let mut r = Running { container, child, pid, env, log };
        r = tokio::task::spawn_blocking(move || {
            r.wait_serving();
            r
        })
        .await
        .unwrap();
        running.push(r);
    }

    // Each service process runs as the non-root user.
    for r in &running {
        let uid = images::proc_status(r.pid, "Uid").unwrap();
        assert_eq!(uid, UID.to_string(), "{}: process uid", r.container.service);
    }

    // Health of every backend through the gateway.
    let gateway = format!("http://127.0.0.1:{}", ports["gateway"]);
    let channel = tonic::transport::Channel::from_shared(gateway.clone()).unwrap().connect().await.unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    for s in [
        "",
        "sim.v1.MapStoreService",
        "sim.v1.LocalizationService",
        "sim.v1.SegmentationService",
        "sim.v1.SessionService",
    ] {
        let r = health.check(tonic_health::pb::HealthCheckRequest { service: s.into() }).await.unwrap();
        assert_eq!(r.into_inner().status, 1, "gateway reports {s:?} SERVING");
    }

    // The demo through the gateway: map store, segmentation, measurement, localization, session.
    let report = logs.join("report.json");
    let mut demo = std::process::Command::new(images::bin_dir().join("sim-demo"));
    demo.args(["--gateway", &gateway, "--token", sim_tests::BOOTSTRAP, "--report"]).arg(&report);
    let demo = tokio::task::spawn_blocking(move || demo.output().expect("run sim-demo")).await.unwrap();
    let demo_out = String::from_utf8_lossy(&demo.stdout).to_string() + &String::from_utf8_lossy(&demo.stderr);
    // Memory of each service after the demo (peak and current resident set), also when it failed.
    let mut peaks = Vec::new();
    for r in &running {
        let kb = |k| images::proc_status(r.pid, k).and_then(|v| v.parse::<u64>().ok()).unwrap_or_default();
        let request = memory_request(&r.container.service);
        println!(
            "memory {:<12} peak RSS {:>6.1} MiB, RSS after the demo {:>6.1} MiB (Kubernetes request {} MiB)",
            r.container.service,
            kb("VmHWM") as f64 / 1024.0,
            kb("VmRSS") as f64 / 1024.0,
            request >> 20
        );
        peaks.push((r.container.service.clone(), kb("VmHWM") * 1024, request));
    }
    let logs_text = || running.iter().map(|r| format!("--- {}\n{}", r.container.service, r.log())).collect::<String>();
    assert!(demo.status.success(), "demo failed:\n{demo_out}\n{}", logs_text());
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["ok"], serde_json::json!(true), "{report:#}");
    let steps: Vec<&str> = report["steps"].as_array().unwrap().iter().filter_map(|s| s["step"].as_str()).collect();
    for step in ["health", "map_store", "segment", "measure", "localization", "session"] {
        assert!(steps.contains(&step), "demo step {step} ran: {steps:?}");
    }
    println!("demo through the images' gateway: ok in {:.1} s", report["elapsed_s"].as_f64().unwrap_or_default());
    for (svc, peak, request) in peaks {
        assert!(peak <= request, "{svc}: peak RSS {} MiB under the demo exceeds its memory request", peak >> 20);
    }

    // Stop in reverse order: the gateway first, the map store last.
    while let Some(r) = running.pop() {
        drop(r);
    }
    let _ = std::fs::remove_dir_all(Path::new(&logs));
}
