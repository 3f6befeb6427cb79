//! Offline checks of the deployment descriptions and the API: the compose
//! file parses (`docker-compose config`, no engine needed) and the protos pass
//! `buf lint`. Both tools are installed by scripts/setup.sh; without them the
//! tests print a skip line, except under CI=true where they fail.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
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
        .env(sim_kit::env::INTERNAL_SECRET, "x")
        .env(sim_kit::env::BOOTSTRAP_TOKEN, "y")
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
    let Some(buf) = tool("buf", std::env::var(sim_kit::env::BUF).ok()) else { return };
    let out = Command::new(buf).current_dir(root().join("proto")).arg("lint").output().expect("run buf");
    assert!(
        out.status.success(),
        "buf lint failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every `SIM_*` name the code defines (`crates/sim-env`, the one env
/// module), to catch a typo in a manifest that would silently fall back to a
/// default.
fn known_env_names() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("crates/sim-env/src/lib.rs")).expect("the env module");
    text.split('"')
        .skip(1)
        .step_by(2)
        .filter(|part| part.starts_with("SIM_") || *part == "ORT_DYLIB_PATH")
        .map(str::to_string)
        .collect()
}

fn docs(path: &std::path::Path) -> Vec<serde_yaml_ng::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_yaml_ng::Deserializer::from_str(&text)
        .map(|d| {
            <serde_yaml_ng::Value as serde::Deserialize>::deserialize(d)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        })
        .filter(|v| !v.is_null())
        .collect()
}

fn s<'a>(v: &'a serde_yaml_ng::Value, path: &[&str]) -> &'a serde_yaml_ng::Value {
    path.iter().fold(v, |v, k| &v[*k])
}

#[test]
fn kubernetes_manifests_are_consistent() {
    let dir = root().join("deploy/kubernetes");
    let kust = &docs(&dir.join("kustomization.yaml"))[0];
    let images: Vec<&str> =
        kust["images"].as_sequence().expect("images").iter().filter_map(|i| i["name"].as_str()).collect();
    let mut all = Vec::new();
    for r in kust["resources"].as_sequence().expect("resources") {
        all.extend(docs(&dir.join(r.as_str().expect("resource path"))));
    }
    let secret_keys: Vec<String> = docs(&dir.join("secret.example.yaml"))[0]["stringData"]
        .as_mapping()
        .expect("secret keys")
        .keys()
        .filter_map(|k| k.as_str().map(String::from))
        .collect();
    let env_names = known_env_names();
    assert!(env_names.len() > 20, "env names found: {env_names:?}");
    let kind = |d: &serde_yaml_ng::Value| d["kind"].as_str().unwrap_or_default().to_string();
    let config = all.iter().find(|d| kind(d) == "ConfigMap").expect("a ConfigMap");
    for k in config["data"].as_mapping().expect("config data").keys() {
        let k = k.as_str().unwrap();
        assert!(env_names.iter().any(|n| n == k), "ConfigMap sets {k}, which no service reads");
    }
    let deployments: Vec<_> = all.iter().filter(|d| kind(d) == "Deployment").collect();
    let names: Vec<&str> = deployments.iter().filter_map(|d| d["metadata"]["name"].as_str()).collect();
    assert_eq!(names, ["map-store", "localization", "segmentation", "session", "gateway"]);
    for d in &deployments {
        let name = d["metadata"]["name"].as_str().unwrap();
        let pod = s(d, &["spec", "template"]);
        assert_eq!(
            s(d, &["spec", "selector", "matchLabels"]),
            &pod["metadata"]["labels"]["app.kubernetes.io/name"]
                .as_str()
                .map(|n| {
                    let mut m = serde_yaml_ng::Mapping::new();
                    m.insert("app.kubernetes.io/name".into(), n.into());
                    serde_yaml_ng::Value::Mapping(m)
                })
                .unwrap(),
            "{name}: selector matches the pod labels"
        );
        assert_eq!(
            s(pod, &["spec", "securityContext", "runAsNonRoot"]).as_bool(),
            Some(true),
            "{name} runs as non-root"
        );
        let c = &pod["spec"]["containers"][0];
        assert!(images.contains(&c["image"].as_str().unwrap()), "{name}: image listed in the kustomization");
        let port = c["ports"][0]["containerPort"].as_u64().expect("container port");
        for probe in ["readinessProbe", "livenessProbe"] {
            assert_eq!(
                c[probe]["grpc"]["port"].as_u64(),
                Some(port),
                "{name}: {probe} checks grpc.health.v1 on the serving port"
            );
        }
        assert!(c["resources"]["requests"]["memory"].is_string(), "{name}: memory request");
        for e in c["env"].as_sequence().map(Vec::as_slice).unwrap_or_default() {
            let n = e["name"].as_str().unwrap();
            assert!(env_names.iter().any(|k| k == n), "{name}: sets {n}, which no service reads");
            if let Some(key) = e["valueFrom"]["secretKeyRef"]["key"].as_str() {
                assert!(secret_keys.iter().any(|k| k == key), "{name}: secret key {key} is in secret.example.yaml");
            }
        }
        let svc = all
            .iter()
            .find(|x| kind(x) == "Service" && x["metadata"]["name"].as_str() == Some(name))
            .unwrap_or_else(|| panic!("a Service for {name}"));
        assert_eq!(svc["spec"]["selector"]["app.kubernetes.io/name"].as_str(), Some(name));
        assert_eq!(svc["spec"]["ports"][0]["port"].as_u64(), Some(port), "{name}: Service port = container port");
        let url_key = format!("SIM_{}_URL", name.replace('-', "_").to_uppercase());
        if let Some(url) = config["data"][url_key.as_str()].as_str() {
            assert_eq!(url, format!("http://{name}:{port}"), "{url_key} points at the {name} Service");
        }
    }
}

