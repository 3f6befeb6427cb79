//! Storing a measurement as an annotation in the map store. The caller's
//! signed identity (`x-sim-principal`, `x-sim-principal-sig`) is forwarded
//! unchanged, so the store authorizes the write as the caller, not as this service.

use sim_kit::principal::{PRINCIPAL_HEADER, SIGNATURE_HEADER};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::metadata::MetadataMap;
use tonic::transport::{Channel, Endpoint};
use tonic::Request;
use tracing::Instrument as _;

use crate::Error;

/// A lazily connecting map store client.
#[derive(Debug, Clone)]
pub struct MapStore {
    client: Result<MapStoreServiceClient<Channel>, (String, String)>,
}

impl MapStore {
    /// Client of `url`; an invalid URL is reported on first use (the service still starts).
    pub fn connect_lazy(url: &str, max_message_bytes: usize) -> Self {
        let client = Endpoint::from_shared(url.to_string())
            .map(|e| MapStoreServiceClient::new(e.connect_lazy()).max_decoding_message_size(max_message_bytes))
            .map_err(|e| (url.to_string(), e.to_string()));
        Self { client }
    }

    /// `CreateAnnotation(parent, annotation, request_id)` as the caller of `incoming`.
    pub async fn create_annotation(
        &self,
        incoming: &MetadataMap,
        parent: &str,
        annotation: pb::Annotation,
        request_id: &str,
    ) -> Result<pb::Annotation, Error> {
        let mut client = self
            .client
            .clone()
            .map_err(|(url, message)| Error::MapStoreUrl { url, message })?;
        let mut req = Request::new(pb::CreateAnnotationRequest {
            parent: parent.into(),
            annotation: Some(annotation),
            annotation_id: String::new(),
            request_id: request_id.into(),
        });
        for key in [PRINCIPAL_HEADER, SIGNATURE_HEADER] {
            if let Some(v) = incoming.get(key) {
                req.metadata_mut().insert(key, v.clone());
            }
        }
        async move { client.create_annotation(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("segmentation.measure.store", parent))
            .await
    }
}
