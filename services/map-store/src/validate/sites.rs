//! Sites, structures and elements.

use sim_kit::Principal;
use sim_kit::names::{ElementName, SiteName, StructureName};
use sim_proto::v1 as pb;
use sim_store::sites::{LatLng, NewSite, SitePatch};
use sim_store::structures::{NewElement, NewStructure, StructurePatch};

use super::{Create, MAX_LONG_TEXT, MAX_SHORT_TEXT, Mask, Update, authorized, new_id, request_id, site_access, text};
use crate::error::{Error, invalid};

/// The validated requests.
pub(crate) type CreateSite = Create<SiteName, NewSite>;
pub(crate) type UpdateSite = Update<SiteName, SitePatch>;
pub(crate) type CreateStructure = Create<StructureName, NewStructure>;
pub(crate) type UpdateStructure = Update<StructureName, StructurePatch>;
pub(crate) type CreateElement = Create<ElementName, NewElement>;

const SITE_FIELDS: &[&str] = &["display_name", "description", "location"];
const STRUCTURE_FIELDS: &[&str] = &["display_name", "structure_type", "description"];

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

pub(crate) fn create_site(p: &Principal, r: &pb::CreateSiteRequest) -> Result<CreateSite, Error> {
    let name = site_access(p, SiteName::new(new_id("site_id", &r.site_id)?)?)?;
    let s = r.site.clone().unwrap_or_default();
    let new = NewSite {
        display_name: text("site.display_name", &s.display_name, MAX_SHORT_TEXT)?,
        description: text("site.description", &s.description, MAX_LONG_TEXT)?,
        location: latlng(s.location.as_ref())?,
    };
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}

pub(crate) fn update_site(p: &Principal, r: &pb::UpdateSiteRequest) -> Result<UpdateSite, Error> {
    let Some(s) = &r.site else { return invalid("site: required") };
    let name = authorized(p, "site.name", &s.name)?;
    let m = Mask::new(r.update_mask.as_ref(), SITE_FIELDS)?;
    let patch = SitePatch {
        display_name: m.get("display_name", || text("site.display_name", &s.display_name, MAX_SHORT_TEXT))?,
        description: m.get("description", || text("site.description", &s.description, MAX_LONG_TEXT))?,
        location: m.get("location", || latlng(s.location.as_ref()))?,
    };
    Ok(Update { name, patch, version: s.version })
}

pub(crate) fn create_structure(p: &Principal, r: &pb::CreateStructureRequest) -> Result<CreateStructure, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let s = r.structure.clone().unwrap_or_default();
    let new = NewStructure {
        display_name: text("structure.display_name", &s.display_name, MAX_SHORT_TEXT)?,
        structure_type: text("structure.structure_type", &s.structure_type, MAX_SHORT_TEXT)?,
        description: text("structure.description", &s.description, MAX_LONG_TEXT)?,
    };
    let name = parent.structure(new_id("structure_id", &r.structure_id)?)?;
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}

pub(crate) fn update_structure(p: &Principal, r: &pb::UpdateStructureRequest) -> Result<UpdateStructure, Error> {
    let Some(s) = &r.structure else { return invalid("structure: required") };
    let name = authorized(p, "structure.name", &s.name)?;
    let m = Mask::new(r.update_mask.as_ref(), STRUCTURE_FIELDS)?;
    let patch = StructurePatch {
        display_name: m.get("display_name", || text("structure.display_name", &s.display_name, MAX_SHORT_TEXT))?,
        structure_type: m
            .get("structure_type", || text("structure.structure_type", &s.structure_type, MAX_SHORT_TEXT))?,
        description: m.get("description", || text("structure.description", &s.description, MAX_LONG_TEXT))?,
    };
    Ok(Update { name, patch, version: s.version })
}

pub(crate) fn create_element(p: &Principal, r: &pb::CreateElementRequest) -> Result<CreateElement, Error> {
    let parent: StructureName = authorized(p, "parent", &r.parent)?;
    let e = r.element.clone().unwrap_or_default();
    let new = NewElement {
        display_name: text("element.display_name", &e.display_name, MAX_SHORT_TEXT)?,
        element_type: text("element.element_type", &e.element_type, MAX_SHORT_TEXT)?,
    };
    let name = parent.element(new_id("element_id", &r.element_id)?)?;
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}
