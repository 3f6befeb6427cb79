//! The map store as localization uses it: `sim_client::MapStoreClient` (the
//! verified caller re-signed on every call) plus an in-memory cache of decoded
//! anchors keyed by (name, version).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use sim_client::{ClientError, MapStoreClient, list_all};
use sim_kit::Principal;
use sim_kit::names::{AnchorName, MapName, SiteName};
use sim_localize::{CandidateAnchor, FeatureType};
use sim_proto::v1 as pb;

use crate::Error;
use crate::conv::{self, feature_type_to_pb};

/// Most decoded anchors kept in memory (the cache is cleared when full).
const CACHE_LIMIT: usize = 20_000;
/// Items per List page.
const PAGE_SIZE: i32 = 1000;
/// Most List pages read in one call (a million anchors or alignments).
const MAX_PAGES: usize = 1000;

/// Map store access with the anchor cache.
#[derive(Debug)]
pub(crate) struct MapStore {
    /// `Err`: the configured URL is invalid (every call fails with INTERNAL).
    client: Result<MapStoreClient, String>,
    cache: Mutex<HashMap<(String, i64), Arc<CandidateAnchor>>>,
}

impl MapStore {
    pub fn new(client: Result<MapStoreClient, ClientError>) -> Self {
        Self { client: client.map_err(|e| e.to_string()), cache: Mutex::new(HashMap::new()) }
    }

    fn client(&self) -> Result<&MapStoreClient, Error> {
        self.client.as_ref().map_err(|e| Error::Internal(e.clone()))
    }

    /// Decodes a FULL anchor into a solver candidate and caches it.
    pub fn remember(&self, a: &pb::Anchor) -> Result<Arc<CandidateAnchor>, Error> {
        let c = Arc::new(conv::candidate(a)?);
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

    /// Stores `anchor` under `parent` (`anchor_id`, `request_id` may be empty).
    pub async fn create_anchor(
        &self,
        p: &Principal,
        parent: &MapName,
        anchor: pb::Anchor,
        anchor_id: String,
        request_id: String,
    ) -> Result<pb::Anchor, Error> {
        let req =
            pb::CreateAnchorRecordRequest { parent: parent.to_string(), anchor: Some(anchor), anchor_id, request_id };
        let c = self.client()?;
        let a = c.grpc().create_anchor_record(c.request(p, req)).await.map_err(Error::map_store)?.into_inner();
        // The stored anchor is complete (the response carries the features).
        if !a.features.is_empty() {
            let _ = self.remember(&a);
        }
        Ok(a)
    }

    pub async fn get_anchor(&self, p: &Principal, name: &str, full: bool) -> Result<pb::Anchor, Error> {
        let view = if full { pb::AnchorView::Full } else { pb::AnchorView::Basic };
        let req = pb::GetAnchorRequest { name: name.into(), view: view as i32 };
        let c = self.client()?;
        Ok(c.grpc().get_anchor(c.request(p, req)).await.map_err(Error::map_store)?.into_inner())
    }

    /// The anchors of `map` with feature type `ft`, listed BASIC and fetched
    /// FULL only on cache misses (a position hint filters them afterwards, by
    /// what their points show: `sim_localize::visible_from`).
    pub async fn candidates(
        &self,
        p: &Principal,
        map: &MapName,
        ft: FeatureType,
    ) -> Result<Vec<Arc<CandidateAnchor>>, Error> {
        let c = self.client()?;
        let list = pb::ListAnchorsRequest {
            parent: map.to_string(),
            page_size: PAGE_SIZE,
            view: pb::AnchorView::Basic as i32,
            page_token: String::new(),
            ..Default::default()
        };
        let listed = list_all(MAX_PAGES, |page_token| {
            let (mut grpc, req) = (c.grpc(), c.request(p, pb::ListAnchorsRequest { page_token, ..list.clone() }));
            async move {
                let page = grpc.list_anchors(req).await.map_err(Error::map_store)?.into_inner();
                Ok::<_, Error>((page.anchors, page.next_page_token))
            }
        })
        .await?;
        if listed.truncated {
            tracing::warn!(map = %map, pages = MAX_PAGES, "anchor listing cut at the page budget");
        }
        let mut out = Vec::new();
        for a in listed.items.iter().filter(|a| a.feature_type == feature_type_to_pb(ft) as i32) {
            let c = match self.cached(&a.name, a.version) {
                Some(c) => c,
                None => match self.remember(&self.get_anchor(p, &a.name, true).await?) {
                    Ok(c) => c,
                    Err(e) => {
                        tracing::warn!(anchor = %a.name, error = %e, "skipping unreadable anchor");
                        continue;
                    }
                },
            };
            out.push(c);
        }
        Ok(out)
    }

    pub async fn update_anchor(&self, p: &Principal, anchor: pb::Anchor, fields: &[&str]) -> Result<pb::Anchor, Error> {
        let req = pb::UpdateAnchorRequest {
            anchor: Some(anchor),
            update_mask: Some(prost_types::FieldMask { paths: fields.iter().map(|s| s.to_string()).collect() }),
        };
        let c = self.client()?;
        Ok(c.grpc().update_anchor(c.request(p, req)).await.map_err(Error::map_store)?.into_inner())
    }

    /// Every alignment of `site` that used `anchor`.
    pub async fn alignments_of(
        &self,
        p: &Principal,
        site: &SiteName,
        anchor: &AnchorName,
    ) -> Result<Vec<pb::Alignment>, Error> {
        let c = self.client()?;
        let list = pb::ListAlignmentsRequest {
            parent: site.to_string(),
            page_size: PAGE_SIZE,
            anchor: anchor.to_string(),
            ..Default::default()
        };
        let listed = list_all(MAX_PAGES, |page_token| {
            let (mut grpc, req) = (c.grpc(), c.request(p, pb::ListAlignmentsRequest { page_token, ..list.clone() }));
            async move {
                let page = grpc.list_alignments(req).await.map_err(Error::map_store)?.into_inner();
                Ok::<_, Error>((page.alignments, page.next_page_token))
            }
        })
        .await?;
        if listed.truncated {
            tracing::warn!(anchor = %anchor, pages = MAX_PAGES, "alignment listing cut at the page budget");
        }
        Ok(listed.items)
    }

    pub async fn create_alignment(
        &self,
        p: &Principal,
        req: pb::CreateAlignmentRequest,
    ) -> Result<pb::Alignment, Error> {
        let c = self.client()?;
        Ok(c.grpc().create_alignment(c.request(p, req)).await.map_err(Error::map_store)?.into_inner())
    }

    pub async fn create_panorama(&self, p: &Principal, req: pb::CreatePanoramaRequest) -> Result<pb::Panorama, Error> {
        let c = self.client()?;
        Ok(c.grpc().create_panorama(c.request(p, req)).await.map_err(Error::map_store)?.into_inner())
    }
}
