//! Tidy tests: the structural invariants of ARCHITECTURE.md, checked on the
//! tree itself (after rust-analyzer's `tidy.rs`). Each check is a function over
//! file contents, so the unit tests at the bottom show that it catches a
//! violation, and the `tree_*` tests run it over the workspace.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use std::path::{Path, PathBuf};

/// Domain library crates: algorithms and data, no gRPC and no service plumbing.
const DOMAIN_LIBRARIES: &[&str] = &[
    "sim-env",
    "sim-geometry",
    "sim-pose",
    "sim-features",
    "sim-segment",
    "sim-scene",
    "sim-data",
    "sim-localize",
    "sim-measure",
];

/// What a domain library must not depend on (in any dependency table but dev).
const FORBIDDEN_IN_DOMAIN: &[&str] = &[
    "tonic",
    "tonic-prost",
    "tonic-health",
    "tonic-reflection",
    "prost",
    "prost-types",
    "sim-proto",
    "sim-kit",
    "sim-client",
    "sqlx",
];

/// Longest source file, in lines (split past it: a file does one thing).
const MAX_LINES: usize = 600;

/// The one file where `SIM_` names are written.
const ENV_MODULE: &str = "crates/sim-env/src/lib.rs";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Every file under `dir` with extension `ext`, skipping build output and local installs.
fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        if p.is_dir() {
            if !matches!(name.as_ref(), "target" | ".local" | ".git" | "node_modules") {
                files(&p, ext, out);
            }
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// A workspace member: its directory, package name and manifest text.
struct Member {
    dir: String,
    name: String,
    manifest: String,
}

fn members() -> Vec<Member> {
    let mut out = Vec::new();
    for group in ["crates", "services", "tests"] {
        let mut manifests = Vec::new();
        files(&root().join(group), "toml", &mut manifests);
        for m in manifests.into_iter().filter(|m| m.file_name().is_some_and(|f| f == "Cargo.toml")) {
            let manifest = std::fs::read_to_string(&m).expect("read manifest");
            let name = package_name(&manifest).unwrap_or_default();
            out.push(Member { dir: rel(m.parent().expect("dir")), name, manifest });
        }
    }
    out
}

fn package_name(manifest: &str) -> Option<String> {
    let mut in_package = false;
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            in_package = line == "[package]";
        } else if in_package && let Some(v) = line.strip_prefix("name") {
            return Some(v.trim_start().trim_start_matches('=').trim().trim_matches('"').to_string());
        }
    }
    None
}

/// The dependencies of a manifest, by table: `(table, dependency name)`, with
/// tables `dependencies`, `dev-dependencies`, `build-dependencies` (target
/// tables included). Handles `name.workspace = true`, `name = {..}` and
/// `[dependencies.name]`.
fn dependencies(manifest: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut table: Option<String> = None;
    for line in manifest.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let header = header.rsplit_once("target.").map_or(header, |(_, t)| t);
            let kinds = ["dependencies", "dev-dependencies", "build-dependencies"];
            table = None;
            for kind in kinds {
                // `[dependencies]`, `[target.'cfg(..)'.dependencies]`, or `[dependencies.name]`.
                let last = header.rsplit('.').next().unwrap_or(header);
                if header == kind || last == kind {
                    table = Some(kind.to_string());
                } else if let Some(name) = header.strip_prefix(&format!("{kind}.")) {
                    out.push((kind.to_string(), name.to_string()));
                }
            }
            continue;
        }
        if let Some(t) = &table {
            let key = line.split(['=', '.']).next().unwrap_or("").trim().trim_matches('"');
            if !key.is_empty() {
                out.push((t.clone(), key.to_string()));
            }
        }
    }
    out
}

/// Violations of "domain libraries never depend on gRPC, prost or plumbing".
fn check_domain_dependencies(name: &str, manifest: &str) -> Vec<String> {
    if !DOMAIN_LIBRARIES.contains(&name) {
        return vec![];
    }
    dependencies(manifest)
        .into_iter()
        .filter(|(table, dep)| table != "dev-dependencies" && FORBIDDEN_IN_DOMAIN.contains(&dep.as_str()))
        .map(|(table, dep)| format!("{name}: domain library depends on {dep} ([{table}])"))
        .collect()
}

/// Violations of "libraries never depend on services".
fn check_no_service_dependency(member_dir: &str, name: &str, manifest: &str, services: &[String]) -> Vec<String> {
    if !member_dir.starts_with("crates/") {
        return vec![];
    }
    dependencies(manifest)
        .into_iter()
        .filter(|(_, dep)| services.contains(dep))
        .map(|(table, dep)| format!("{name}: library crate depends on service {dep} ([{table}])"))
        .collect()
}

/// Violations of "no `SIM_` name written outside the env module": string
/// literals that start with `SIM_` followed by a capital letter.
fn check_env_literals(path: &str, source: &str) -> Vec<String> {
    if path == ENV_MODULE || path == "tests/tests/tidy.rs" {
        return vec![];
    }
    let mut out = Vec::new();
    for (i, line) in source.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("\"SIM_") {
            let after = &rest[at + 5..];
            if after.chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
                out.push(format!("{path}:{}: SIM_ name written outside {ENV_MODULE}", i + 1));
                break;
            }
            rest = after;
        }
    }
    out
}

/// Violations of "no source file over MAX_LINES lines".
fn check_length(path: &str, source: &str) -> Vec<String> {
    let n = source.lines().count();
    if n > MAX_LINES { vec![format!("{path}: {n} lines (more than {MAX_LINES}: split it)")] } else { vec![] }
}

