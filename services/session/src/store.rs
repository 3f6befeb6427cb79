//! The map store as the session service uses it: thin calls on
//! [`sim_client::MapStoreClient`], which signs the stream's verified principal
//! again for every call (the one documented identity-forwarding choice: a
//! session outlives the signature's replay window; see `sim_client`), and
//! [`sim_client::list_all`] for paging.

use std::future::Future;

use sim_client::MapStoreClient;
use sim_kit::names::{AnnotationName, InspectionName, MapName, PanoramaName, SiteName};
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::transport::Channel;
use tonic::{Request, Response, Status};
use tracing::Instrument as _;

use crate::Error;

/// Page size of list calls, and the most pages read (a session bigger than
/// this many annotations is cut off with a warning).
const PAGE_SIZE: i32 = 500;
const MAX_PAGES: usize = 100;

type Grpc = MapStoreServiceClient<Channel>;

/// See the module docs.
#[derive(Debug, Clone)]
pub(crate) struct MapStore {
    client: MapStoreClient,
}

impl MapStore {
    pub(crate) fn new(client: MapStoreClient) -> Self {
        Self { client }
    }

    /// One call of `rpc` with `msg` for `p`, in `span`.
    async fn call<T, R, F, Fut>(&self, p: &Principal, span: tracing::Span, msg: T, rpc: F) -> Result<R, Error>
    where
        F: FnOnce(Grpc, Request<T>) -> Fut,
        Fut: Future<Output = Result<Response<R>, Status>>,
    {
        let req = self.client.request(p, msg);
        rpc(self.client.grpc(), req).instrument(span).await.map(Response::into_inner).map_err(Error::store)
    }

    pub(crate) async fn get_inspection(&self, p: &Principal, name: &InspectionName) -> Result<pb::Inspection, Error> {
        let msg = pb::GetInspectionRequest { name: name.to_string() };
        let span = tracing::info_span!("session.store.get_inspection");
        self.call(p, span, msg, |mut c, r| async move { c.get_inspection(r).await }).await
    }

    pub(crate) async fn get_map(&self, p: &Principal, name: &MapName) -> Result<pb::Map, Error> {
        let msg = pb::GetMapRequest { name: name.to_string() };
        let span = tracing::info_span!("session.store.get_map");
        self.call(p, span, msg, |mut c, r| async move { c.get_map(r).await }).await
    }

    pub(crate) async fn get_alignment(
        &self,
        p: &Principal,
        name: &sim_kit::names::AlignmentName,
    ) -> Result<pb::Alignment, Error> {
        let msg = pb::GetAlignmentRequest { name: name.to_string() };
        let span = tracing::info_span!("session.store.get_alignment");
        self.call(p, span, msg, |mut c, r| async move { c.get_alignment(r).await }).await
    }

    pub(crate) async fn get_panorama(&self, p: &Principal, name: &PanoramaName) -> Result<pb::Panorama, Error> {
        let msg = pb::GetPanoramaRequest { name: name.to_string() };
        let span = tracing::info_span!("session.store.get_panorama");
        self.call(p, span, msg, |mut c, r| async move { c.get_panorama(r).await }).await
    }

    pub(crate) async fn create_annotation(
        &self,
        p: &Principal,
        msg: pb::CreateAnnotationRequest,
    ) -> Result<pb::Annotation, Error> {
        let span = tracing::info_span!("session.store.create_annotation");
        self.call(p, span, msg, |mut c, r| async move { c.create_annotation(r).await }).await
    }

    pub(crate) async fn update_annotation(
        &self,
        p: &Principal,
        msg: pb::UpdateAnnotationRequest,
    ) -> Result<pb::Annotation, Error> {
        let span = tracing::info_span!("session.store.update_annotation");
        self.call(p, span, msg, |mut c, r| async move { c.update_annotation(r).await }).await
    }

    pub(crate) async fn delete_annotation(
        &self,
        p: &Principal,
        name: &AnnotationName,
        version: i64,
    ) -> Result<(), Error> {
        let msg = pb::DeleteAnnotationRequest { name: name.to_string(), version };
        let span = tracing::info_span!("session.store.delete_annotation");
        self.call(p, span, msg, |mut c, r| async move { c.delete_annotation(r).await }).await.map(|_| ())
    }

    /// Every inspection of `site` that is not completed.
    pub(crate) async fn list_open_inspections(
        &self,
        p: &Principal,
        site: &SiteName,
    ) -> Result<Vec<pb::Inspection>, Error> {
        let span = tracing::info_span!("session.store.list_open_inspections", site = %site);
        let parent = site.to_string();
        let listed = sim_client::list_all(MAX_PAGES, |page_token| {
            let msg = pb::ListInspectionsRequest {
                parent: parent.clone(),
                page_size: PAGE_SIZE,
                page_token,
                ..Default::default()
            };
            let req = self.client.request(p, msg);
            let mut c = self.client.grpc();
            async move {
                let r = c.list_inspections(req).await.map_err(Error::store)?.into_inner();
                Ok::<_, Error>((r.inspections, r.next_page_token))
            }
        })
        .instrument(span)
        .await?;
        let completed = pb::InspectionState::Completed as i32;
        Ok(listed.items.into_iter().filter(|i| i.state != completed).collect())
    }

    /// Every annotation of `inspection` (in m_r).
    pub(crate) async fn list_annotations(
        &self,
        p: &Principal,
        inspection: &InspectionName,
    ) -> Result<Vec<pb::Annotation>, Error> {
        let span = tracing::info_span!("session.store.list_annotations", inspection = %inspection);
        let parent = inspection.to_string();
        let listed = sim_client::list_all(MAX_PAGES, |page_token| {
            let msg = pb::ListAnnotationsRequest {
                parent: parent.clone(),
                page_size: PAGE_SIZE,
                page_token,
                ..Default::default()
            };
            let req = self.client.request(p, msg);
            let mut c = self.client.grpc();
            async move {
                let r = c.list_annotations(req).await.map_err(Error::store)?.into_inner();
                Ok::<_, Error>((r.annotations, r.next_page_token))
            }
        })
        .instrument(span.clone())
        .await?;
        if listed.truncated {
            span.in_scope(|| tracing::warn!(count = listed.items.len(), "annotation list truncated"));
        }
        Ok(listed.items)
    }

    /// Every panorama placed in `map` (in m_r).
    pub(crate) async fn list_panoramas(&self, p: &Principal, map: &MapName) -> Result<Vec<pb::Panorama>, Error> {
        let span = tracing::info_span!("session.store.list_panoramas", map = %map);
        let parent = map.to_string();
        let listed = sim_client::list_all(MAX_PAGES, |page_token| {
            let msg = pb::ListPanoramasRequest { parent: parent.clone(), page_size: PAGE_SIZE, page_token };
            let req = self.client.request(p, msg);
            let mut c = self.client.grpc();
            async move {
                let r = c.list_panoramas(req).await.map_err(Error::store)?.into_inner();
                Ok::<_, Error>((r.panoramas, r.next_page_token))
            }
        })
        .instrument(span)
        .await?;
        Ok(listed.items)
    }
}
