//! The RPC handlers: validate (the typed request, [`crate::validate`]), call
//! the store, convert the row ([`crate::wire`]). Checks that need stored
//! data (the frame of the map a pose or geometry is placed in) are here.

use sim_proto::v1 as pb;
use sim_store::NamedTransform;
use sim_store::annotations::AnnotationGeometry;
use tonic::Request;
use tracing::instrument;

use crate::error::{Error, invalid};
use crate::validate::{self, List, authorized, inspections as vi, list, maps as vm, sites as vs};
use crate::{Svc, wire};

/// `INVALID_ARGUMENT` unless `pose` maps into the map frame `frame`.
fn into_frame(field: &str, pose: &NamedTransform, frame: &str) -> Result<(), Error> {
    if pose.to_frame != frame {
        return invalid(format!("{field}.to_frame: {:?} differs from the map frame {frame:?}", pose.to_frame));
    }
    Ok(())
}

/// `INVALID_ARGUMENT` unless a framed geometry is in the inspection's map frame.
fn geometry_in_frame(g: Option<&AnnotationGeometry>, frame: Option<&str>) -> Result<(), Error> {
    let (Some(AnnotationGeometry::Boundary { frame: given, .. } | AnnotationGeometry::Box { frame: given, .. }), Some(f)) =
        (g, frame)
    else {
        return Ok(());
    };
    if given != f {
        return invalid(format!("annotation geometry frame {given:?} differs from the map frame {f:?}"));
    }
    Ok(())
}

/// Get RPCs: the name, authorized; the row; its message.
macro_rules! get {
    ($($rpc:ident($req:ident) -> $resp:ident = $wire:ident, $span:literal;)+) => {$(
        #[instrument(name = $span, skip_all, fields(name = %r.get_ref().name))]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let name = authorized(&self.caller(&r)?, "name", &r.get_ref().name)?;
            Ok(wire::$wire(self.store.$rpc(&name).await?))
        }
    )+};
}

/// Delete RPCs: the name, authorized, and the expected version.
macro_rules! delete {
    ($($rpc:ident($req:ident) -> $resp:ident, $span:literal;)+) => {$(
        #[instrument(name = $span, skip_all, fields(name = %r.get_ref().name))]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let v = validate::delete(&self.caller(&r)?, &r.get_ref().name, r.get_ref().version)?;
            self.store.$rpc(&v.name, v.version).await?;
            Ok(pb::$resp {})
        }
    )+};
}

/// List RPCs whose only parameter is the parent.
macro_rules! list {
    ($($rpc:ident($req:ident) -> $resp:ident { $items:ident: $wire:ident }, $span:literal;)+) => {$(
        #[instrument(name = $span, skip_all, fields(parent = %r.get_ref().parent))]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let v = list(&self.caller(&r)?, &r.get_ref().parent, r.get_ref())?;
            let out = self.store.$rpc(&v.parent, &v.page).await?;
            Ok(pb::$resp { $items: out.items.into_iter().map(wire::$wire).collect(), next_page_token: out.next_page_token })
        }
    )+};
}

/// List RPCs with filters: [`List`] from `$validate`.
macro_rules! list_filtered {
    ($($rpc:ident($req:ident) -> $resp:ident { $items:ident: $wire:ident } = $validate:path, $span:literal;)+) => {$(
        #[instrument(name = $span, skip_all, fields(parent = %r.get_ref().parent))]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let v: List<_, _> = $validate(&self.caller(&r)?, r.get_ref())?;
            let out = self.store.$rpc(&v.parent, &v.filter, &v.page).await?;
            Ok(pb::$resp { $items: out.items.into_iter().map(wire::$wire).collect(), next_page_token: out.next_page_token })
        }
    )+};
}

/// Create RPCs without checks against stored data.
macro_rules! create {
    ($($rpc:ident($req:ident) -> $resp:ident = $validate:path, $wire:ident, $span:literal, $field:ident;)+) => {$(
        #[instrument(name = $span, skip_all, fields($field = %r.get_ref().$field))]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let v = $validate(&self.caller(&r)?, r.get_ref())?;
            Ok(wire::$wire(self.store.$rpc(&v.name, &v.new, v.request_id()).await?))
        }
    )+};
}

/// Update RPCs without checks against stored data.
macro_rules! update {
    ($($rpc:ident($req:ident) -> $resp:ident = $validate:path, $wire:ident, $span:literal;)+) => {$(
        #[instrument(name = $span, skip_all)]
        pub(crate) async fn $rpc(&self, r: Request<pb::$req>) -> Result<pb::$resp, Error> {
            let v = $validate(&self.caller(&r)?, r.get_ref())?;
            Ok(wire::$wire(self.store.$rpc(&v.name, &v.patch, v.version).await?))
        }
    )+};
}

