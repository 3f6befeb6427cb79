//! The `MapStoreService`. Every RPC verifies the caller, validates its
//! request into the typed value ([`crate::validate`]), calls one store
//! function (the store checks what needs stored data, such as the frame of the
//! map a pose is placed in) and converts the row ([`crate::wire`]); its error
//! becomes a `Status` once, by `?` ([`sim_kit::impl_status_from!`]).
//!
//! Most RPCs have one of six shapes, written once in [`service!`]; the table
//! at its call lists every RPC by shape, the others follow it.

use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_server::MapStoreService;
use tonic::{Request, Response, Status, Streaming};
use tracing::instrument;

use crate::error::Error;
use crate::validate::{self, authorized, inspections as vi, list, maps as vm, sites as vs};
use crate::wire::IntoPb;
use crate::{MapStore, Svc};

/// The handlers of the table's RPCs (on [`Svc`]) and the trait implementation
/// that calls them, and the other handlers, by name.
macro_rules! service {
    (
        get { $($get:ident($get_req:ident) -> $get_resp:ident, $get_span:literal;)* }
        delete { $($del:ident($del_req:ident) -> $del_resp:ident, $del_span:literal;)* }
        list { $($list:ident($list_req:ident) -> $list_resp:ident { $list_items:ident }, $list_span:literal;)* }
        filtered {
            $($flist:ident($flist_req:ident) -> $flist_resp:ident { $flist_items:ident } = $flist_v:path,
                $flist_span:literal;)*
        }
        create {
            $($create:ident($create_req:ident) -> $create_resp:ident = $create_v:path => $create_store:ident,
                $create_span:literal, $create_field:ident;)*
        }
        update { $($update:ident($update_req:ident) -> $update_resp:ident = $update_v:path, $update_span:literal;)* }
        other { $($other:ident($other_req:ty) -> $other_resp:ty;)* }
    ) => {
        impl Svc {
            // Get: the name, authorized; the row as a message.
            $(#[instrument(name = $get_span, skip_all, fields(name = %r.get_ref().name))]
            async fn $get(&self, r: Request<pb::$get_req>) -> Result<pb::$get_resp, Error> {
                let name = authorized(&self.caller(&r)?, "name", &r.get_ref().name)?;
                Ok(self.store.$get(&name).await?.into_pb())
            })*

            // Delete: the name, authorized, at the version expected.
            $(#[instrument(name = $del_span, skip_all, fields(name = %r.get_ref().name))]
            async fn $del(&self, r: Request<pb::$del_req>) -> Result<pb::$del_resp, Error> {
                let v = validate::delete(&self.caller(&r)?, &r.get_ref().name, r.get_ref().version)?;
                self.store.$del(&v.name, v.version).await?;
                Ok(pb::$del_resp {})
            })*

            // List: one page of the children of the parent.
            $(#[instrument(name = $list_span, skip_all, fields(parent = %r.get_ref().parent))]
            async fn $list(&self, r: Request<pb::$list_req>) -> Result<pb::$list_resp, Error> {
                let v = list(&self.caller(&r)?, &r.get_ref().parent, r.get_ref())?;
                let out = self.store.$list(&v.parent, &v.page).await?;
                let $list_items = out.items.into_iter().map(IntoPb::into_pb).collect();
                Ok(pb::$list_resp { $list_items, next_page_token: out.next_page_token })
            })*

            // Filtered list: one page of the children of the parent that pass the filter.
            $(#[instrument(name = $flist_span, skip_all, fields(parent = %r.get_ref().parent))]
            async fn $flist(&self, r: Request<pb::$flist_req>) -> Result<pb::$flist_resp, Error> {
                let v = $flist_v(&self.caller(&r)?, r.get_ref())?;
                let out = self.store.$flist(&v.parent, &v.filter, &v.page).await?;
                let $flist_items = out.items.into_iter().map(IntoPb::into_pb).collect();
                Ok(pb::$flist_resp { $flist_items, next_page_token: out.next_page_token })
            })*

            // Create: the typed new resource, stored (idempotent on its request id).
            $(#[instrument(name = $create_span, skip_all, fields($create_field = %r.get_ref().$create_field))]
            async fn $create(&self, r: Request<pb::$create_req>) -> Result<pb::$create_resp, Error> {
                let v = $create_v(&self.caller(&r)?, r.get_ref())?;
                Ok(self.store.$create_store(&v.name, &v.new, v.request_id.as_deref()).await?.into_pb())
            })*

            // Update: the typed patch, applied at the version expected.
            $(#[instrument(name = $update_span, skip_all)]
            async fn $update(&self, r: Request<pb::$update_req>) -> Result<pb::$update_resp, Error> {
                let v = $update_v(&self.caller(&r)?, r.get_ref())?;
                Ok(self.store.$update(&v.name, &v.patch, v.version).await?.into_pb())
            })*
        }

        #[tonic::async_trait]
        impl MapStoreService for MapStore {
            type DownloadMapAssetStream = crate::assets::DownloadStream;
            type DownloadInspectionExportStream = crate::export::ExportStream;
            $(async fn $get(&self, r: Request<pb::$get_req>) -> Result<Response<pb::$get_resp>, Status> {
                Ok(Response::new(self.0.$get(r).await?))
            })*
            $(async fn $del(&self, r: Request<pb::$del_req>) -> Result<Response<pb::$del_resp>, Status> {
                Ok(Response::new(self.0.$del(r).await?))
            })*
            $(async fn $list(&self, r: Request<pb::$list_req>) -> Result<Response<pb::$list_resp>, Status> {
                Ok(Response::new(self.0.$list(r).await?))
            })*
            $(async fn $flist(&self, r: Request<pb::$flist_req>) -> Result<Response<pb::$flist_resp>, Status> {
                Ok(Response::new(self.0.$flist(r).await?))
            })*
            $(async fn $create(&self, r: Request<pb::$create_req>) -> Result<Response<pb::$create_resp>, Status> {
                Ok(Response::new(self.0.$create(r).await?))
            })*
            $(async fn $update(&self, r: Request<pb::$update_req>) -> Result<Response<pb::$update_resp>, Status> {
                Ok(Response::new(self.0.$update(r).await?))
            })*
            $(async fn $other(&self, r: Request<$other_req>) -> Result<Response<$other_resp>, Status> {
                Ok(Response::new(self.0.$other(r).await?))
            })*
        }
    };
}

