//! The shared real data sets (`../shared/README.md`): GrabCut, CrackForest,
//! TUM RGB-D, ZInD panoramas. They are read in place from `SIM_DATA_DIR`
//! (default `../shared/data` beside the repository) and never copied.
//!
//! A fresh clone without them must still pass its tests: [`find`] says
//! whether a data set is there, and under `CI=true` (where nothing may skip)
//! a missing one is an error instead.

pub mod tum;

use std::path::{Path, PathBuf};

/// Errors reading a data set.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// Under `CI=true` every data set must be present.
    #[error("no data at {0} and CI=true (nothing may skip)")]
    MissingUnderCi(PathBuf),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
}

impl DataError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        DataError::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn format(path: &Path, message: impl Into<String>) -> Self {
        DataError::Format { path: path.to_path_buf(), message: message.into() }
    }
}

/// `SIM_DATA_DIR`, else `../shared/data` relative to the workspace root.
pub fn root() -> PathBuf {
    match std::env::var_os(sim_env::DATA_DIR) {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    }
}

/// Whether missing data must fail instead of skip (`CI=true`).
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// The data set `name` under [`root`], if it holds `probe` (a file or a
/// directory, e.g. `groundtruth.txt` or `images`). `Ok(None)` when missing
/// (the caller prints "skipped: no data"), an error when missing under CI.
pub fn find(name: &str, probe: &str) -> Result<Option<PathBuf>, DataError> {
    let dir = root().join(name);
    if dir.join(probe).exists() {
        Ok(Some(dir))
    } else if ci() {
        Err(DataError::MissingUnderCi(dir))
    } else {
        Ok(None)
    }
}
