//! The map store as the session service uses it. Every call carries the
//! caller's identity: the verified principal of the stream is signed again into
//! `x-sim-principal` / `x-sim-principal-sig` with the shared internal secret,
//! exactly as the gateway signs it. (Re-signing, rather than copying the
//! incoming headers, keeps calls valid in sessions longer than the signature's
//! five-minute replay window; the identity — subject, role, sites — is the same.)

use sim_kit::principal::{Principal, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataMap;
use tonic::transport::Channel;
use tracing::Instrument as _;

use crate::Error;

/// Page size of list calls, and the most pages read (a session bigger than
/// this many annotations is cut off with a warning).
const PAGE_SIZE: i32 = 500;
const MAX_PAGES: usize = 100;

/// A map store client acting for one principal at a time.
#[derive(Debug, Clone)]
pub struct MapStore {
    client: MapStoreServiceClient<Channel>,
    verifier: Verifier,
}

impl MapStore {
    /// A lazily connecting client of `url`.
    pub fn connect_lazy(url: &str, verifier: Verifier, max_message_bytes: usize) -> Result<Self, Error> {
        let channel = tonic::transport::Endpoint::from_shared(url.to_string())
            .map_err(|source| Error::MapStoreUrl { url: url.to_string(), source })?
            .connect_lazy();
        let client = MapStoreServiceClient::new(channel).max_decoding_message_size(max_message_bytes);
        Ok(Self { client, verifier })
    }

    fn req<T>(&self, principal: &Principal, msg: T) -> Request<T> {
        let mut headers = http::HeaderMap::new();
        principal.sign_into(self.verifier.secret(), &mut headers);
        let mut req = Request::new(msg);
        *req.metadata_mut() = MetadataMap::from_headers(headers);
        req
    }

    pub async fn get_inspection(&self, p: &Principal, name: &str) -> Result<pb::Inspection, Error> {
        let req = self.req(p, pb::GetInspectionRequest { name: name.into() });
        let mut c = self.client.clone();
        async move { c.get_inspection(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.get_inspection"))
            .await
    }

    pub async fn get_map(&self, p: &Principal, name: &str) -> Result<pb::Map, Error> {
        let req = self.req(p, pb::GetMapRequest { name: name.into() });
        let mut c = self.client.clone();
        async move { c.get_map(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.get_map"))
            .await
    }

    pub async fn get_alignment(&self, p: &Principal, name: &str) -> Result<pb::Alignment, Error> {
        let req = self.req(p, pb::GetAlignmentRequest { name: name.into() });
        let mut c = self.client.clone();
        async move { c.get_alignment(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.get_alignment"))
            .await
    }

    pub async fn get_panorama(&self, p: &Principal, name: &str) -> Result<pb::Panorama, Error> {
        let req = self.req(p, pb::GetPanoramaRequest { name: name.into() });
        let mut c = self.client.clone();
        async move { c.get_panorama(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.get_panorama"))
            .await
    }

    /// Every inspection of `site` (`sites/{site}`) that is not completed.
    pub async fn list_open_inspections(&self, p: &Principal, site: &str) -> Result<Vec<pb::Inspection>, Error> {
        let span = tracing::info_span!("session.store.list_open_inspections", site);
        async move {
            let mut out = Vec::new();
            let mut token = String::new();
            for _ in 0..MAX_PAGES {
                let req = self.req(
                    p,
                    pb::ListInspectionsRequest {
                        parent: site.into(),
                        page_size: PAGE_SIZE,
                        page_token: token.clone(),
                        ..Default::default()
                    },
                );
                let resp = self.client.clone().list_inspections(req).await.map_err(Error::Store)?.into_inner();
                out.extend(resp.inspections.into_iter().filter(|i| i.state != pb::InspectionState::Completed as i32));
                if resp.next_page_token.is_empty() {
                    break;
                }
                token = resp.next_page_token;
            }
            Ok(out)
        }
        .instrument(span)
        .await
    }

    /// Every annotation of `inspection` (in m_r).
    pub async fn list_annotations(&self, p: &Principal, inspection: &str) -> Result<Vec<pb::Annotation>, Error> {
        let span = tracing::info_span!("session.store.list_annotations", inspection);
        async move {
            let mut out = Vec::new();
            let mut token = String::new();
            for _ in 0..MAX_PAGES {
                let req = self.req(
                    p,
                    pb::ListAnnotationsRequest {
                        parent: inspection.into(),
                        page_size: PAGE_SIZE,
                        page_token: token.clone(),
                        ..Default::default()
                    },
                );
                let resp = self.client.clone().list_annotations(req).await.map_err(Error::Store)?.into_inner();
                out.extend(resp.annotations);
                if resp.next_page_token.is_empty() {
                    return Ok(out);
                }
                token = resp.next_page_token;
            }
            tracing::warn!(count = out.len(), "annotation list truncated");
            Ok(out)
        }
        .instrument(span)
        .await
    }

    /// Every panorama placed in `map` (in m_r).
    pub async fn list_panoramas(&self, p: &Principal, map: &str) -> Result<Vec<pb::Panorama>, Error> {
        let span = tracing::info_span!("session.store.list_panoramas", map);
        async move {
            let mut out = Vec::new();
            let mut token = String::new();
            for _ in 0..MAX_PAGES {
                let req = self.req(
                    p,
                    pb::ListPanoramasRequest { parent: map.into(), page_size: PAGE_SIZE, page_token: token.clone() },
                );
                let resp = self.client.clone().list_panoramas(req).await.map_err(Error::Store)?.into_inner();
                out.extend(resp.panoramas);
                if resp.next_page_token.is_empty() {
                    return Ok(out);
                }
                token = resp.next_page_token;
            }
            Ok(out)
        }
        .instrument(span)
        .await
    }

    pub async fn create_annotation(
        &self,
        p: &Principal,
        r: pb::CreateAnnotationRequest,
    ) -> Result<pb::Annotation, Error> {
        let req = self.req(p, r);
        let mut c = self.client.clone();
        async move { c.create_annotation(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.create_annotation"))
            .await
    }

    pub async fn update_annotation(
        &self,
        p: &Principal,
        r: pb::UpdateAnnotationRequest,
    ) -> Result<pb::Annotation, Error> {
        let req = self.req(p, r);
        let mut c = self.client.clone();
        async move { c.update_annotation(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.update_annotation"))
            .await
    }

    pub async fn delete_annotation(&self, p: &Principal, name: &str, version: i64) -> Result<(), Error> {
        let req = self.req(p, pb::DeleteAnnotationRequest { name: name.into(), version });
        let mut c = self.client.clone();
        async move { c.delete_annotation(req).await.map(|_| ()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.delete_annotation"))
            .await
    }

    pub async fn get_annotation(&self, p: &Principal, name: &str) -> Result<pb::Annotation, Error> {
        let req = self.req(p, pb::GetAnnotationRequest { name: name.into() });
        let mut c = self.client.clone();
        async move { c.get_annotation(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("session.store.get_annotation"))
            .await
    }
}