#[rustfmt::skip]
service! {
    get {
        get_site(GetSiteRequest) -> Site, "map_store.site.get";
        get_structure(GetStructureRequest) -> Structure, "map_store.structure.get";
        get_element(GetElementRequest) -> Element, "map_store.element.get";
        get_map(GetMapRequest) -> Map, "map_store.map.get";
        get_panorama(GetPanoramaRequest) -> Panorama, "map_store.panorama.get";
        get_inspection(GetInspectionRequest) -> Inspection, "map_store.inspection.get";
        get_annotation(GetAnnotationRequest) -> Annotation, "map_store.annotation.get";
        get_alignment(GetAlignmentRequest) -> Alignment, "map_store.alignment.get";
    }
    delete {
        delete_site(DeleteSiteRequest) -> DeleteSiteResponse, "map_store.site.delete";
        delete_structure(DeleteStructureRequest) -> DeleteStructureResponse, "map_store.structure.delete";
        delete_element(DeleteElementRequest) -> DeleteElementResponse, "map_store.element.delete";
        delete_map(DeleteMapRequest) -> DeleteMapResponse, "map_store.map.delete";
        delete_anchor(DeleteAnchorRequest) -> DeleteAnchorResponse, "map_store.anchor.delete";
        delete_panorama(DeletePanoramaRequest) -> DeletePanoramaResponse, "map_store.panorama.delete";
        delete_inspection(DeleteInspectionRequest) -> DeleteInspectionResponse, "map_store.inspection.delete";
        delete_annotation(DeleteAnnotationRequest) -> DeleteAnnotationResponse, "map_store.annotation.delete";
    }
    list {
        list_structures(ListStructuresRequest) -> ListStructuresResponse { structures }, "map_store.structure.list";
        list_elements(ListElementsRequest) -> ListElementsResponse { elements }, "map_store.element.list";
        list_maps(ListMapsRequest) -> ListMapsResponse { maps }, "map_store.map.list";
        list_panoramas(ListPanoramasRequest) -> ListPanoramasResponse { panoramas }, "map_store.panorama.list";
    }
    filtered {
        list_inspections(ListInspectionsRequest) -> ListInspectionsResponse { inspections } = vi::list_inspections,
            "map_store.inspection.list";
        list_annotations(ListAnnotationsRequest) -> ListAnnotationsResponse { annotations } = vi::list_annotations,
            "map_store.annotation.list";
        list_alignments(ListAlignmentsRequest) -> ListAlignmentsResponse { alignments } = vi::list_alignments,
            "map_store.alignment.list";
    }
    create {
        create_site(CreateSiteRequest) -> Site = vs::create_site => create_site, "map_store.site.create", site_id;
        create_structure(CreateStructureRequest) -> Structure = vs::create_structure => create_structure,
            "map_store.structure.create", parent;
        create_element(CreateElementRequest) -> Element = vs::create_element => create_element,
            "map_store.element.create", parent;
        create_map(CreateMapRequest) -> Map = vm::create_map => create_map, "map_store.map.create", parent;
        create_anchor_record(CreateAnchorRecordRequest) -> Anchor = vm::create_anchor => create_anchor,
            "map_store.anchor.create", parent;
        create_panorama(CreatePanoramaRequest) -> Panorama = vm::create_panorama => create_panorama,
            "map_store.panorama.create", parent;
        create_inspection(CreateInspectionRequest) -> Inspection = vi::create_inspection => create_inspection,
            "map_store.inspection.create", parent;
        create_annotation(CreateAnnotationRequest) -> Annotation = vi::create_annotation => create_annotation,
            "map_store.annotation.create", parent;
        create_alignment(CreateAlignmentRequest) -> Alignment = vi::create_alignment => create_alignment,
            "map_store.alignment.create", parent;
    }
    update {
        update_site(UpdateSiteRequest) -> Site = vs::update_site, "map_store.site.update";
        update_structure(UpdateStructureRequest) -> Structure = vs::update_structure, "map_store.structure.update";
        update_map(UpdateMapRequest) -> Map = vm::update_map, "map_store.map.update";
        update_anchor(UpdateAnchorRequest) -> Anchor = vm::update_anchor, "map_store.anchor.update";
        update_inspection(UpdateInspectionRequest) -> Inspection = vi::update_inspection,
            "map_store.inspection.update";
        update_annotation(UpdateAnnotationRequest) -> Annotation = vi::update_annotation,
            "map_store.annotation.update";
    }
    other {
        list_sites(pb::ListSitesRequest) -> pb::ListSitesResponse;
        get_anchor(pb::GetAnchorRequest) -> pb::Anchor;
        list_anchors(pb::ListAnchorsRequest) -> pb::ListAnchorsResponse;
        upload_map_asset(Streaming<pb::UploadMapAssetRequest>) -> pb::MapAsset;
        download_map_asset(pb::DownloadMapAssetRequest) -> Self::DownloadMapAssetStream;
        get_inspection_changes(pb::GetInspectionChangesRequest) -> pb::InspectionChanges;
        get_element_history(pb::GetElementHistoryRequest) -> pb::ElementHistory;
        download_inspection_export(pb::DownloadInspectionExportRequest) -> Self::DownloadInspectionExportStream;
    }
}