/// Violations of "versions once, lints once": every dependency of a member
/// comes from `[workspace.dependencies]`, and the member uses `[workspace.lints]`.
fn check_workspace_inheritance(name: &str, manifest: &str) -> Vec<String> {
    let mut out = Vec::new();
    if !manifest.lines().map(str::trim).collect::<Vec<_>>().windows(2).any(|w| w == ["[lints]", "workspace = true"]) {
        out.push(format!("{name}: no `[lints] workspace = true`"));
    }
    let mut table = false;
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            table = line.contains("dependencies");
            continue;
        }
        if table
            && !line.is_empty()
            && !line.starts_with('#')
            && !line.contains("workspace = true")
            && !line.contains("path =")
        {
            out.push(format!("{name}: dependency not from the workspace: {line}"));
        }
    }
    out
}

fn rust_sources() -> Vec<(String, String)> {
    let mut paths = Vec::new();
    for group in ["crates", "services", "tests"] {
        files(&root().join(group), "rs", &mut paths);
    }
    paths.sort();
    paths.into_iter().map(|p| (rel(&p), std::fs::read_to_string(&p).expect("read source"))).collect()
}

fn assert_none(what: &str, violations: Vec<String>) {
    assert!(violations.is_empty(), "{what}:\n  {}", violations.join("\n  "));
}

#[test]
fn tree_domain_libraries_have_no_grpc() {
    let ms = members();
    assert!(ms.iter().any(|m| m.name == "sim-geometry"), "members found: {}", ms.len());
    let missing: Vec<_> = DOMAIN_LIBRARIES.iter().filter(|l| !ms.iter().any(|m| &m.name == *l)).collect();
    assert!(missing.is_empty(), "DOMAIN_LIBRARIES lists crates that do not exist: {missing:?}");
    assert_none("domain libraries", ms.iter().flat_map(|m| check_domain_dependencies(&m.name, &m.manifest)).collect());
}

#[test]
fn tree_libraries_never_depend_on_services() {
    let ms = members();
    let services: Vec<String> = ms.iter().filter(|m| m.dir.starts_with("services/")).map(|m| m.name.clone()).collect();
    assert!(services.len() >= 6, "services found: {services:?}");
    assert_none(
        "libraries depending on services",
        ms.iter().flat_map(|m| check_no_service_dependency(&m.dir, &m.name, &m.manifest, &services)).collect(),
    );
}

#[test]
fn tree_sim_names_only_in_the_env_module() {
    let sources = rust_sources();
    assert!(sources.iter().any(|(p, _)| p == ENV_MODULE), "{ENV_MODULE} not found");
    assert_none("SIM_ literals", sources.iter().flat_map(|(p, s)| check_env_literals(p, s)).collect());
}

#[test]
fn tree_no_file_over_the_limit() {
    assert_none("long files", rust_sources().iter().flat_map(|(p, s)| check_length(p, s)).collect());
}

#[test]
fn tree_members_inherit_versions_and_lints() {
    assert_none(
        "manifests",
        members().iter().flat_map(|m| check_workspace_inheritance(&m.name, &m.manifest)).collect(),
    );
}

// The checks catch what they are for.

#[test]
fn catches_grpc_in_a_domain_library() {
    let manifest = "[package]\nname = \"sim-measure\"\n\n[dependencies]\nnalgebra.workspace = true\ntonic = { workspace = true }\n\n[dev-dependencies]\nprost.workspace = true\n";
    let v = check_domain_dependencies("sim-measure", manifest);
    assert_eq!(v, vec!["sim-measure: domain library depends on tonic ([dependencies])".to_string()]);
    let table = "[package]\nname = \"sim-pose\"\n[dependencies.sim-proto]\nworkspace = true\n";
    assert_eq!(check_domain_dependencies("sim-pose", table).len(), 1);
    assert!(check_domain_dependencies("sim-kit", manifest).is_empty(), "plumbing crates may use tonic");
}

#[test]
fn catches_a_library_depending_on_a_service() {
    let manifest = "[dependencies]\nsim-session.workspace = true\n";
    let services = vec!["sim-session".to_string()];
    assert_eq!(check_no_service_dependency("crates/sim-bench", "sim-bench", manifest, &services).len(), 1);
    assert!(check_no_service_dependency("services/sim", "sim", manifest, &services).is_empty());
}

#[test]
fn catches_a_sim_literal() {
    let src = "let a = std::env::var(\"SIM_DATA_DIR\");\n// \"SIM_IN_A_COMMENT\"\nlet b = \"SIM_\";\n";
    assert_eq!(
        check_env_literals("crates/x/src/lib.rs", src),
        vec![format!("crates/x/src/lib.rs:1: SIM_ name written outside {ENV_MODULE}")]
    );
    assert!(check_env_literals(ENV_MODULE, src).is_empty());
}

#[test]
fn catches_a_long_file_and_a_local_version() {
    assert_eq!(check_length("a.rs", &"x\n".repeat(MAX_LINES + 1)).len(), 1);
    assert!(check_length("a.rs", &"x\n".repeat(MAX_LINES)).is_empty());
    let m = "[package]\nname = \"x\"\n\n[lints]\nworkspace = true\n\n[dependencies]\nserde = \"1\"\nsim-kit.workspace = true\n";
    assert_eq!(
        check_workspace_inheritance("x", m),
        vec!["x: dependency not from the workspace: serde = \"1\"".to_string()]
    );
    assert_eq!(check_workspace_inheritance("x", "[package]\nname = \"x\"\n").len(), 1);
}
