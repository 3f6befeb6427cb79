//! The named segmentation backends a request (or the configuration) can choose.
//!
//! `default` is mode dispatch: `geo-grabcut` for REGION, `thin` for
//! THIN_STRUCTURE ([`sim_segment::default_segmenter`]). Every other name runs
//! exactly that backend whatever the mode. `onnx` exists when a model manifest
//! is configured; the model is loaded on first use.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use sim_kit::service_error::InvalidRequest;
use sim_segment::grabcut::GrabCutSegmenter;
use sim_segment::onnx::{ClickMapSegmenter, Manifest, ModelKind, PromptSegmenter};
use sim_segment::{Mode, Segmenter, geodesic, superpixel, thin};

use crate::Error;

/// The mode-dispatching default.
pub(crate) const DEFAULT: &str = "default";
/// The ONNX model backend (needs a manifest).
pub(crate) const ONNX: &str = "onnx";

type Shared = Arc<dyn Segmenter>;

fn shared(s: impl Segmenter + 'static) -> Shared {
    Arc::new(s)
}

/// Backend instances, built once per server so their per-image caches are
/// shared by the rounds of a session.
pub(crate) struct Backends {
    default_name: String,
    fixed: Vec<(&'static str, Shared)>,
    manifest: Option<PathBuf>,
    onnx: OnceLock<Result<Shared, String>>,
}

impl std::fmt::Debug for Backends {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Backends").field("default", &self.default_name).field("names", &self.names()).finish()
    }
}

impl Backends {
    pub(crate) fn new(default_name: &str, manifest: Option<PathBuf>) -> Self {
        let fixed = vec![
            ("geo-grabcut", shared(GrabCutSegmenter::hybrid())),
            ("thin", shared(thin::ThinSegmenter::default())),
            ("grabcut", shared(GrabCutSegmenter::plain())),
            ("geo-grabcut-accurate", shared(GrabCutSegmenter::hybrid_accurate())),
            ("geodesic", shared(geodesic::GeodesicSegmenter::default())),
            ("superpixel", shared(superpixel::SuperpixelSegmenter::default())),
        ];
        let default_name = if default_name.is_empty() { DEFAULT.to_string() } else { default_name.to_string() };
        Self { default_name, fixed, manifest, onnx: OnceLock::new() }
    }

    /// Every name a request may give.
    pub(crate) fn names(&self) -> Vec<&str> {
        let mut v = vec![DEFAULT];
        v.extend(self.fixed.iter().map(|(n, _)| *n));
        if self.manifest.is_some() {
            v.push(ONNX);
        }
        v
    }

    /// The backend named by the configuration, if it is a known name.
    pub(crate) fn check_default(&self) -> Result<(), String> {
        if self.names().contains(&self.default_name.as_str()) {
            Ok(())
        } else {
            Err(format!("unknown default backend {:?}; known: {}", self.default_name, self.names().join(", ")))
        }
    }

    fn fixed(&self, name: &str) -> Option<Shared> {
        self.fixed.iter().find(|(n, _)| *n == name).map(|(_, s)| s.clone())
    }

    /// The backend for a request's `backend` field (empty = the configured default).
    pub(crate) fn select(&self, requested: &str, mode: Mode) -> Result<Shared, Error> {
        let name = if requested.is_empty() { self.default_name.as_str() } else { requested };
        let found = match name {
            DEFAULT => self.fixed(if mode == Mode::ThinStructure { "thin" } else { "geo-grabcut" }),
            ONNX if self.manifest.is_some() => Some(self.onnx()?),
            ONNX => {
                return Err(Error::BackendUnavailable {
                    name: ONNX.into(),
                    message: format!("no model manifest is configured ({})", sim_kit::env::SEGMENTATION_MODEL_MANIFEST),
                });
            }
            n => self.fixed(n),
        };
        match found {
            Some(s) => Ok(s),
            None if requested.is_empty() => Err(Error::BackendUnavailable {
                name: name.into(),
                message: "not a known backend (check the configuration)".into(),
            }),
            None => Err(InvalidRequest::Other(format!(
                "backend: unknown backend {name:?}; known: {}",
                self.names().join(", ")
            ))
            .into()),
        }
    }

    /// The ONNX backend, loaded on first use; a load failure is remembered.
    fn onnx(&self) -> Result<Shared, Error> {
        let r = self.onnx.get_or_init(|| {
            let path = self.manifest.as_deref().ok_or("no manifest")?;
            let _s = tracing::info_span!("segmentation.segment.load_model", path = %path.display()).entered();
            let kind = Manifest::load(path).map_err(|e| e.to_string())?.kind;
            let seg: Shared = match kind {
                ModelKind::ClickMap => shared(ClickMapSegmenter::load(path).map_err(|e| e.to_string())?),
                ModelKind::Prompt => shared(PromptSegmenter::load(path).map_err(|e| e.to_string())?),
            };
            tracing::info!(backend = seg.name(), "ONNX segmentation model loaded");
            Ok(seg)
        });
        r.clone().map_err(|message| Error::BackendUnavailable { name: ONNX.into(), message })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection() {
        let b = Backends::new("", None);
        assert!(b.check_default().is_ok());
        assert_eq!(b.select("", Mode::Region).map(|s| s.name().to_string()).ok().as_deref(), Some("geo-grabcut"));
        assert_eq!(
            b.select("default", Mode::ThinStructure).map(|s| s.name().to_string()).ok().as_deref(),
            Some("thin")
        );
        assert_eq!(
            b.select("grabcut", Mode::ThinStructure).map(|s| s.name().to_string()).ok().as_deref(),
            Some("grabcut")
        );
        assert!(matches!(b.select("sam", Mode::Region), Err(Error::Invalid(_))));
        assert!(matches!(b.select("onnx", Mode::Region), Err(Error::BackendUnavailable { .. })));
        assert!(!b.names().contains(&"onnx"));
        let b = Backends::new("nope", Some("/nonexistent/manifest.json".into()));
        assert!(b.check_default().is_err());
        assert!(matches!(b.select("", Mode::Region), Err(Error::BackendUnavailable { .. })));
        assert!(matches!(b.select("onnx", Mode::Region), Err(Error::BackendUnavailable { .. })));
        assert!(b.names().contains(&"onnx"));
    }
}