impl Svc {
    /// Every site for a caller with access to all, else the caller's sites.
    #[instrument(name = "map_store.site.list", skip_all)]
    async fn list_sites(&self, r: Request<pb::ListSitesRequest>) -> Result<pb::ListSitesResponse, Error> {
        let p = self.caller(&r)?;
        let only = p.require_all_sites().is_err().then(|| p.sites.clone());
        let out = self.store.list_sites(only.as_deref(), &validate::page_of(r.get_ref())?).await?;
        let sites = out.items.into_iter().map(IntoPb::into_pb).collect();
        Ok(pb::ListSitesResponse { sites, next_page_token: out.next_page_token })
    }

    #[instrument(name = "map_store.anchor.get", skip_all, fields(name = %r.get_ref().name))]
    async fn get_anchor(&self, r: Request<pb::GetAnchorRequest>) -> Result<pb::Anchor, Error> {
        let v = vm::get_anchor(&self.caller(&r)?, r.get_ref())?;
        Ok(self.store.get_anchor(&v.name, v.full).await?.into_pb())
    }

    #[instrument(name = "map_store.anchor.list", skip_all, fields(parent = %r.get_ref().parent))]
    async fn list_anchors(&self, r: Request<pb::ListAnchorsRequest>) -> Result<pb::ListAnchorsResponse, Error> {
        let v = vm::list_anchors(&self.caller(&r)?, r.get_ref())?;
        let out = self.store.list_anchors(&v.parent, v.filter.near, v.filter.full, &v.page).await?;
        let anchors = out.items.into_iter().map(IntoPb::into_pb).collect();
        Ok(pb::ListAnchorsResponse { anchors, next_page_token: out.next_page_token })
    }
}
