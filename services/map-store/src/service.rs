//! `MapStoreService` trait implementation: each RPC delegates to its handler
//! in the resource modules and maps the error once (see [`crate::error`]).

use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_server::MapStoreService;
use tonic::{Request, Response, Status, Streaming};

use crate::MapStore;

#[tonic::async_trait]
impl MapStoreService for MapStore {
    type DownloadMapAssetStream = crate::maps::DownloadStream;

    async fn upload_map_asset(
        &self,
        r: Request<Streaming<pb::UploadMapAssetRequest>>,
    ) -> Result<Response<pb::MapAsset>, Status> {
        self.0.upload_map_asset(r).await.map(Response::new).map_err(Status::from)
    }

    async fn download_map_asset(
        &self,
        r: Request<pb::DownloadMapAssetRequest>,
    ) -> Result<Response<Self::DownloadMapAssetStream>, Status> {
        self.0.download_map_asset(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_site(&self, r: Request<pb::CreateSiteRequest>) -> Result<Response<pb::Site>, Status> {
        self.0.create_site(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_site(&self, r: Request<pb::GetSiteRequest>) -> Result<Response<pb::Site>, Status> {
        self.0.get_site(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_sites(&self, r: Request<pb::ListSitesRequest>) -> Result<Response<pb::ListSitesResponse>, Status> {
        self.0.list_sites(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_site(&self, r: Request<pb::UpdateSiteRequest>) -> Result<Response<pb::Site>, Status> {
        self.0.update_site(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_site(&self, r: Request<pb::DeleteSiteRequest>) -> Result<Response<pb::DeleteSiteResponse>, Status> {
        self.0.delete_site(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_structure(
        &self,
        r: Request<pb::CreateStructureRequest>,
    ) -> Result<Response<pb::Structure>, Status> {
        self.0.create_structure(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_structure(&self, r: Request<pb::GetStructureRequest>) -> Result<Response<pb::Structure>, Status> {
        self.0.get_structure(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_structures(
        &self,
        r: Request<pb::ListStructuresRequest>,
    ) -> Result<Response<pb::ListStructuresResponse>, Status> {
        self.0.list_structures(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_structure(
        &self,
        r: Request<pb::UpdateStructureRequest>,
    ) -> Result<Response<pb::Structure>, Status> {
        self.0.update_structure(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_structure(
        &self,
        r: Request<pb::DeleteStructureRequest>,
    ) -> Result<Response<pb::DeleteStructureResponse>, Status> {
        self.0.delete_structure(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_element(&self, r: Request<pb::CreateElementRequest>) -> Result<Response<pb::Element>, Status> {
        self.0.create_element(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_element(&self, r: Request<pb::GetElementRequest>) -> Result<Response<pb::Element>, Status> {
        self.0.get_element(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_elements(
        &self,
        r: Request<pb::ListElementsRequest>,
    ) -> Result<Response<pb::ListElementsResponse>, Status> {
        self.0.list_elements(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_element(
        &self,
        r: Request<pb::DeleteElementRequest>,
    ) -> Result<Response<pb::DeleteElementResponse>, Status> {
        self.0.delete_element(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_map(&self, r: Request<pb::CreateMapRequest>) -> Result<Response<pb::Map>, Status> {
        self.0.create_map(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_map(&self, r: Request<pb::GetMapRequest>) -> Result<Response<pb::Map>, Status> {
        self.0.get_map(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_maps(&self, r: Request<pb::ListMapsRequest>) -> Result<Response<pb::ListMapsResponse>, Status> {
        self.0.list_maps(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_map(&self, r: Request<pb::UpdateMapRequest>) -> Result<Response<pb::Map>, Status> {
        self.0.update_map(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_map(&self, r: Request<pb::DeleteMapRequest>) -> Result<Response<pb::DeleteMapResponse>, Status> {
        self.0.delete_map(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_anchor_record(
        &self,
        r: Request<pb::CreateAnchorRecordRequest>,
    ) -> Result<Response<pb::Anchor>, Status> {
        self.0.create_anchor(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_anchor(&self, r: Request<pb::GetAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        self.0.get_anchor(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_anchors(
        &self,
        r: Request<pb::ListAnchorsRequest>,
    ) -> Result<Response<pb::ListAnchorsResponse>, Status> {
        self.0.list_anchors(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_anchor(&self, r: Request<pb::UpdateAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        self.0.update_anchor(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_anchor(
        &self,
        r: Request<pb::DeleteAnchorRequest>,
    ) -> Result<Response<pb::DeleteAnchorResponse>, Status> {
        self.0.delete_anchor(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_panorama(&self, r: Request<pb::CreatePanoramaRequest>) -> Result<Response<pb::Panorama>, Status> {
        self.0.create_panorama(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_panorama(&self, r: Request<pb::GetPanoramaRequest>) -> Result<Response<pb::Panorama>, Status> {
        self.0.get_panorama(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_panoramas(
        &self,
        r: Request<pb::ListPanoramasRequest>,
    ) -> Result<Response<pb::ListPanoramasResponse>, Status> {
        self.0.list_panoramas(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_panorama(
        &self,
        r: Request<pb::DeletePanoramaRequest>,
    ) -> Result<Response<pb::DeletePanoramaResponse>, Status> {
        self.0.delete_panorama(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_inspection(
        &self,
        r: Request<pb::CreateInspectionRequest>,
    ) -> Result<Response<pb::Inspection>, Status> {
        self.0.create_inspection(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_inspection(&self, r: Request<pb::GetInspectionRequest>) -> Result<Response<pb::Inspection>, Status> {
        self.0.get_inspection(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_inspections(
        &self,
        r: Request<pb::ListInspectionsRequest>,
    ) -> Result<Response<pb::ListInspectionsResponse>, Status> {
        self.0.list_inspections(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_inspection(
        &self,
        r: Request<pb::UpdateInspectionRequest>,
    ) -> Result<Response<pb::Inspection>, Status> {
        self.0.update_inspection(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_inspection(
        &self,
        r: Request<pb::DeleteInspectionRequest>,
    ) -> Result<Response<pb::DeleteInspectionResponse>, Status> {
        self.0.delete_inspection(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_annotation(
        &self,
        r: Request<pb::CreateAnnotationRequest>,
    ) -> Result<Response<pb::Annotation>, Status> {
        self.0.create_annotation(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_annotation(&self, r: Request<pb::GetAnnotationRequest>) -> Result<Response<pb::Annotation>, Status> {
        self.0.get_annotation(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_annotations(
        &self,
        r: Request<pb::ListAnnotationsRequest>,
    ) -> Result<Response<pb::ListAnnotationsResponse>, Status> {
        self.0.list_annotations(r).await.map(Response::new).map_err(Status::from)
    }

    async fn update_annotation(
        &self,
        r: Request<pb::UpdateAnnotationRequest>,
    ) -> Result<Response<pb::Annotation>, Status> {
        self.0.update_annotation(r).await.map(Response::new).map_err(Status::from)
    }

    async fn delete_annotation(
        &self,
        r: Request<pb::DeleteAnnotationRequest>,
    ) -> Result<Response<pb::DeleteAnnotationResponse>, Status> {
        self.0.delete_annotation(r).await.map(Response::new).map_err(Status::from)
    }

    async fn create_alignment(
        &self,
        r: Request<pb::CreateAlignmentRequest>,
    ) -> Result<Response<pb::Alignment>, Status> {
        self.0.create_alignment(r).await.map(Response::new).map_err(Status::from)
    }

    async fn get_alignment(&self, r: Request<pb::GetAlignmentRequest>) -> Result<Response<pb::Alignment>, Status> {
        self.0.get_alignment(r).await.map(Response::new).map_err(Status::from)
    }

    async fn list_alignments(
        &self,
        r: Request<pb::ListAlignmentsRequest>,
    ) -> Result<Response<pb::ListAlignmentsResponse>, Status> {
        self.0.list_alignments(r).await.map(Response::new).map_err(Status::from)
    }
}
