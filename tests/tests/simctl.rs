//! `simctl` end to end: the real binary (built by this test with cargo if
//! needed) against the whole stack on port 0 with real tokens: resources,
//! upload (progress, resumable re-run), annotation filters as table and
//! JSON, compare, export, tokens, and the exit codes scripts rely on.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sim_proto::v1 as pb;
use sim_tests::*;

/// The simctl binary next to this test's target directory, built once.
fn simctl() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let exe = std::env::current_exe().unwrap();
            let profile_dir = exe.parent().and_then(Path::parent).unwrap().to_path_buf();
            let mut cmd = Command::new(env!("CARGO"));
            cmd.args(["build", "-q", "-p", "sim-cli", "--bin", "simctl"]);
            if profile_dir.file_name().is_some_and(|n| n == "release") {
                cmd.arg("--release");
            }
            let status = cmd.current_dir(env!("CARGO_MANIFEST_DIR")).status().expect("cargo build simctl");
            assert!(status.success(), "building simctl failed");
            profile_dir.join("simctl")
        })
        .clone()
}

struct Ctl<'a> {
    sb: &'a Sandbox,
    token: String,
    home: &'a Path,
}

impl Ctl<'_> {
    fn run(&self, args: &[&str]) -> Output {
        Command::new(simctl())
            .args(args)
            .env(sim_kit::env::ENDPOINT, format!("http://{}", self.sb.stack.gateway_addr))
            .env(sim_kit::env::TOKEN, &self.token)
            .env("HOME", self.home)
            .env_remove(sim_kit::env::CONFIG)
            .env_remove("XDG_CONFIG_HOME")
            .output()
            .unwrap()
    }

    /// Runs, expects exit 0, returns stdout.
    fn ok(&self, args: &[&str]) -> String {
        let o = self.run(args);
        assert!(o.status.success(), "simctl {args:?}: {:?}\n{}", o.status, String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    }

    fn json(&self, args: &[&str]) -> serde_json::Value {
        let mut a = vec!["--json"];
        a.extend_from_slice(args);
        serde_json::from_str(&self.ok(&a)).unwrap()
    }

    /// Runs, expects exit `code`, returns stderr.
    fn fails(&self, code: i32, args: &[&str]) -> String {
        let o = self.run(args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(code), "simctl {args:?}: {err}");
        assert!(err.starts_with("simctl: error: "), "{err}");
        err
    }
}

