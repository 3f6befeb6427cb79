//! The map store as the localization service uses it: a lazily connected
//! channel, the caller's signed principal forwarded on every call, and an
//! in-memory cache of decoded anchors keyed by (name, version).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use sim_features::{AnchorFeatures, FeatureKind};
use sim_kit::convert;
use sim_kit::principal::{PRINCIPAL_HEADER, SIGNATURE_HEADER};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::metadata::{AsciiMetadataValue, MetadataMap};
use tonic::transport::{Channel, Endpoint};

use crate::Error;
use crate::anchor::stored_global;
use crate::solve::CandidateAnchor;

/// Most decoded anchors kept in memory (the cache is cleared when full).
const CACHE_LIMIT: usize = 20_000;

/// The caller's signed identity, forwarded to the map store.
#[derive(Debug, Clone, Default)]
pub struct Auth(Vec<(&'static str, AsciiMetadataValue)>);

impl Auth {
    pub fn from_metadata(m: &MetadataMap) -> Self {
        Self(
            [PRINCIPAL_HEADER, SIGNATURE_HEADER].into_iter().filter_map(|h| m.get(h).map(|v| (h, v.clone()))).collect(),
        )
    }

    pub(crate) fn wrap<T>(&self, msg: T) -> tonic::Request<T> {
        let mut r = tonic::Request::new(msg);
        for (h, v) in &self.0 {
            r.metadata_mut().insert(*h, v.clone());
        }
        r
    }
}

/// The feature kind an anchor of feature type `ft` stores.
pub fn kind_of(ft: pb::FeatureType) -> FeatureKind {
    match ft {
        pb::FeatureType::Sift => FeatureKind::RootSift,
        pb::FeatureType::Xfeat => FeatureKind::XFeat,
        _ => FeatureKind::Orb,
    }
}

/// Map store access with the anchor cache.
#[derive(Debug)]
pub struct MapStore {
    channel: Result<Channel, String>,
    cache: Mutex<HashMap<(String, i64), Arc<CandidateAnchor>>>,
}

fn up(s: tonic::Status) -> Error {
    Error::Upstream(s)
}

impl MapStore {
    /// A store at `url`, connected on first use (a bad URL fails every call with INTERNAL).
    pub fn new(url: &str) -> Self {
        let channel = Endpoint::from_shared(url.to_string())
            .map(|ep| ep.connect_lazy())
            .map_err(|e| format!("map store url {url:?}: {e}"));
        Self { channel, cache: Mutex::new(HashMap::new()) }
    }

    fn client(&self) -> Result<MapStoreServiceClient<Channel>, Error> {
        let ch = self.channel.clone().map_err(Error::Internal)?;
        Ok(MapStoreServiceClient::new(ch).max_decoding_message_size(256 << 20).max_encoding_message_size(256 << 20))
    }

    /// Decodes a FULL anchor into a solver candidate and caches it.
    pub fn remember(&self, a: &pb::Anchor) -> Result<Arc<CandidateAnchor>, Error> {
        let pose = convert::rigid("anchor.reference_pose", a.reference_pose.as_ref())?;
        let features = AnchorFeatures::from_bytes(&a.features)
            .map_err(|e| Error::Internal(format!("anchor {}: unreadable features blob: {e}", a.name)))?;
        let global = stored_global(a.global_descriptor.clone(), features.kind);
        let c = Arc::new(CandidateAnchor {
            name: a.name.clone(),
            version: a.version,
            map_from_ref: pose.iso,
            ref_frame: pose.from_frame,
            map_frame: pose.to_frame,
            features,
            global,
        });
        if let Ok(mut m) = self.cache.lock() {
            if m.len() >= CACHE_LIMIT {
                m.clear();
            }
            m.insert((a.name.clone(), a.version), c.clone());
        }
        Ok(c)
    }

    fn cached(&self, name: &str, version: i64) -> Option<Arc<CandidateAnchor>> {
        self.cache.lock().ok()?.get(&(name.to_string(), version)).cloned()
    }

    pub async fn create_anchor(&self, auth: &Auth, req: pb::CreateAnchorRecordRequest) -> Result<pb::Anchor, Error> {
        let a = self.client()?.create_anchor_record(auth.wrap(req)).await.map_err(up)?.into_inner();
        // The stored anchor is complete (the response carries the features).
        if !a.features.is_empty() {
            let _ = self.remember(&a);
        }
        Ok(a)
    }

    pub async fn get_anchor(&self, auth: &Auth, name: &str, full: bool) -> Result<pb::Anchor, Error> {
        let view = if full { pb::AnchorView::Full } else { pb::AnchorView::Basic };
        let req = pb::GetAnchorRequest { name: name.into(), view: view as i32 };
        Ok(self.client()?.get_anchor(auth.wrap(req)).await.map_err(up)?.into_inner())
    }

    /// The anchors of `map` with feature type `ft` (near `hint` when given),
    /// listed BASIC and fetched FULL only on cache misses.
    pub async fn candidates(
        &self,
        auth: &Auth,
        map: &str,
        ft: pb::FeatureType,
        hint: Option<&pb::PositionHint>,
    ) -> Result<Vec<Arc<CandidateAnchor>>, Error> {
        let mut out = Vec::new();
        let mut token = String::new();
        loop {
            let req = pb::ListAnchorsRequest {
                parent: map.into(),
                page_size: 1000,
                page_token: token.clone(),
                view: pb::AnchorView::Basic as i32,
                near: hint.and_then(|h| h.position.clone()),
                radius_m: hint.map_or(0.0, |h| h.radius_m),
            };
            let page = self.client()?.list_anchors(auth.wrap(req)).await.map_err(up)?.into_inner();
            for a in page.anchors.iter().filter(|a| a.feature_type == ft as i32) {
                let c = match self.cached(&a.name, a.version) {
                    Some(c) => c,
                    None => {
                        let full = self.get_anchor(auth, &a.name, true).await?;
                        match self.remember(&full) {
                            Ok(c) => c,
                            Err(e) => {
                                tracing::warn!(anchor = %a.name, error = %e, "skipping unreadable anchor");
                                continue;
                            }
                        }
                    }
                };
                out.push(c);
            }
            if page.next_page_token.is_empty() {
                return Ok(out);
            }
            token = page.next_page_token;
        }
    }

    pub async fn update_anchor(&self, auth: &Auth, anchor: pb::Anchor, fields: &[&str]) -> Result<pb::Anchor, Error> {
        let req = pb::UpdateAnchorRequest {
            anchor: Some(anchor),
            update_mask: Some(prost_types::FieldMask { paths: fields.iter().map(|s| s.to_string()).collect() }),
        };
        Ok(self.client()?.update_anchor(auth.wrap(req)).await.map_err(up)?.into_inner())
    }

    /// Every alignment of `site` that used `anchor`.
    pub async fn alignments_of(&self, auth: &Auth, site: &str, anchor: &str) -> Result<Vec<pb::Alignment>, Error> {
        let mut out = Vec::new();
        let mut token = String::new();
        loop {
            let req = pb::ListAlignmentsRequest {
                parent: format!("sites/{site}"),
                page_size: 1000,
                page_token: token.clone(),
                anchor: anchor.into(),
                device_id: String::new(),
            };
            let page = self.client()?.list_alignments(auth.wrap(req)).await.map_err(up)?.into_inner();
            out.extend(page.alignments);
            if page.next_page_token.is_empty() {
                return Ok(out);
            }
            token = page.next_page_token;
        }
    }

    pub async fn create_alignment(&self, auth: &Auth, req: pb::CreateAlignmentRequest) -> Result<pb::Alignment, Error> {
        Ok(self.client()?.create_alignment(auth.wrap(req)).await.map_err(up)?.into_inner())
    }

    pub async fn create_panorama(&self, auth: &Auth, req: pb::CreatePanoramaRequest) -> Result<pb::Panorama, Error> {
        Ok(self.client()?.create_panorama(auth.wrap(req)).await.map_err(up)?.into_inner())
    }
}
