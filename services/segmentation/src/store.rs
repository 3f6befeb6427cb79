//! Storing a measurement as an annotation in the map store. The caller's
//! signed identity (`x-sim-principal`, `x-sim-principal-sig`) is forwarded
//! unchanged, so the store authorizes the write (and the reads of a site map's
//! mesh asset) as the caller, not as this service.

use sim_kit::principal::{PRINCIPAL_HEADER, SIGNATURE_HEADER};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::MetadataMap;
use tonic::transport::{Channel, Endpoint};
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

    fn client(&self) -> Result<MapStoreServiceClient<Channel>, Error> {
        self.client.clone().map_err(|(url, message)| Error::MapStoreUrl { url, message })
    }

    /// `GetMap(name)` as the caller of `incoming` (NOT_FOUND, PERMISSION_DENIED
    /// pass through with the store's code).
    pub async fn get_map(&self, incoming: &MetadataMap, name: &str) -> Result<pb::Map, Error> {
        let mut client = self.client()?;
        let req = forwarded(incoming, pb::GetMapRequest { name: name.into() });
        async move { client.get_map(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("segmentation.measure.get_map", name))
            .await
    }

    /// `DownloadMapAsset(name)` as the caller of `incoming`, all chunks joined;
    /// more than `max_bytes` is [`Error::MapMeshTooLarge`].
    pub async fn download_asset(&self, incoming: &MetadataMap, name: &str, max_bytes: u64) -> Result<Vec<u8>, Error> {
        let mut client = self.client()?;
        let req = forwarded(incoming, pb::DownloadMapAssetRequest { name: name.into() });
        async move {
            let mut stream = client.download_map_asset(req).await.map_err(Error::Store)?.into_inner();
            let mut out = Vec::new();
            while let Some(msg) = stream.message().await.map_err(Error::Store)? {
                if out.len() as u64 + msg.chunk.len() as u64 > max_bytes {
                    return Err(Error::MapMeshTooLarge { asset: name.to_string(), max_bytes });
                }
                out.extend_from_slice(&msg.chunk);
            }
            Ok(out)
        }
        .instrument(tracing::info_span!("segmentation.measure.download", name))
        .await
    }

    /// `CreateAnnotation(parent, annotation, request_id)` as the caller of `incoming`.
    pub async fn create_annotation(
        &self,
        incoming: &MetadataMap,
        parent: &str,
        annotation: pb::Annotation,
        request_id: &str,
    ) -> Result<pb::Annotation, Error> {
        let mut client = self.client()?;
        let req = forwarded(
            incoming,
            pb::CreateAnnotationRequest {
                parent: parent.into(),
                annotation: Some(annotation),
                annotation_id: String::new(),
                request_id: request_id.into(),
            },
        );
        async move { client.create_annotation(req).await.map(|r| r.into_inner()).map_err(Error::Store) }
            .instrument(tracing::info_span!("segmentation.measure.store", parent))
            .await
    }
}

/// A request carrying the caller's signed principal from `incoming`.
fn forwarded<T>(incoming: &MetadataMap, msg: T) -> Request<T> {
    let mut req = Request::new(msg);
    for key in [PRINCIPAL_HEADER, SIGNATURE_HEADER] {
        if let Some(v) = incoming.get(key) {
            req.metadata_mut().insert(key, v.clone());
        }
    }
    req
}
