//! Sites, structures and elements.

use sim_proto::v1 as pb;
use sim_store::sites::{LatLng, NewSite, SitePatch, SiteRow};
use sim_store::structures::{
    ElementRow, NewElement, NewStructure, StructurePatch, StructureRow, element_name, structure_name,
};
use tonic::Request;
use tracing::instrument;

use crate::Svc;
use crate::error::{Error, invalid};
use crate::util::{MAX_LONG_TEXT, MAX_SHORT_TEXT, mask, new_id, page_of, parse, request_id, text, ts};

fn site_pb(r: SiteRow) -> pb::Site {
    pb::Site {
        name: format!("sites/{}", r.id),
        display_name: r.display_name,
        description: r.description,
        location: r.location.map(|l| pb::LatLng { latitude: l.latitude, longitude: l.longitude }),
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
    }
}

fn latlng(l: Option<&pb::LatLng>) -> Result<Option<LatLng>, Error> {
    let Some(l) = l else { return Ok(None) };
    if !(l.latitude.is_finite() && (-90.0..=90.0).contains(&l.latitude)) {
        return invalid("site.location.latitude: must be within [-90, 90]");
    }
    if !(l.longitude.is_finite() && (-180.0..=180.0).contains(&l.longitude)) {
        return invalid("site.location.longitude: must be within [-180, 180]");
    }
    Ok(Some(LatLng { latitude: l.latitude, longitude: l.longitude }))
}

fn structure_pb(r: StructureRow) -> pb::Structure {
    pb::Structure {
        name: structure_name(&r.site_id, &r.id),
        display_name: r.display_name,
        structure_type: r.structure_type,
        description: r.description,
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
    }
}

fn element_pb(r: ElementRow) -> pb::Element {
    pb::Element {
        name: element_name(&r.site_id, &r.structure_id, &r.id),
        display_name: r.display_name,
        element_type: r.element_type,
        create_time: Some(ts(r.create_time)),
        version: r.version,
    }
}

const SITE_FIELDS: &[&str] = &["display_name", "description", "location"];
const STRUCTURE_FIELDS: &[&str] = &["display_name", "structure_type", "description"];

