//! The service images as the tests see them: built once per test process by
//! `scripts/images` from the dev binaries, opened as buildah working
//! containers, and run with `buildah run --isolation chroot` on the host
//! network (no container engine needed; podman cannot start containers on
//! machines with hybrid cgroups, buildah's chroot isolation can).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The five service images (deploy/Dockerfile targets), in start order.
pub const SERVICES: [&str; 5] = ["map-store", "session", "localization", "segmentation", "gateway"];
/// The images that carry OpenCV and ONNX Runtime.
pub const VISION: [&str; 2] = ["localization", "segmentation"];
/// The binaries the image tests need from the dev build (the images' and the demo).
pub const BINARIES: [&str; 6] =
    ["sim-gateway", "sim-map-store", "sim-localization", "sim-segmentation", "sim-session", "sim-demo"];
/// The packages of [`BINARIES`]: `cargo build --bins -p ..` (scripts/test does it before the tests).
pub const PACKAGES: [&str; 6] =
    ["sim-gateway", "sim-map-store", "sim-localization", "sim-segmentation", "sim-session", "sim"];
/// The non-root user every image runs as (deploy/Dockerfile, the Kubernetes securityContext).
pub const UID: u32 = 10001;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// `version` of `[workspace.package]`: the images' tag (dev builds: `<version>-dev`).
pub fn workspace_version() -> String {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let section = text.split("[workspace.package]").nth(1).expect("[workspace.package]");
    let line = section.lines().find(|l| l.trim_start().starts_with("version")).expect("workspace version");
    line.split('"').nth(1).expect("quoted version").to_string()
}

/// Where cargo put this test's binaries (`<target>/debug`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).expect("target/<profile>/deps/<test>").to_path_buf()
}

/// The built images, or `None` (after a skip line) where buildah is absent.
/// Under `CI=true` a missing buildah or a failed build fails the test.
pub fn images() -> Option<&'static Images> {
    static IMAGES: OnceLock<Option<Images>> = OnceLock::new();
    IMAGES.get_or_init(build_images).as_ref()
}

#[derive(Debug)]
pub struct Images {
    /// Tag of every image, `<workspace version>-dev`.
    pub tag: String,
}

impl Images {
    pub fn name(&self, service: &str) -> String {
        format!("localhost/sim/{service}:{}", self.tag)
    }
}

fn buildah_present() -> bool {
    Command::new("buildah").arg("--version").output().is_ok_and(|o| o.status.success())
}

fn build_images() -> Option<Images> {
    if !buildah_present() && !ci() {
        println!("skipped: buildah not installed (scripts/images installs it)");
        return None;
    }
    if let Ok(tag) = std::env::var(sim_kit::env::TEST_IMAGE_TAG) {
        println!("checking the images tagged {tag} as they are (no build)");
        return Some(Images { tag });
    }
    let t = Instant::now();
    // cargo holds the build directory's lock while tests run, so the binaries
    // are built before (scripts/test); a test cannot call cargo.
    let missing: Vec<String> =
        BINARIES.iter().filter(|b| !bin_dir().join(b).is_file()).map(|b| b.to_string()).collect();
    assert!(
        missing.is_empty(),
        "no {missing:?} in {}: build them first: cargo build --bins {}",
        bin_dir().display(),
        PACKAGES.iter().map(|p| format!("-p {p}")).collect::<Vec<_>>().join(" ")
    );
    let out = Command::new("bash")
        .current_dir(root())
        .arg(root().join("scripts/images"))
        .arg("--bin-dir")
        .arg(bin_dir())
        .output()
        .expect("run scripts/images");
    assert!(
        out.status.success(),
        "scripts/images failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        tail(&out.stderr)
    );
    println!("images built in {:.1} s (scripts/images --bin-dir {})", t.elapsed().as_secs_f64(), bin_dir().display());
    Some(Images { tag: format!("{}-dev", workspace_version()) })
}

fn tail(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(40)..].join("\n")
}

