//! Loop closure (thesis §4.3): new reference poses for anchors, then every
//! stored alignment that used them is recomputed from its stored relative
//! poses (`sim_localize::recompute`) without re-matching.
//!
//! The map store has no UpdateAlignment, so a recomputed alignment is stored
//! as a new alignment with a derived id `{base}-lc{n}` (`n` = revision, the
//! original alignment keeps its id and stays readable); only the newest
//! revision of each base id is recomputed again on the next loop closure.

use std::collections::{BTreeMap, HashMap};

use sim_geometry::{CamRef, MapRef, Transform};
use sim_kit::Principal;
use sim_kit::convert::{self, named_to_pb, rigid_to_pb};
use sim_kit::names::{AlignmentName, InSite};
use sim_kit::service_error::ServiceError;
use sim_localize::recompute;
use sim_proto::v1 as pb;

use crate::Error;
use crate::conv::{stored_alignment, typed};
use crate::store::MapStore;
use crate::validate::UpdateReferencePoses;

/// `(base id, revision)` of an alignment id (`x-lc3` -> `("x", 3)`).
pub(crate) fn revision(id: &str) -> (&str, u32) {
    if let Some((base, n)) = id.rsplit_once("-lc")
        && let Ok(n) = n.parse::<u32>()
    {
        return (base, n);
    }
    (id, 0)
}

/// The id of the next revision of `base`, within the 63-character id limit.
fn next_id(base: &str, rev: u32) -> String {
    let suffix = format!("-lc{}", rev + 1);
    let keep = base.len().min(63 - suffix.len());
    format!("{}{suffix}", base[..keep].trim_end_matches('-'))
}

pub(crate) async fn update_reference_poses(
    store: &MapStore,
    p: &Principal,
    r: &UpdateReferencePoses,
) -> Result<pb::UpdateReferencePosesResponse, Error> {
    let site = r.map.site_name();
    let mut out = pb::UpdateReferencePosesResponse::default();
    let mut poses: HashMap<String, Transform<MapRef, CamRef>> = HashMap::new();
    for (anchor, pose) in &r.updates {
        let a = pb::Anchor { name: anchor.to_string(), reference_pose: Some(named_to_pb(pose)), ..Default::default() };
        out.anchors.push(store.update_anchor(p, a, &["reference_pose"]).await?);
        poses.insert(anchor.to_string(), typed(pose));
    }
    // Newest revision of every alignment that used an updated anchor.
    let mut latest: BTreeMap<String, (u32, pb::Alignment)> = BTreeMap::new();
    for (anchor, _) in &r.updates {
        for a in store.alignments_of(p, &site, anchor).await? {
            let name = AlignmentName::parse("alignment.name", &a.name)?;
            let (base, rev) = revision(name.alignment());
            if latest.get(base).is_none_or(|(r0, _)| rev > *r0) {
                latest.insert(base.to_string(), (rev, a));
            }
        }
    }
    for (base, (rev, a)) in latest {
        // Poses of the other anchors an alignment used, as stored now.
        for o in &a.observations {
            if !poses.contains_key(&o.anchor) {
                match store.get_anchor(p, &o.anchor, false).await {
                    Ok(x) => {
                        let pose = convert::rigid("anchor.reference_pose", x.reference_pose.as_ref())?;
                        poses.insert(o.anchor.clone(), typed(&pose));
                    }
                    Err(e) if e.code() == tonic::Code::NotFound => {}
                    Err(e) => return Err(e),
                }
            }
        }
        let Some(rc) = stored_alignment(&a)?.and_then(|(local, obs)| recompute(&local, &obs, &poses)) else {
            tracing::warn!(alignment = %a.name, "alignment has no local pose or no known anchor; not recomputed");
            continue;
        };
        let old = convert::rigid("alignment.transform", a.transform.as_ref())?;
        let id = next_id(&base, rev);
        tracing::debug!(alignment = %a.name, anchor = %rc.anchor, new_id = %id, "alignment recomputed");
        let req = pb::CreateAlignmentRequest {
            parent: site.to_string(),
            alignment: Some(pb::Alignment {
                map: a.map.clone(),
                device_id: a.device_id.clone(),
                transform: Some(rigid_to_pb(&old.from_frame, &old.to_frame, rc.alignment.isometry())),
                query_local_pose: a.query_local_pose.clone(),
                observations: a.observations.clone(),
                inlier_count: a.inlier_count,
                reprojection_rms_px: a.reprojection_rms_px,
                ..Default::default()
            }),
            request_id: format!("loop-closure-{id}"),
            alignment_id: id,
        };
        out.recomputed_alignments.push(store.create_alignment(p, req).await?);
    }
    Ok(out)
}
