//! TEST SUPPORT ONLY: a minimal in-memory `MapStoreService` with just the RPCs
//! the session service calls (the real `sim-map-store` was not ready when these
//! tests were written). It verifies the signed principal and its site like the
//! real store, honours `request_id` idempotency and optimistic `version`s.
//! Every other RPC answers UNIMPLEMENTED.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};

use sim_kit::principal::{Principal, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_server::MapStoreService;
use tonic::{Request, Response, Status, Streaming};

#[derive(Debug, Default)]
pub struct Data {
    pub inspections: HashMap<String, pb::Inspection>,
    pub maps: HashMap<String, pb::Map>,
    pub alignments: HashMap<String, pb::Alignment>,
    pub panoramas: BTreeMap<String, pb::Panorama>,
    pub annotations: BTreeMap<String, pb::Annotation>,
    /// request_id -> annotation name.
    pub requests: HashMap<String, String>,
    /// Subjects of the principals seen, per RPC.
    pub callers: Vec<(String, String)>,
    pub next_id: u64,
}

#[derive(Debug, Clone)]
pub struct MemoryMapStore {
    pub data: Arc<Mutex<Data>>,
    verifier: Verifier,
}

fn site_of(name: &str) -> &str {
    name.split('/').nth(1).unwrap_or_default()
}

impl MemoryMapStore {
    pub fn new(verifier: Verifier) -> Self {
        Self { data: Arc::new(Mutex::new(Data::default())), verifier }
    }

    fn data(&self) -> std::sync::MutexGuard<'_, Data> {
        self.data.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn check<T>(&self, rpc: &str, req: &Request<T>, name: &str) -> Result<Principal, Status> {
        let p = self.verifier.principal(req)?;
        p.require_site(site_of(name))?;
        self.data().callers.push((rpc.to_string(), p.subject.clone()));
        Ok(p)
    }

    pub fn put_inspection(&self, i: pb::Inspection) {
        self.data().inspections.insert(i.name.clone(), i);
    }
    pub fn put_map(&self, m: pb::Map) {
        self.data().maps.insert(m.name.clone(), m);
    }
    pub fn put_alignment(&self, a: pb::Alignment) {
        self.data().alignments.insert(a.name.clone(), a);
    }
    pub fn put_panorama(&self, p: pb::Panorama) {
        self.data().panoramas.insert(p.name.clone(), p);
    }
    pub fn annotation_count(&self) -> usize {
        self.data().annotations.len()
    }
}

fn get<T: Clone>(m: &HashMap<String, T>, name: &str) -> Result<Response<T>, Status> {
    m.get(name).cloned().map(Response::new).ok_or_else(|| Status::not_found(format!("{name} not found")))
}

fn unimplemented(rpc: &str) -> Status {
    Status::unimplemented(format!("memory map store: {rpc}"))
}

#[tonic::async_trait]
impl MapStoreService for MemoryMapStore {
    type DownloadMapAssetStream = futures::stream::Empty<Result<pb::DownloadMapAssetResponse, Status>>;

    async fn get_inspection(&self, r: Request<pb::GetInspectionRequest>) -> Result<Response<pb::Inspection>, Status> {
        self.check("GetInspection", &r, &r.get_ref().name)?;
        get(&self.data().inspections, &r.get_ref().name)
    }

    async fn get_map(&self, r: Request<pb::GetMapRequest>) -> Result<Response<pb::Map>, Status> {
        self.check("GetMap", &r, &r.get_ref().name)?;
        get(&self.data().maps, &r.get_ref().name)
    }

    async fn get_alignment(&self, r: Request<pb::GetAlignmentRequest>) -> Result<Response<pb::Alignment>, Status> {
        self.check("GetAlignment", &r, &r.get_ref().name)?;
        get(&self.data().alignments, &r.get_ref().name)
    }

    async fn list_panoramas(
        &self,
        r: Request<pb::ListPanoramasRequest>,
    ) -> Result<Response<pb::ListPanoramasResponse>, Status> {
        self.check("ListPanoramas", &r, &r.get_ref().parent)?;
        let prefix = format!("{}/panoramas/", r.get_ref().parent);
        let panoramas = self.data().panoramas.values().filter(|p| p.name.starts_with(&prefix)).cloned().collect();
        Ok(Response::new(pb::ListPanoramasResponse { panoramas, next_page_token: String::new() }))
    }

    async fn list_annotations(
        &self,
        r: Request<pb::ListAnnotationsRequest>,
    ) -> Result<Response<pb::ListAnnotationsResponse>, Status> {
        self.check("ListAnnotations", &r, &r.get_ref().parent)?;
        let prefix = format!("{}/annotations/", r.get_ref().parent);
        let annotations = self.data().annotations.values().filter(|a| a.name.starts_with(&prefix)).cloned().collect();
        Ok(Response::new(pb::ListAnnotationsResponse { annotations, next_page_token: String::new() }))
    }

    async fn get_annotation(&self, r: Request<pb::GetAnnotationRequest>) -> Result<Response<pb::Annotation>, Status> {
        self.check("GetAnnotation", &r, &r.get_ref().name)?;
        let d = self.data();
        d.annotations.get(&r.get_ref().name).cloned().map(Response::new).ok_or_else(|| Status::not_found("annotation"))
    }

    async fn create_annotation(
        &self,
        r: Request<pb::CreateAnnotationRequest>,
    ) -> Result<Response<pb::Annotation>, Status> {
        let p = self.check("CreateAnnotation", &r, &r.get_ref().parent)?;
        let req = r.into_inner();
        let mut d = self.data();
        if let Some(name) = d.requests.get(&req.request_id).cloned() {
            return d.annotations.get(&name).cloned().map(Response::new).ok_or_else(|| Status::not_found("deleted"));
        }
        d.next_id += 1;
        let id = if req.annotation_id.is_empty() { format!("a{}", d.next_id) } else { req.annotation_id };
        let name = format!("{}/annotations/{id}", req.parent);
        if d.annotations.contains_key(&name) {
            return Err(Status::already_exists(name));
        }
        let a =
            pb::Annotation { name: name.clone(), author: p.subject, version: 1, ..req.annotation.unwrap_or_default() };
        d.annotations.insert(name.clone(), a.clone());
        if !req.request_id.is_empty() {
            d.requests.insert(req.request_id, name);
        }
        Ok(Response::new(a))
    }

    async fn update_annotation(
        &self,
        r: Request<pb::UpdateAnnotationRequest>,
    ) -> Result<Response<pb::Annotation>, Status> {
        let incoming = r.get_ref().annotation.clone().unwrap_or_default();
        self.check("UpdateAnnotation", &r, &incoming.name)?;
        let mut d = self.data();
        let stored = d.annotations.get_mut(&incoming.name).ok_or_else(|| Status::not_found("annotation"))?;
        if incoming.version != 0 && incoming.version != stored.version {
            return Err(Status::aborted(format!("version {} is stale", incoming.version)));
        }
        let paths = r.get_ref().update_mask.as_ref().map(|m| m.paths.clone()).unwrap_or_default();
        let all = paths.is_empty();
        if all || paths.iter().any(|p| p == "notes") {
            stored.notes = incoming.notes.clone();
        }
        if all || paths.iter().any(|p| ["geometry", "point", "boundary", "box"].contains(&p.as_str())) {
            stored.geometry = incoming.geometry.clone();
        }
        stored.version += 1;
        Ok(Response::new(stored.clone()))
    }

    async fn delete_annotation(
        &self,
        r: Request<pb::DeleteAnnotationRequest>,
    ) -> Result<Response<pb::DeleteAnnotationResponse>, Status> {
        self.check("DeleteAnnotation", &r, &r.get_ref().name)?;
        let mut d = self.data();
        let req = r.get_ref();
        let stored = d.annotations.get(&req.name).ok_or_else(|| Status::not_found("annotation"))?;
        if req.version != 0 && req.version != stored.version {
            return Err(Status::aborted("stale version"));
        }
        d.annotations.remove(&req.name);
        Ok(Response::new(pb::DeleteAnnotationResponse {}))
    }

    async fn upload_map_asset(
        &self,
        _r: Request<Streaming<pb::UploadMapAssetRequest>>,
    ) -> Result<Response<pb::MapAsset>, Status> {
        Err(Status::unimplemented("memory map store: upload_map_asset"))
    }

    async fn download_map_asset(
        &self,
        _r: Request<pb::DownloadMapAssetRequest>,
    ) -> Result<Response<Self::DownloadMapAssetStream>, Status> {
        Err(Status::unimplemented("memory map store: download_map_asset"))
    }

    async fn create_site(&self, _r: Request<pb::CreateSiteRequest>) -> Result<Response<pb::Site>, Status> {
        Err(unimplemented("create_site"))
    }

    async fn get_site(&self, _r: Request<pb::GetSiteRequest>) -> Result<Response<pb::Site>, Status> {
        Err(unimplemented("get_site"))
    }

    async fn list_sites(&self, _r: Request<pb::ListSitesRequest>) -> Result<Response<pb::ListSitesResponse>, Status> {
        Err(unimplemented("list_sites"))
    }

    async fn update_site(&self, _r: Request<pb::UpdateSiteRequest>) -> Result<Response<pb::Site>, Status> {
        Err(unimplemented("update_site"))
    }

    async fn delete_site(
        &self,
        _r: Request<pb::DeleteSiteRequest>,
    ) -> Result<Response<pb::DeleteSiteResponse>, Status> {
        Err(unimplemented("delete_site"))
    }

    async fn create_structure(
        &self,
        _r: Request<pb::CreateStructureRequest>,
    ) -> Result<Response<pb::Structure>, Status> {
        Err(unimplemented("create_structure"))
    }

    async fn get_structure(&self, _r: Request<pb::GetStructureRequest>) -> Result<Response<pb::Structure>, Status> {
        Err(unimplemented("get_structure"))
    }

    async fn list_structures(
        &self,
        _r: Request<pb::ListStructuresRequest>,
    ) -> Result<Response<pb::ListStructuresResponse>, Status> {
        Err(unimplemented("list_structures"))
    }

    async fn update_structure(
        &self,
        _r: Request<pb::UpdateStructureRequest>,
    ) -> Result<Response<pb::Structure>, Status> {
        Err(unimplemented("update_structure"))
    }

    async fn delete_structure(
        &self,
        _r: Request<pb::DeleteStructureRequest>,
    ) -> Result<Response<pb::DeleteStructureResponse>, Status> {
        Err(unimplemented("delete_structure"))
    }

    async fn create_element(&self, _r: Request<pb::CreateElementRequest>) -> Result<Response<pb::Element>, Status> {
        Err(unimplemented("create_element"))
    }

    async fn get_element(&self, _r: Request<pb::GetElementRequest>) -> Result<Response<pb::Element>, Status> {
        Err(unimplemented("get_element"))
    }

    async fn list_elements(
        &self,
        _r: Request<pb::ListElementsRequest>,
    ) -> Result<Response<pb::ListElementsResponse>, Status> {
        Err(unimplemented("list_elements"))
    }

    async fn delete_element(
        &self,
        _r: Request<pb::DeleteElementRequest>,
    ) -> Result<Response<pb::DeleteElementResponse>, Status> {
        Err(unimplemented("delete_element"))
    }

    async fn create_map(&self, _r: Request<pb::CreateMapRequest>) -> Result<Response<pb::Map>, Status> {
        Err(unimplemented("create_map"))
    }

    async fn list_maps(&self, _r: Request<pb::ListMapsRequest>) -> Result<Response<pb::ListMapsResponse>, Status> {
        Err(unimplemented("list_maps"))
    }

    async fn update_map(&self, _r: Request<pb::UpdateMapRequest>) -> Result<Response<pb::Map>, Status> {
        Err(unimplemented("update_map"))
    }

    async fn delete_map(&self, _r: Request<pb::DeleteMapRequest>) -> Result<Response<pb::DeleteMapResponse>, Status> {
        Err(unimplemented("delete_map"))
    }

    async fn create_anchor_record(
        &self,
        _r: Request<pb::CreateAnchorRecordRequest>,
    ) -> Result<Response<pb::Anchor>, Status> {
        Err(unimplemented("create_anchor_record"))
    }

    async fn get_anchor(&self, _r: Request<pb::GetAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        Err(unimplemented("get_anchor"))
    }

    async fn list_anchors(
        &self,
        _r: Request<pb::ListAnchorsRequest>,
    ) -> Result<Response<pb::ListAnchorsResponse>, Status> {
        Err(unimplemented("list_anchors"))
    }

    async fn update_anchor(&self, _r: Request<pb::UpdateAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        Err(unimplemented("update_anchor"))
    }

    async fn delete_anchor(
        &self,
        _r: Request<pb::DeleteAnchorRequest>,
    ) -> Result<Response<pb::DeleteAnchorResponse>, Status> {
        Err(unimplemented("delete_anchor"))
    }

    async fn create_panorama(&self, _r: Request<pb::CreatePanoramaRequest>) -> Result<Response<pb::Panorama>, Status> {
        Err(unimplemented("create_panorama"))
    }

    async fn get_panorama(&self, _r: Request<pb::GetPanoramaRequest>) -> Result<Response<pb::Panorama>, Status> {
        Err(unimplemented("get_panorama"))
    }

    async fn delete_panorama(
        &self,
        _r: Request<pb::DeletePanoramaRequest>,
    ) -> Result<Response<pb::DeletePanoramaResponse>, Status> {
        Err(unimplemented("delete_panorama"))
    }

    async fn create_inspection(
        &self,
        _r: Request<pb::CreateInspectionRequest>,
    ) -> Result<Response<pb::Inspection>, Status> {
        Err(unimplemented("create_inspection"))
    }

    async fn list_inspections(
        &self,
        _r: Request<pb::ListInspectionsRequest>,
    ) -> Result<Response<pb::ListInspectionsResponse>, Status> {
        Err(unimplemented("list_inspections"))
    }

    async fn update_inspection(
        &self,
        _r: Request<pb::UpdateInspectionRequest>,
    ) -> Result<Response<pb::Inspection>, Status> {
        Err(unimplemented("update_inspection"))
    }

    async fn delete_inspection(
        &self,
        _r: Request<pb::DeleteInspectionRequest>,
    ) -> Result<Response<pb::DeleteInspectionResponse>, Status> {
        Err(unimplemented("delete_inspection"))
    }

    async fn create_alignment(
        &self,
        _r: Request<pb::CreateAlignmentRequest>,
    ) -> Result<Response<pb::Alignment>, Status> {
        Err(unimplemented("create_alignment"))
    }

    async fn list_alignments(
        &self,
        _r: Request<pb::ListAlignmentsRequest>,
    ) -> Result<Response<pb::ListAlignmentsResponse>, Status> {
        Err(unimplemented("list_alignments"))
    }
}
