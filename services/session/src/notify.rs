//! `NotifySiteChange`: stored resources of a site changed (a panorama was
//! localized, alignments were recomputed after a loop closure, thesis §4.3);
//! every live session of the site, on any replica, gets one sequenced event.
//!
//! The request carries names only. Each resource is read back from the map
//! store with the caller's rights, so a caller can make sessions re-announce
//! what is stored, never inject content.

use sim_kit::names;
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::join_response::Message;

use crate::bus::BusEvent;
use crate::hub::Hub;
use crate::{Error, validate};

/// Most names in one request.
pub const MAX_NAMES: usize = 256;

/// Publishes the change to every live session of the site; returns how many
/// sessions it reached.
pub async fn site_change(hub: &Hub, principal: &Principal, req: pb::NotifySiteChangeRequest) -> Result<i32, Error> {
    let site = names::parse("site", &req.site, &["sites"], false)?[0].to_string();
    principal.require_site(&site).map_err(|s| Error::PermissionDenied(s.message().to_string()))?;
    if req.panoramas.len() + req.superseded_alignments.len() > MAX_NAMES {
        return Err(Error::invalid(format!("at most {MAX_NAMES} panoramas and superseded alignments per request")));
    }
    let mut panoramas = Vec::with_capacity(req.panoramas.len());
    for name in &req.panoramas {
        let ids = names::parse("panoramas", name, &["sites", "maps", "panoramas"], false)?;
        if ids[0] != site {
            return Err(Error::invalid(format!("panoramas: {name:?} is not of site {site:?}")));
        }
        panoramas.push(hub.store.get_panorama(principal, name).await?);
    }
    for s in &req.superseded_alignments {
        validate::alignment_name("superseded_alignments.old_alignment", &s.old_alignment, &site)?;
        validate::alignment_name("superseded_alignments.new_alignment", &s.new_alignment, &site)?;
        // The new alignment must exist; participants fetch it when they move.
        hub.store.get_alignment(principal, &s.new_alignment).await?;
    }
    if panoramas.is_empty() && req.superseded_alignments.is_empty() {
        return Ok(0);
    }
    let inspections = hub.store.list_open_inspections(principal, &req.site).await?;
    let mut reached = 0;
    for insp in inspections {
        let Ok(ids) = names::parse("inspection", &insp.name, &["sites", "inspections"], false) else { continue };
        let key = format!("{site}.{}", ids[1]);
        let mut events: Vec<Message> = panoramas
            .iter()
            .filter(|p| !insp.map.is_empty() && p.name.starts_with(&format!("{}/", insp.map)))
            .cloned()
            .map(Message::PanoramaAdded)
            .collect();
        events.extend(req.superseded_alignments.iter().cloned().map(Message::AlignmentSuperseded));
        let mut live = false;
        for msg in events {
            match hub.bus().publish_if_live(&key, BusEvent::new(&principal.subject, "", msg)).await? {
                Some(_) => live = true,
                None => break,
            }
        }
        reached += i32::from(live);
    }
    tracing::info!(site = %site, panoramas = panoramas.len(), superseded = req.superseded_alignments.len(), sessions = reached, "site change published");
    Ok(reached)
}