async fn annotate(sb: &Sandbox, tok: &str, inspection: &str, id: &str, t: pb::DefectType, x: f64, area: f64) {
    sb.map_store()
        .create_annotation(authed(
            tok,
            pb::CreateAnnotationRequest {
                parent: format!("sites/b/inspections/{inspection}"),
                annotation: Some(pb::Annotation {
                    defect_type: t as i32,
                    element: "sites/b/structures/bridge/elements/pier-1".into(),
                    geometry: Some(square(x, 0.0, 0.2)),
                    area_m2: area,
                    condition_state: 2,
                    ..Default::default()
                }),
                annotation_id: id.into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap();
}

// simctl runs as a blocking child process: the stack needs a worker of its own.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simctl_against_the_stack() {
    let sb = Sandbox::start().await;
    let home_dir = std::env::temp_dir().join(format!("simctl-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&home_dir).unwrap();
    let admin = sb.token(pb::Role::Admin, &["*"]).await;
    let ctl = Ctl { sb: &sb, token: admin.clone(), home: &home_dir };

    // Resources.
    let site = ctl.json(&["sites", "create", "b", "--display-name", "Bridge B", "--location", "43.47,-80.54"]);
    assert_eq!(site[0]["name"], "sites/b");
    assert_eq!(site[0]["location"]["latitude"], 43.47);
    ctl.ok(&["structures", "create", "sites/b", "bridge", "--type", "bridge"]);
    ctl.ok(&["structures", "create", "sites/b", "culvert"]);
    ctl.ok(&["structures", "add-element", "sites/b/structures/bridge", "pier-1", "--type", "pier"]);
    ctl.ok(&["maps", "create", "sites/b", "m", "--frame", "m_r"]);
    ctl.ok(&[
        "inspections",
        "create",
        "sites/b",
        "y1",
        "--structure",
        "sites/b/structures/bridge",
        "--map",
        "sites/b/maps/m",
        "--start",
        "2025-06-01T00:00:00Z",
    ]);
    ctl.ok(&[
        "inspections",
        "create",
        "sites/b",
        "y2",
        "--structure",
        "sites/b/structures/bridge",
        "--map",
        "sites/b/maps/m",
        "--start",
        "2026-06-01T00:00:00Z",
    ]);
    ctl.ok(&["inspections", "create", "sites/b", "c1", "--structure", "sites/b/structures/culvert"]);
    let table = ctl.ok(&["inspections", "list", "sites/b", "--structure", "sites/b/structures/bridge"]);
    assert!(table.starts_with("NAME"), "{table}");
    assert_eq!(table.lines().count(), 3, "header + y1 + y2: {table}");
    assert!(table.contains("sites/b/inspections/y2") && table.contains("2026-06-01T00:00:00+00:00"), "{table}");

    // Upload with a progress bar; re-running it sends nothing.
    let file = home_dir.join("Scan 01.ply");
    let bytes: Vec<u8> = (0..3_000_000u32).map(|i| (i % 251) as u8).collect();
    std::fs::write(&file, &bytes).unwrap();
    let up = ctl.ok(&["maps", "upload", "sites/b/maps/m", file.to_str().unwrap()]);
    assert!(up.starts_with("uploaded sites/b/maps/m/assets/scan-01 (3000000 bytes"), "{up}");
    let again = ctl.json(&["maps", "upload", "sites/b/maps/m", file.to_str().unwrap()]);
    assert_eq!((again["sent"].as_bool(), again["size_bytes"].as_i64()), (Some(false), Some(3_000_000)));
    let maps = ctl.json(&["maps", "get", "sites/b/maps/m"]);
    assert_eq!(maps[0]["assets"][0]["media_type"], "application/vnd.ply");
    let back = home_dir.join("back.ply");
    ctl.ok(&["maps", "download", "sites/b/maps/m/assets/scan-01", "-o", back.to_str().unwrap()]);
    assert_eq!(std::fs::read(back).unwrap(), bytes);

    // Annotations through the API, then listed with filters.
    annotate(&sb, &admin, "y1", "a1", pb::DefectType::Spalling, 0.0, 0.10).await;
    annotate(&sb, &admin, "y1", "a2", pb::DefectType::Crack, 3.0, 0.0).await;
    annotate(&sb, &admin, "y2", "b1", pb::DefectType::Spalling, 0.01, 0.20).await;
    annotate(&sb, &admin, "y2", "b2", pb::DefectType::Corrosion, 6.0, 0.05).await;
    // ... and recorded with simctl (the demo's way).
    let made = ctl.json(&[
        "annotations",
        "create",
        "sites/b/inspections/y1",
        "--id",
        "a3",
        "--type",
        "exposed-rebar",
        "--element",
        "sites/b/structures/bridge/elements/pier-1",
        "--boundary",
        "9,0,0;9.1,0,0;9.1,0,0.1",
        "--cs",
        "3",
        "--area",
        "0.005",
    ]);
    assert_eq!(made["name"], "sites/b/inspections/y1/annotations/a3");
    assert_eq!(made["geometry"]["boundary"]["exterior"][1], serde_json::json!([9.1, 0.0, 0.0]));
    let point =
        ctl.json(&["annotations", "create", "sites/b/inspections/y1", "--type", "other", "--point", "-1,0,0.5"]);
    assert_eq!(point["geometry"]["point"], serde_json::json!([-1.0, 0.0, 0.5]));
    let e = ctl.fails(2, &["annotations", "create", "sites/b/inspections/y1", "--type", "other", "--point", "1,2"]);
    assert!(e.contains("--point"), "{e}");
    ctl.ok(&["annotations", "get", point["name"].as_str().unwrap()]);
    for name in ["a3", point["name"].as_str().unwrap().rsplit('/').next().unwrap()] {
        sb.map_store()
            .delete_annotation(authed(
                &admin,
                pb::DeleteAnnotationRequest { name: format!("sites/b/inspections/y1/annotations/{name}"), version: 0 },
            ))
            .await
            .unwrap();
    }
    let all = ctl.json(&["annotations", "list", "sites/b/inspections/-"]);
    assert_eq!(all.as_array().unwrap().len(), 4);
    let spalling = ctl.json(&["annotations", "list", "sites/b/inspections/-", "--type", "spalling"]);
    let names: Vec<&str> = spalling.as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap()).collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(spalling.as_array().unwrap().iter().all(|a| a["defect_type"] == "spalling"));
    let near = ctl.json(&["annotations", "list", "sites/b/inspections/-", "--near", "6.1,0,0.1", "--radius", "0.5"]);
    assert_eq!(near.as_array().unwrap().len(), 1);
    assert_eq!(near[0]["name"], "sites/b/inspections/y2/annotations/b2");
    let boxed =
        ctl.json(&["annotations", "list", "sites/b/inspections/y1", "--box", "-1,-1,-1,1,1,1", "--frame", "m_r"]);
    assert_eq!(boxed.as_array().unwrap().len(), 1);
    let limited = ctl.json(&["annotations", "list", "sites/b/inspections/-", "--limit", "3"]);
    assert_eq!(limited.as_array().unwrap().len(), 3);
    let table = ctl.ok(&[
        "annotations",
        "list",
        "sites/b/inspections/y2",
        "--element",
        "sites/b/structures/bridge/elements/pier-1",
    ]);
    assert!(table.starts_with("NAME") && table.contains("corrosion") && table.contains("pier-1"), "{table}");

    // Compare and history, as an asset manager (read-only).
    let am = sb.token(pb::Role::AssetManager, &["b"]).await;
    let reader = Ctl { sb: &sb, token: am, home: &home_dir };
    let c = reader.json(&["compare", "sites/b/inspections/y2"]);
    assert_eq!(c["baseline"], "sites/b/inspections/y1");
    assert_eq!(
        c["counts"],
        serde_json::json!({"new": 1, "grown": 1, "shrunk": 0, "unchanged": 0, "no_longer_seen": 1})
    );
    let table = reader.ok(&["compare", "sites/b/inspections/y2", "--baseline", "sites/b/inspections/y1"]);
    assert!(table.contains("1 new, 1 grown, 0 shrunk, 0 unchanged, 1 no longer seen"), "{table}");
    assert!(table.contains("grown") && table.contains("0.1 -> 0.2"), "{table}");
    let h = reader.json(&["history", "sites/b/structures/bridge/elements/pier-1"]);
    assert_eq!(h["inspections"].as_array().unwrap().len(), 2);
    assert_eq!(h["inspections"][1]["defect_count"], 2);

    // Exports to files.
    let out = home_dir.join("y2.geojson");
    reader.ok(&["export", "sites/b/inspections/y2", "--format", "geojson", "-o", out.to_str().unwrap()]);
    let fc: serde_json::Value = serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap();
    assert_eq!(fc["features"].as_array().unwrap().len(), 2);
    let csv = home_dir.join("y2.csv");
    reader.ok(&["export", "sites/b/inspections/y2", "-f", "csv", "-o", csv.to_str().unwrap()]);
    assert_eq!(std::fs::read_to_string(csv).unwrap().lines().count(), 3);
    let bcf = home_dir.join("y2.bcf");
    let r = reader.json(&["export", "sites/b/inspections/y2", "-f", "bcf", "-o", bcf.to_str().unwrap()]);
    assert_eq!(r["media_type"], "application/octet-stream");
    assert_eq!(std::fs::read(bcf).unwrap()[..4], [0x50, 0x4b, 0x03, 0x04], "a zip");

    // Tokens (admins): mint one and use it from a config file.
    let t = ctl.json(&["tokens", "create", "--role", "inspector", "--sites", "b", "--display-name", "field"]);
    let secret = t["secret"].as_str().unwrap().to_string();
    assert_eq!(t["role"], "inspector");
    let cfg = home_dir.join("simctl.conf");
    std::fs::write(&cfg, format!("# test\nendpoint = http://{}\ntoken = {secret}\n", sb.stack.gateway_addr)).unwrap();
    let o = Command::new(simctl())
        .args(["--json", "--config", cfg.to_str().unwrap(), "whoami"])
        .env_remove(sim_kit::env::TOKEN)
        .env_remove(sim_kit::env::ENDPOINT)
        .output()
        .unwrap();
    let w: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((w["role"].as_str(), w["sites"][0].as_str()), (Some("inspector"), Some("b")));
    let listed = ctl.ok(&["tokens", "list"]);
    assert!(listed.contains("field") && listed.contains("inspector"), "{listed}");
    let name = t["name"].as_str().unwrap();
    ctl.ok(&["tokens", "delete", name]);

    // Exit codes.
    let e = ctl.fails(3, &["inspections", "get", "sites/b/inspections/nope"]);
    assert!(e.contains("not found"), "{e}");
    let e = reader.fails(4, &["sites", "create", "x"]);
    assert!(e.contains("permission denied"), "{e}");
    let e = reader.fails(5, &["compare", "sites/b/inspections/y2", "--baseline", "sites/b/inspections/c1"]);
    assert!(e.contains("failed precondition") && e.contains("culvert"), "{e}");
    reader.fails(5, &["annotations", "list", "bogus"]);
    reader.fails(2, &["annotations", "list", "sites/b/inspections/-", "--type", "rust"]);
    reader.fails(2, &["annotations", "list", "sites/b/inspections/-", "--near", "1,2", "--radius", "1"]);
    let o = Command::new(simctl())
        .args(["sites", "list"])
        .env("HOME", &home_dir)
        .env_remove(sim_kit::env::TOKEN)
        .env(sim_kit::env::ENDPOINT, format!("http://{}", sb.stack.gateway_addr))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "no token");
    assert!(String::from_utf8_lossy(&o.stderr).contains("no token"));
    let o = Command::new(simctl())
        .args(["sites", "list"])
        .env("HOME", &home_dir)
        .env(sim_kit::env::TOKEN, "t")
        .env(sim_kit::env::ENDPOINT, "http://127.0.0.1:1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(6), "unreachable: {}", String::from_utf8_lossy(&o.stderr));
    let e = Ctl { sb: &sb, token: "wrong".into(), home: &home_dir }.fails(4, &["sites", "list"]);
    assert!(e.contains("unauthenticated"), "{e}");
    sb.stop().await;
    let _ = std::fs::remove_dir_all(&home_dir);
}
