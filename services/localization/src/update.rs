//! Loop closure (thesis §4.3): new reference poses for anchors, then every
//! stored alignment that used them is recomputed from its stored relative
//! poses (`sim_localize::recompute`) without re-matching.
//!
//! The map store has no UpdateAlignment, so a recomputed alignment is stored
//! as a new alignment with a derived id `{base}-lc{n}` (`n` = revision, the
//! original alignment keeps its id and stays readable); only the newest
//! revision of each base id is recomputed again on the next loop closure.
//!
//! A batch is all or nothing as far as the map store's API allows: every
//! anchor is read (NOT_FOUND before anything is written), every alignment is
//! recomputed in memory, and only then are the anchors written, each with the
//! version just read (a concurrent change is ABORTED), then the alignments.
//! If a write fails, the anchors already moved are put back to their old
//! poses before the error is returned. Duplicate anchors are refused by
//! validation. (One database transaction would need a batch RPC in the map
//! store, which it does not have.)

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
    // 1. Read everything, write nothing: every anchor must exist.
    let mut before = Vec::with_capacity(r.updates.len());
    let mut poses: HashMap<String, Transform<MapRef, CamRef>> = HashMap::new();
    for (anchor, pose) in &r.updates {
        before.push(store.get_anchor(p, &anchor.to_string(), false).await?);
        poses.insert(anchor.to_string(), typed(pose));
    }
    let creates = recomputed(store, p, r, &mut poses).await?;
    // 2. Write: anchors (version-checked), then the recomputed alignments.
    let mut out = pb::UpdateReferencePosesResponse::default();
    let written = async {
        for ((anchor, pose), old) in r.updates.iter().zip(&before) {
            let a = pb::Anchor {
                name: anchor.to_string(),
                reference_pose: Some(named_to_pb(pose)),
                version: old.version,
                ..Default::default()
            };
            out.anchors.push(store.update_anchor(p, a, &["reference_pose"]).await?);
        }
        for req in creates {
            out.recomputed_alignments.push(store.create_alignment(p, req).await?);
        }
        Ok::<_, Error>(())
    }
    .await;
    if let Err(e) = written {
        roll_back(store, p, &before, &out.anchors).await;
        return Err(e);
    }
    Ok(out)
}

/// Puts the anchors already moved (`moved`, in batch order) back to their
/// poses in `before`; failures are logged (the original error is what the
/// caller gets).
async fn roll_back(store: &MapStore, p: &Principal, before: &[pb::Anchor], moved: &[pb::Anchor]) {
    for (old, now) in before.iter().zip(moved) {
        let a = pb::Anchor {
            name: old.name.clone(),
            reference_pose: old.reference_pose.clone(),
            version: now.version,
            ..Default::default()
        };
        if let Err(e) = store.update_anchor(p, a, &["reference_pose"]).await {
            tracing::error!(anchor = %old.name, error = %e, "loop closure roll-back failed");
        }
    }
}

/// The CreateAlignment requests of every alignment that used an updated
/// anchor (its newest revision), recomputed with the new poses; `poses`
/// gains the stored poses of the other anchors those alignments used.
async fn recomputed(
    store: &MapStore,
    p: &Principal,
    r: &UpdateReferencePoses,
    poses: &mut HashMap<String, Transform<MapRef, CamRef>>,
) -> Result<Vec<pb::CreateAlignmentRequest>, Error> {
    let site = r.map.site_name();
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
    let mut out = Vec::with_capacity(latest.len());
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
        let Some(rc) = stored_alignment(&a)?.and_then(|(local, obs)| recompute(&local, &obs, poses)) else {
            tracing::warn!(alignment = %a.name, "alignment has no local pose or no known anchor; not recomputed");
            continue;
        };
        let old = convert::rigid("alignment.transform", a.transform.as_ref())?;
        let id = next_id(&base, rev);
        tracing::debug!(alignment = %a.name, anchor = %rc.anchor, new_id = %id, "alignment recomputed");
        out.push(pb::CreateAlignmentRequest {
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
        });
    }
    Ok(out)
}