impl Svc {
    get! {
        get_site(GetSiteRequest) -> Site = site, "map_store.site.get";
        get_structure(GetStructureRequest) -> Structure = structure, "map_store.structure.get";
        get_element(GetElementRequest) -> Element = element, "map_store.element.get";
        get_map(GetMapRequest) -> Map = map, "map_store.map.get";
        get_panorama(GetPanoramaRequest) -> Panorama = panorama, "map_store.panorama.get";
        get_inspection(GetInspectionRequest) -> Inspection = inspection, "map_store.inspection.get";
        get_annotation(GetAnnotationRequest) -> Annotation = annotation, "map_store.annotation.get";
        get_alignment(GetAlignmentRequest) -> Alignment = alignment, "map_store.alignment.get";
    }

    delete! {
        delete_site(DeleteSiteRequest) -> DeleteSiteResponse, "map_store.site.delete";
        delete_structure(DeleteStructureRequest) -> DeleteStructureResponse, "map_store.structure.delete";
        delete_element(DeleteElementRequest) -> DeleteElementResponse, "map_store.element.delete";
        delete_map(DeleteMapRequest) -> DeleteMapResponse, "map_store.map.delete";
        delete_anchor(DeleteAnchorRequest) -> DeleteAnchorResponse, "map_store.anchor.delete";
        delete_panorama(DeletePanoramaRequest) -> DeletePanoramaResponse, "map_store.panorama.delete";
        delete_inspection(DeleteInspectionRequest) -> DeleteInspectionResponse, "map_store.inspection.delete";
        delete_annotation(DeleteAnnotationRequest) -> DeleteAnnotationResponse, "map_store.annotation.delete";
    }

    list! {
        list_structures(ListStructuresRequest) -> ListStructuresResponse { structures: structure }, "map_store.structure.list";
        list_elements(ListElementsRequest) -> ListElementsResponse { elements: element }, "map_store.element.list";
        list_maps(ListMapsRequest) -> ListMapsResponse { maps: map }, "map_store.map.list";
        list_panoramas(ListPanoramasRequest) -> ListPanoramasResponse { panoramas: panorama }, "map_store.panorama.list";
    }

    list_filtered! {
        list_inspections(ListInspectionsRequest) -> ListInspectionsResponse { inspections: inspection } = vi::list_inspections, "map_store.inspection.list";
        list_annotations(ListAnnotationsRequest) -> ListAnnotationsResponse { annotations: annotation } = vi::list_annotations, "map_store.annotation.list";
        list_alignments(ListAlignmentsRequest) -> ListAlignmentsResponse { alignments: alignment } = vi::list_alignments, "map_store.alignment.list";
    }

    create! {
        create_site(CreateSiteRequest) -> Site = vs::create_site, site, "map_store.site.create", site_id;
        create_structure(CreateStructureRequest) -> Structure = vs::create_structure, structure, "map_store.structure.create", parent;
        create_element(CreateElementRequest) -> Element = vs::create_element, element, "map_store.element.create", parent;
        create_map(CreateMapRequest) -> Map = vm::create_map, map, "map_store.map.create", parent;
        create_inspection(CreateInspectionRequest) -> Inspection = vi::create_inspection, inspection, "map_store.inspection.create", parent;
    }

    update! {
        update_site(UpdateSiteRequest) -> Site = vs::update_site, site, "map_store.site.update";
        update_structure(UpdateStructureRequest) -> Structure = vs::update_structure, structure, "map_store.structure.update";
        update_inspection(UpdateInspectionRequest) -> Inspection = vi::update_inspection, inspection, "map_store.inspection.update";
    }