fn buildah(args: &[&str]) -> Output {
    let out = Command::new("buildah").args(args).output().expect("run buildah");
    assert!(out.status.success(), "buildah {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// A buildah working container of one image, with its root filesystem mounted.
/// Dropping it removes the container (and any process still running in it).
#[derive(Debug)]
pub struct Container {
    pub service: String,
    pub name: String,
    pub rootfs: PathBuf,
    config: serde_json::Value,
}

impl Container {
    pub fn open(images: &Images, service: &str) -> Container {
        let image = images.name(service);
        let out = buildah(&["from", "--pull-never", "--name", &unique_name(service), &image]);
        let name = String::from_utf8_lossy(&out.stdout).trim().to_string();
        let rootfs = PathBuf::from(String::from_utf8_lossy(&buildah(&["mount", &name]).stdout).trim());
        let inspect = buildah(&["inspect", "--type", "container", &name]);
        let v: serde_json::Value = serde_json::from_slice(&inspect.stdout).expect("buildah inspect json");
        let config = v["OCIv1"]["config"].clone();
        Container { service: service.into(), name, rootfs, config }
    }

    /// The image's ENTRYPOINT.
    pub fn entrypoint(&self) -> Vec<String> {
        self.config["Entrypoint"]
            .as_array()
            .expect("an ENTRYPOINT")
            .iter()
            .map(|s| s.as_str().unwrap().to_string())
            .collect()
    }

    /// The image's USER.
    pub fn user(&self) -> String {
        self.config["User"].as_str().unwrap_or_default().to_string()
    }

    /// The image's ENV.
    pub fn env(&self) -> BTreeMap<String, String> {
        self.config["Env"]
            .as_array()
            .map(Vec::as_slice)
            .unwrap_or_default()
            .iter()
            .filter_map(|e| e.as_str()?.split_once('=').map(|(k, v)| (k.to_string(), v.to_string())))
            .collect()
    }

    fn command(
        &self,
        user: Option<&str>,
        env: &[(String, String)],
        mounts: &[(PathBuf, String)],
        argv: &[String],
    ) -> Command {
        let mut c = Command::new("buildah");
        c.args(["run", "--isolation", "chroot", "--network", "host"]);
        if let Some(u) = user {
            c.args(["--user", u]);
        }
        for (k, v) in env {
            c.arg("--env").arg(format!("{k}={v}"));
        }
        for (host, inside) in mounts {
            c.arg("--volume").arg(format!("{}:{inside}:ro", host.display()));
        }
        c.arg(&self.name).arg("--").args(argv);
        c
    }

    /// Runs `argv` in the container (as the image's user unless `user` is given).
    pub fn run(&self, user: Option<&str>, env: &[(String, String)], argv: &[&str]) -> Output {
        let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        self.command(user, env, &[], &argv).stdin(Stdio::null()).output().expect("buildah run")
    }

    /// Starts the image's entrypoint with `env`, output to `log`.
    pub fn spawn(&self, env: &[(String, String)], mounts: &[(PathBuf, String)], log: &Path) -> Child {
        let out = std::fs::File::create(log).unwrap();
        let err = out.try_clone().unwrap();
        self.command(None, env, mounts, &self.entrypoint())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap()
    }

    /// Files under the root filesystem whose path matches `pred` (symlinks not followed).
    pub fn find(&self, pred: &dyn Fn(&Path) -> bool) -> Vec<PathBuf> {
        let mut hits = Vec::new();
        let mut stack = vec![self.rootfs.clone()];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries.flatten() {
                let path = e.path();
                let rel = Path::new("/").join(path.strip_prefix(&self.rootfs).unwrap());
                if rel.starts_with("/proc") || rel.starts_with("/sys") || rel.starts_with("/dev") {
                    continue;
                }
                let Ok(ft) = e.file_type() else { continue };
                if ft.is_dir() {
                    stack.push(path);
                } else if pred(&rel) {
                    hits.push(rel);
                }
            }
        }
        hits.sort();
        hits
    }

    /// Bytes of all regular files of the root filesystem.
    pub fn rootfs_bytes(&self) -> u64 {
        let mut total = 0;
        let mut stack = vec![self.rootfs.clone()];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries.flatten() {
                let Ok(md) = e.metadata() else { continue };
                if md.is_dir() {
                    stack.push(e.path());
                } else if md.is_file() {
                    total += md.len();
                }
            }
        }
        total
    }
}

