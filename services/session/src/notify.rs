//! `NotifySiteChange`: stored resources of a site changed (a panorama was
//! localized, alignments were recomputed after a loop closure, thesis §4.3);
//! every live session of the site, on any replica, gets one sequenced event.
//!
//! The request carries names only. Each resource is read back from the map
//! store with the caller's rights, so a caller can make sessions re-announce
//! what is stored, never inject content.

use sim_kit::names::{InspectionName, MapName, PanoramaName};
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::join_response::Message;

use crate::bus::BusEvent;
use crate::hub::Hub;
use crate::session::Info;
use crate::validate::SiteChange;
use crate::{Error, validate};

/// Publishes the change to every live session of the site; returns how many
/// sessions it reached.
pub(crate) async fn site_change(
    hub: &Hub,
    principal: &Principal,
    req: &pb::NotifySiteChangeRequest,
) -> Result<i32, Error> {
    let SiteChange { site, panoramas: names, superseded } = validate::site_change(req)?;
    principal.require_site(site.site())?;
    let mut panoramas: Vec<(PanoramaName, pb::Panorama)> = Vec::with_capacity(names.len());
    for name in names {
        let p = hub.store.get_panorama(principal, &name).await?;
        panoramas.push((name, p));
    }
    for s in &superseded {
        // The new alignment must exist; participants fetch it when they move.
        hub.store.get_alignment(principal, &s.new).await?;
    }
    if panoramas.is_empty() && superseded.is_empty() {
        return Ok(0);
    }
    let inspections = hub.store.list_open_inspections(principal, &site).await?;
    let mut reached = 0;
    for insp in inspections {
        let Ok(name) = InspectionName::parse("inspection", &insp.name) else { continue };
        let map = (!insp.map.is_empty()).then(|| MapName::parse("inspection.map", &insp.map).ok()).flatten();
        let mut events: Vec<Message> = panoramas
            .iter()
            .filter(|(n, _)| map.as_ref() == Some(&n.map_name()))
            .map(|(_, p)| Message::PanoramaAdded(p.clone()))
            .collect();
        events.extend(superseded.iter().map(|s| Message::AlignmentSuperseded(s.to_pb())));
        let mut live = false;
        for msg in events {
            match hub.bus().publish_if_live(&Info::key(&name), BusEvent::new(&principal.subject, "", msg)).await? {
                Some(_) => live = true,
                None => break,
            }
        }
        reached += i32::from(live);
    }
    tracing::info!(site = %site, panoramas = panoramas.len(), superseded = superseded.len(), sessions = reached, "site change published");
    Ok(reached)
}