fn workspace_version() -> String {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let section = text.split("[workspace.package]").nth(1).expect("[workspace.package]");
    let line = section.lines().find(|l| l.trim_start().starts_with("version")).expect("workspace version");
    line.split('"').nth(1).unwrap().to_string()
}

/// The `FROM .. AS <target>` block of deploy/Dockerfile.
fn dockerfile_target(dockerfile: &str, target: &str) -> String {
    let start = dockerfile.find(&format!(" AS {target}\n")).unwrap_or_else(|| panic!("Dockerfile target {target}"));
    let rest = &dockerfile[start..];
    let end = rest[1..].find("\nFROM ").map_or(rest.len(), |e| e + 1);
    rest[..end].to_string()
}

/// Kubernetes, compose and the Dockerfile name the images scripts/images
/// builds (sim/<service>, tagged with the workspace version) and agree on each
/// service's port.
#[test]
fn manifests_name_the_images_scripts_images_builds() {
    let version = workspace_version();
    let services = ["gateway", "map-store", "localization", "segmentation", "session"];
    let script = std::fs::read_to_string(root().join("scripts/images")).unwrap();
    assert!(script.contains(&format!("SERVICES=({})", services.join(" "))), "scripts/images builds the five targets");
    assert!(script.contains("--tag \"sim/$s:$tag\""), "scripts/images tags sim/<service>:<tag>");
    let dockerfile = std::fs::read_to_string(root().join("deploy/Dockerfile")).unwrap();
    let dir = root().join("deploy/kubernetes");
    let kust = &docs(&dir.join("kustomization.yaml"))[0];
    let compose = &docs(&root().join("docker-compose.yml"))[0];
    for svc in services {
        let image = format!("sim/{svc}");
        let entry = kust["images"]
            .as_sequence()
            .unwrap()
            .iter()
            .find(|i| i["name"].as_str() == Some(image.as_str()))
            .unwrap_or_else(|| panic!("kustomization lists {image}"));
        assert_eq!(entry["newTag"].as_str(), Some(version.as_str()), "{image}: tag is the workspace version");
        let deployment = docs(&dir.join(format!("{svc}.yaml")))
            .into_iter()
            .find(|d| d["kind"].as_str() == Some("Deployment"))
            .unwrap();
        let c = &deployment["spec"]["template"]["spec"]["containers"][0];
        assert_eq!(c["image"].as_str(), Some(image.as_str()), "{svc}: Deployment image");
        let port = c["ports"][0]["containerPort"].as_u64().unwrap();

        let target = dockerfile_target(&dockerfile, svc);
        assert!(target.contains(&format!("\nEXPOSE {port}\n")), "{svc}: Dockerfile exposes {port}:\n{target}");
        let addr_var = format!("SIM_{}_ADDR", svc.replace('-', "_").to_uppercase());
        assert!(target.contains(&format!("{addr_var}=0.0.0.0:{port}")), "{svc}: image listens on {port}");
        assert!(target.contains(&format!("ENTRYPOINT [\"/usr/local/bin/sim-{svc}\"]")), "{svc}: entrypoint");

        let cs = &compose["services"][svc];
        assert_eq!(cs["image"].as_str(), Some(format!("{image}:{version}").as_str()), "{svc}: compose image");
        assert_eq!(cs["build"]["target"].as_str(), Some(svc), "{svc}: compose builds its Dockerfile target");
        assert_eq!(cs["environment"][addr_var.as_str()].as_str(), Some(format!("0.0.0.0:{port}").as_str()));
        assert_eq!(
            cs["healthcheck"]["test"].as_sequence().and_then(|t| t.get(1)).and_then(|v| v.as_str()),
            Some(format!("/usr/local/bin/sim-{svc}").as_str()),
            "{svc}: compose health check runs the service's own probe"
        );
    }
}
