//! Where simctl connects and with which token: flags, then the environment
//! (`SIM_ENDPOINT`, `SIM_TOKEN`), then the config file (`--config`,
//! `SIM_CONFIG`, else `$XDG_CONFIG_HOME/simctl/config` or
//! `~/.config/simctl/config`): lines `endpoint = URL` and `token = SECRET`,
//! `#` starts a comment.

use std::path::PathBuf;

/// Default gateway.
pub const DEFAULT_ENDPOINT: &str = "http://127.0.0.1:50051";

/// The resolved connection settings.
#[derive(Debug, Clone)]
pub struct Settings {
    pub endpoint: String,
    pub token: Option<String>,
}

fn default_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("simctl").join("config"))
}

/// `(endpoint, token)` read from the config file text.
pub fn parse(text: &str) -> Result<(Option<String>, Option<String>), String> {
    let (mut endpoint, mut token) = (None, None);
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            return Err(format!("line {}: expected `key = value`", i + 1));
        };
        let v = v.trim().trim_matches('"').to_string();
        match k.trim() {
            "endpoint" => endpoint = Some(v),
            "token" => token = Some(v),
            other => return Err(format!("line {}: unknown key {other:?} (endpoint, token)", i + 1)),
        }
    }
    Ok((endpoint, token))
}

/// Flags over environment over file over defaults.
pub fn resolve(
    flag_endpoint: Option<String>,
    flag_token: Option<String>,
    flag_config: Option<PathBuf>,
) -> Result<Settings, String> {
    let explicit = flag_config.or_else(|| std::env::var_os(sim_env::CONFIG).map(PathBuf::from));
    let (file_endpoint, file_token) = match explicit.clone().or_else(default_path) {
        Some(path) => match std::fs::read_to_string(&path) {
            Ok(text) => parse(&text).map_err(|e| format!("config {}: {e}", path.display()))?,
            Err(e) if explicit.is_some() => return Err(format!("config {}: {e}", path.display())),
            Err(_) => (None, None),
        },
        None => (None, None),
    };
    let env = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
    let endpoint =
        flag_endpoint.or_else(|| env(sim_env::ENDPOINT)).or(file_endpoint).unwrap_or_else(|| DEFAULT_ENDPOINT.into());
    let token = flag_token.or_else(|| env(sim_env::TOKEN)).or(file_token);
    Ok(Settings { endpoint, token })
}

#[cfg(test)]
mod tests {
    use super::parse;

    #[test]
    fn config_lines() {
        let (e, t) = parse("# simctl\nendpoint = http://h:1\ntoken = \"abc\" # secret\n").unwrap();
        assert_eq!((e.as_deref(), t.as_deref()), (Some("http://h:1"), Some("abc")));
        assert!(parse("tokn = x").unwrap_err().contains("unknown key"));
        assert!(parse("nonsense").unwrap_err().contains("line 1"));
    }
}