impl Drop for Container {
    fn drop(&mut self) {
        let _ = Command::new("buildah").args(["rm", &self.name]).output();
    }
}

fn unique_name(service: &str) -> String {
    format!("sim-test-{service}-{}", &uuid::Uuid::new_v4().simple().to_string()[..8])
}

/// Output of `ldd <path>` inside the container, and the libraries it could not find.
pub fn ldd(c: &Container, path: &str) -> (String, Vec<String>) {
    let out = c.run(Some("0"), &[], &["ldd", path]);
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: ldd {path} failed: {text}", c.service);
    let missing = text.lines().filter(|l| l.contains("not found")).map(|l| l.trim().to_string()).collect();
    (text, missing)
}

/// Processes started by `pid` (its descendants), from /proc.
pub fn descendants(pid: u32) -> Vec<u32> {
    let mut parent_of = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(p) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else { continue };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let Some(ppid) =
            stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok())
        else {
            continue;
        };
        parent_of.push((p, ppid));
    }
    let mut out = vec![];
    let mut frontier = vec![pid];
    while let Some(q) = frontier.pop() {
        for &(p, pp) in &parent_of {
            if pp == q {
                out.push(p);
                frontier.push(p);
            }
        }
    }
    out
}

/// `Key:` of /proc/<pid>/status, first field.
pub fn proc_status(pid: u32, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next())
        .map(str::to_string)
}

/// The process of `exe` among the descendants of `pid` (waits up to 10 s for it).
pub fn service_process(pid: u32, exe: &str) -> Option<u32> {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        for p in descendants(pid) {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            if cmd.split(|b| *b == 0).next() == Some(exe.as_bytes()) {
                return Some(p);
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    None
}

/// Sends `signal` to `pid` (a process this test started).
pub fn signal(pid: u32, signal: &str) {
    let _ = Command::new("kill").arg(format!("-{signal}")).arg(pid.to_string()).output();
}

/// A free TCP port on 127.0.0.1 (bound and released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// What docker-compose.yml gives one service: its environment and its bind mounts.
#[derive(Debug, Clone, Default)]
pub struct ComposeService {
    pub env: BTreeMap<String, String>,
    /// `(host path, container path)` of the read-only bind mounts (named volumes left out).
    pub binds: Vec<(PathBuf, String)>,
}

/// docker-compose.yml as `docker-compose config` resolves it (anchors, merges
/// and `${..}` substituted), with the two required secrets set.
pub fn compose_services(secret: &str, bootstrap: &str) -> BTreeMap<String, ComposeService> {
    let out = Command::new("docker-compose")
        .current_dir(root())
        .env(sim_kit::env::INTERNAL_SECRET, secret)
        .env(sim_kit::env::BOOTSTRAP_TOKEN, bootstrap)
        .args(["-f", "docker-compose.yml", "config"])
        .output()
        .expect("docker-compose (scripts/setup.sh installs it)");
    assert!(out.status.success(), "docker-compose config: {}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_slice(&out.stdout).unwrap();
    let mut all = BTreeMap::new();
    for svc in SERVICES {
        let s = &doc["services"][svc];
        let env = s["environment"].as_mapping().unwrap_or_else(|| panic!("{svc}: environment"));
        let env = env
            .iter()
            .map(|(k, v)| {
                let v = match v {
                    serde_yaml_ng::Value::String(s) => s.clone(),
                    other => serde_yaml_ng::to_string(other).unwrap().trim().to_string(),
                };
                (k.as_str().unwrap().to_string(), v)
            })
            .collect();
        let binds = s["volumes"]
            .as_sequence()
            .map(Vec::as_slice)
            .unwrap_or_default()
            .iter()
            .filter_map(|v| {
                let parts: Vec<&str> = v.as_str()?.split(':').collect();
                (parts.len() == 3 && parts[0].starts_with('/') && parts[2] == "ro")
                    .then(|| (PathBuf::from(parts[0]), parts[1].to_string()))
            })
            .collect();
        all.insert(svc.to_string(), ComposeService { env, binds });
    }
    all
}
