//! The `MapStoreService` trait: each RPC calls its handler
//! ([`crate::handlers`], [`crate::assets`]) and converts the error once
//! (`?` through [`sim_kit::impl_status_from!`]).

use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_server::MapStoreService;
use tonic::{Request, Response, Status, Streaming};

use crate::MapStore;

macro_rules! rpcs {
    ($($rpc:ident($req:ty) -> $resp:ty;)+) => {
        #[tonic::async_trait]
        impl MapStoreService for MapStore {
            type DownloadMapAssetStream = crate::assets::DownloadStream;
            $(async fn $rpc(&self, r: Request<$req>) -> Result<Response<$resp>, Status> {
                Ok(Response::new(self.0.$rpc(r).await?))
            })+
        }
    };
}

rpcs! {
    upload_map_asset(Streaming<pb::UploadMapAssetRequest>) -> pb::MapAsset;
    download_map_asset(pb::DownloadMapAssetRequest) -> Self::DownloadMapAssetStream;
    create_site(pb::CreateSiteRequest) -> pb::Site;
    get_site(pb::GetSiteRequest) -> pb::Site;
    list_sites(pb::ListSitesRequest) -> pb::ListSitesResponse;
    update_site(pb::UpdateSiteRequest) -> pb::Site;
    delete_site(pb::DeleteSiteRequest) -> pb::DeleteSiteResponse;
    create_structure(pb::CreateStructureRequest) -> pb::Structure;
    get_structure(pb::GetStructureRequest) -> pb::Structure;
    list_structures(pb::ListStructuresRequest) -> pb::ListStructuresResponse;
    update_structure(pb::UpdateStructureRequest) -> pb::Structure;
    delete_structure(pb::DeleteStructureRequest) -> pb::DeleteStructureResponse;
    create_element(pb::CreateElementRequest) -> pb::Element;
    get_element(pb::GetElementRequest) -> pb::Element;
    list_elements(pb::ListElementsRequest) -> pb::ListElementsResponse;
    delete_element(pb::DeleteElementRequest) -> pb::DeleteElementResponse;
    create_map(pb::CreateMapRequest) -> pb::Map;
    get_map(pb::GetMapRequest) -> pb::Map;
    list_maps(pb::ListMapsRequest) -> pb::ListMapsResponse;
    update_map(pb::UpdateMapRequest) -> pb::Map;
    delete_map(pb::DeleteMapRequest) -> pb::DeleteMapResponse;
    create_anchor_record(pb::CreateAnchorRecordRequest) -> pb::Anchor;
    get_anchor(pb::GetAnchorRequest) -> pb::Anchor;
    list_anchors(pb::ListAnchorsRequest) -> pb::ListAnchorsResponse;
    update_anchor(pb::UpdateAnchorRequest) -> pb::Anchor;
    delete_anchor(pb::DeleteAnchorRequest) -> pb::DeleteAnchorResponse;
    create_panorama(pb::CreatePanoramaRequest) -> pb::Panorama;
    get_panorama(pb::GetPanoramaRequest) -> pb::Panorama;
    list_panoramas(pb::ListPanoramasRequest) -> pb::ListPanoramasResponse;
    delete_panorama(pb::DeletePanoramaRequest) -> pb::DeletePanoramaResponse;
    create_inspection(pb::CreateInspectionRequest) -> pb::Inspection;
    get_inspection(pb::GetInspectionRequest) -> pb::Inspection;
    list_inspections(pb::ListInspectionsRequest) -> pb::ListInspectionsResponse;
    update_inspection(pb::UpdateInspectionRequest) -> pb::Inspection;
    delete_inspection(pb::DeleteInspectionRequest) -> pb::DeleteInspectionResponse;
    create_annotation(pb::CreateAnnotationRequest) -> pb::Annotation;
    get_annotation(pb::GetAnnotationRequest) -> pb::Annotation;
    list_annotations(pb::ListAnnotationsRequest) -> pb::ListAnnotationsResponse;
    update_annotation(pb::UpdateAnnotationRequest) -> pb::Annotation;
    delete_annotation(pb::DeleteAnnotationRequest) -> pb::DeleteAnnotationResponse;
    create_alignment(pb::CreateAlignmentRequest) -> pb::Alignment;
    get_alignment(pb::GetAlignmentRequest) -> pb::Alignment;
    list_alignments(pb::ListAlignmentsRequest) -> pb::ListAlignmentsResponse;
}