    /// Every site for a caller with access to all, else the caller's sites.
    #[instrument(name = "map_store.site.list", skip_all)]
    pub(crate) async fn list_sites(&self, r: Request<pb::ListSitesRequest>) -> Result<pb::ListSitesResponse, Error> {
        let p = self.caller(&r)?;
        let page = validate::page_of(r.get_ref())?;
        let only = p.require_all_sites().is_err().then(|| p.sites.clone());
        let out = self.store.list_sites(only.as_deref(), &page).await?;
        Ok(pb::ListSitesResponse {
            sites: out.items.into_iter().map(wire::site).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.map.update", skip_all)]
    pub(crate) async fn update_map(&self, r: Request<pb::UpdateMapRequest>) -> Result<pb::Map, Error> {
        let vm::UpdateMap { update: v, bounds_frame } = vm::update_map(&self.caller(&r)?, r.get_ref())?;
        if let Some(f) = bounds_frame {
            let frame = self.store.map_frame(&v.name).await?;
            if f != frame {
                return invalid(format!("map.bounds.frame: {f:?} differs from map.frame {frame:?}"));
            }
        }
        Ok(wire::map(self.store.update_map(&v.name, &v.patch, v.version).await?))
    }

    #[instrument(name = "map_store.anchor.create", skip_all, fields(parent = %r.get_ref().parent))]
    pub(crate) async fn create_anchor_record(&self, r: Request<pb::CreateAnchorRecordRequest>) -> Result<pb::Anchor, Error> {
        let v = vm::create_anchor(&self.caller(&r)?, r.get_ref())?;
        into_frame("anchor.reference_pose", &v.new.pose, &self.store.map_frame(&v.name.map_name()).await?)?;
        Ok(wire::anchor(self.store.create_anchor(&v.name, &v.new, v.request_id()).await?))
    }

    #[instrument(name = "map_store.anchor.get", skip_all, fields(name = %r.get_ref().name))]
    pub(crate) async fn get_anchor(&self, r: Request<pb::GetAnchorRequest>) -> Result<pb::Anchor, Error> {
        let v = vm::get_anchor(&self.caller(&r)?, r.get_ref())?;
        Ok(wire::anchor(self.store.get_anchor(&v.name, v.full).await?))
    }

    #[instrument(name = "map_store.anchor.list", skip_all, fields(parent = %r.get_ref().parent))]
    pub(crate) async fn list_anchors(&self, r: Request<pb::ListAnchorsRequest>) -> Result<pb::ListAnchorsResponse, Error> {
        let v = vm::list_anchors(&self.caller(&r)?, r.get_ref())?;
        let out = self.store.list_anchors(&v.parent, v.filter.near, v.filter.full, &v.page).await?;
        Ok(pb::ListAnchorsResponse {
            anchors: out.items.into_iter().map(wire::anchor).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.anchor.update", skip_all)]
    pub(crate) async fn update_anchor(&self, r: Request<pb::UpdateAnchorRequest>) -> Result<pb::Anchor, Error> {
        let v = vm::update_anchor(&self.caller(&r)?, r.get_ref())?;
        if let Some(pose) = &v.patch.pose {
            into_frame("anchor.reference_pose", pose, &self.store.map_frame(&v.name.map_name()).await?)?;
        }
        Ok(wire::anchor(self.store.update_anchor(&v.name, &v.patch, v.version).await?))
    }

    #[instrument(name = "map_store.panorama.create", skip_all, fields(parent = %r.get_ref().parent))]
    pub(crate) async fn create_panorama(&self, r: Request<pb::CreatePanoramaRequest>) -> Result<pb::Panorama, Error> {
        let v = vm::create_panorama(&self.caller(&r)?, r.get_ref())?;
        into_frame("panorama.pose", &v.new.pose, &self.store.map_frame(&v.name.map_name()).await?)?;
        Ok(wire::panorama(self.store.create_panorama(&v.name, &v.new, v.request_id()).await?))
    }

    #[instrument(name = "map_store.annotation.create", skip_all, fields(parent = %r.get_ref().parent))]
    pub(crate) async fn create_annotation(&self, r: Request<pb::CreateAnnotationRequest>) -> Result<pb::Annotation, Error> {
        let v = vi::create_annotation(&self.caller(&r)?, r.get_ref())?;
        let frame = self.store.inspection_frame(&v.name.inspection_name()).await?;
        geometry_in_frame(v.new.geometry.as_ref(), frame.as_deref())?;
        Ok(wire::annotation(self.store.create_annotation(&v.name, &v.new, v.request_id()).await?))
    }

    #[instrument(name = "map_store.annotation.update", skip_all)]
    pub(crate) async fn update_annotation(&self, r: Request<pb::UpdateAnnotationRequest>) -> Result<pb::Annotation, Error> {
        let v = vi::update_annotation(&self.caller(&r)?, r.get_ref())?;
        if let Some(g) = &v.patch.geometry {
            let frame = self.store.inspection_frame(&v.name.inspection_name()).await?;
            geometry_in_frame(g.as_ref(), frame.as_deref())?;
        }
        Ok(wire::annotation(self.store.update_annotation(&v.name, &v.patch, v.version).await?))
    }

    #[instrument(name = "map_store.alignment.create", skip_all, fields(parent = %r.get_ref().parent))]
    pub(crate) async fn create_alignment(&self, r: Request<pb::CreateAlignmentRequest>) -> Result<pb::Alignment, Error> {
        let v = vi::create_alignment(&self.caller(&r)?, r.get_ref())?;
        into_frame("alignment.transform", &v.new.transform, &self.store.map_frame(&v.new.map).await?)?;
        Ok(wire::alignment(self.store.create_alignment(&v.name, &v.new, v.request_id()).await?))
    }
}