impl Svc {
    #[instrument(name = "map_store.site.create", skip_all, fields(site_id = %req.get_ref().site_id))]
    pub(crate) async fn create_site(&self, req: Request<pb::CreateSiteRequest>) -> Result<pb::Site, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = r.site.clone().unwrap_or_default();
        let id = new_id("site_id", &r.site_id)?;
        p.require_site(&id)?;
        let new = NewSite {
            display_name: text("site.display_name", &site.display_name, MAX_SHORT_TEXT)?,
            description: text("site.description", &site.description, MAX_LONG_TEXT)?,
            location: latlng(site.location.as_ref())?,
        };
        Ok(site_pb(self.store.create_site(&id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.site.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_site(&self, req: Request<pb::GetSiteRequest>) -> Result<pb::Site, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites"])?;
        p.require_site(ids[0])?;
        Ok(site_pb(self.store.get_site(ids[0]).await?))
    }

    #[instrument(name = "map_store.site.list", skip_all)]
    pub(crate) async fn list_sites(&self, req: Request<pb::ListSitesRequest>) -> Result<pb::ListSitesResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let pg = page_of(r)?;
        let only = p.require_all_sites().is_err().then(|| p.sites.clone());
        let out = self.store.list_sites(only.as_deref(), &pg).await?;
        Ok(pb::ListSitesResponse {
            sites: out.items.into_iter().map(site_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.site.update", skip_all)]
    pub(crate) async fn update_site(&self, req: Request<pb::UpdateSiteRequest>) -> Result<pb::Site, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(site) = &r.site else { return invalid("site: required") };
        let ids = parse("site.name", &site.name, &["sites"])?;
        p.require_site(ids[0])?;
        let m = mask(r.update_mask.as_ref(), SITE_FIELDS)?;
        let patch = SitePatch {
            display_name: m
                .contains("display_name")
                .then(|| text("site.display_name", &site.display_name, MAX_SHORT_TEXT))
                .transpose()?,
            description: m
                .contains("description")
                .then(|| text("site.description", &site.description, MAX_LONG_TEXT))
                .transpose()?,
            location: m.contains("location").then(|| latlng(site.location.as_ref())).transpose()?,
        };
        Ok(site_pb(self.store.update_site(ids[0], &patch, site.version).await?))
    }

    #[instrument(name = "map_store.site.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_site(
        &self,
        req: Request<pb::DeleteSiteRequest>,
    ) -> Result<pb::DeleteSiteResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites"])?;
        p.require_site(ids[0])?;
        self.store.delete_site(ids[0], req.get_ref().version).await?;
        Ok(pb::DeleteSiteResponse {})
    }

    #[instrument(name = "map_store.structure.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_structure(
        &self,
        req: Request<pb::CreateStructureRequest>,
    ) -> Result<pb::Structure, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites"])?;
        p.require_site(ids[0])?;
        let s = r.structure.clone().unwrap_or_default();
        let new = NewStructure {
            display_name: text("structure.display_name", &s.display_name, MAX_SHORT_TEXT)?,
            structure_type: text("structure.structure_type", &s.structure_type, MAX_SHORT_TEXT)?,
            description: text("structure.description", &s.description, MAX_LONG_TEXT)?,
        };
        let id = new_id("structure_id", &r.structure_id)?;
        Ok(structure_pb(self.store.create_structure(ids[0], &id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.structure.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_structure(&self, req: Request<pb::GetStructureRequest>) -> Result<pb::Structure, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "structures"])?;
        p.require_site(ids[0])?;
        Ok(structure_pb(self.store.get_structure(ids[0], ids[1]).await?))
    }

    #[instrument(name = "map_store.structure.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_structures(
        &self,
        req: Request<pb::ListStructuresRequest>,
    ) -> Result<pb::ListStructuresResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites"])?;
        p.require_site(ids[0])?;
        let out = self.store.list_structures(ids[0], &page_of(r)?).await?;
        Ok(pb::ListStructuresResponse {
            structures: out.items.into_iter().map(structure_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.structure.update", skip_all)]
    pub(crate) async fn update_structure(
        &self,
        req: Request<pb::UpdateStructureRequest>,
    ) -> Result<pb::Structure, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(s) = &r.structure else { return invalid("structure: required") };
        let ids = parse("structure.name", &s.name, &["sites", "structures"])?;
        p.require_site(ids[0])?;
        let m = mask(r.update_mask.as_ref(), STRUCTURE_FIELDS)?;
        let patch = StructurePatch {
            display_name: m
                .contains("display_name")
                .then(|| text("structure.display_name", &s.display_name, MAX_SHORT_TEXT))
                .transpose()?,
            structure_type: m
                .contains("structure_type")
                .then(|| text("structure.structure_type", &s.structure_type, MAX_SHORT_TEXT))
                .transpose()?,
            description: m
                .contains("description")
                .then(|| text("structure.description", &s.description, MAX_LONG_TEXT))
                .transpose()?,
        };
        Ok(structure_pb(self.store.update_structure(ids[0], ids[1], &patch, s.version).await?))
    }

    #[instrument(name = "map_store.structure.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_structure(
        &self,
        req: Request<pb::DeleteStructureRequest>,
    ) -> Result<pb::DeleteStructureResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "structures"])?;
        p.require_site(ids[0])?;
        self.store.delete_structure(ids[0], ids[1], req.get_ref().version).await?;
        Ok(pb::DeleteStructureResponse {})
    }

    #[instrument(name = "map_store.element.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_element(&self, req: Request<pb::CreateElementRequest>) -> Result<pb::Element, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "structures"])?;
        p.require_site(ids[0])?;
        let e = r.element.clone().unwrap_or_default();
        let new = NewElement {
            display_name: text("element.display_name", &e.display_name, MAX_SHORT_TEXT)?,
            element_type: text("element.element_type", &e.element_type, MAX_SHORT_TEXT)?,
        };
        let id = new_id("element_id", &r.element_id)?;
        Ok(element_pb(self.store.create_element(ids[0], ids[1], &id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.element.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_element(&self, req: Request<pb::GetElementRequest>) -> Result<pb::Element, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "structures", "elements"])?;
        p.require_site(ids[0])?;
        Ok(element_pb(self.store.get_element(ids[0], ids[1], ids[2]).await?))
    }

    #[instrument(name = "map_store.element.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_elements(
        &self,
        req: Request<pb::ListElementsRequest>,
    ) -> Result<pb::ListElementsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "structures"])?;
        p.require_site(ids[0])?;
        let out = self.store.list_elements(ids[0], ids[1], &page_of(r)?).await?;
        Ok(pb::ListElementsResponse {
            elements: out.items.into_iter().map(element_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.element.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_element(
        &self,
        req: Request<pb::DeleteElementRequest>,
    ) -> Result<pb::DeleteElementResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "structures", "elements"])?;
        p.require_site(ids[0])?;
        self.store.delete_element(ids[0], ids[1], ids[2], req.get_ref().version).await?;
        Ok(pb::DeleteElementResponse {})
    }
}
