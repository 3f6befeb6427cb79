//! Loop closure (thesis §4.3): new reference poses for anchors, then every
//! stored alignment that used them is recomputed from its stored relative
//! poses (`T_{c_q}^{c_r}` per anchor and `T_{c_q}^{m_q}`) without re-matching.
//!
//! The map store has no UpdateAlignment, so a recomputed alignment is stored
//! as a new alignment with a derived id `{base}-lc{n}` (`n` = revision, the
//! original alignment keeps its id and stays readable); only the newest
//! revision of each base id is recomputed again on the next loop closure.

use std::collections::{BTreeMap, HashMap};

use nalgebra::Isometry3;
use sim_kit::convert::{self, rigid_to_pb};
use sim_proto::v1 as pb;

use crate::Error;
use crate::engine::recompute;
use crate::store::{Auth, MapStore};

/// `(base id, revision)` of an alignment id (`x-lc3` -> `("x", 3)`).
pub fn revision(id: &str) -> (&str, u32) {
    if let Some((base, n)) = id.rsplit_once("-lc") {
        if let Ok(n) = n.parse::<u32>() {
            return (base, n);
        }
    }
    (id, 0)
}

/// The id of the next revision of `base`, within the 63-character id limit.
pub fn next_id(base: &str, rev: u32) -> String {
    let suffix = format!("-lc{}", rev + 1);
    let keep = base.len().min(63 - suffix.len());
    format!("{}{suffix}", base[..keep].trim_end_matches('-'))
}

pub async fn update_reference_poses(
    store: &MapStore,
    auth: &Auth,
    site: &str,
    r: &pb::UpdateReferencePosesRequest,
) -> Result<pb::UpdateReferencePosesResponse, Error> {
    let mut out = pb::UpdateReferencePosesResponse::default();
    let mut poses: HashMap<String, Isometry3<f64>> = HashMap::new();
    for (i, u) in r.updates.iter().enumerate() {
        let pose = convert::rigid(&format!("updates[{i}].reference_pose"), u.reference_pose.as_ref())?;
        let a = pb::Anchor { name: u.anchor.clone(), reference_pose: u.reference_pose.clone(), ..Default::default() };
        let updated = store.update_anchor(auth, a, &["reference_pose"]).await?;
        poses.insert(u.anchor.clone(), pose.iso);
        out.anchors.push(updated);
    }
    // Newest revision of every alignment that used an updated anchor.
    let mut latest: BTreeMap<String, (u32, pb::Alignment)> = BTreeMap::new();
    for u in &r.updates {
        for a in store.alignments_of(auth, site, &u.anchor).await? {
            let id = a.name.rsplit('/').next().unwrap_or_default().to_string();
            let (base, rev) = revision(&id);
            if latest.get(base).is_none_or(|(r0, _)| rev > *r0) {
                latest.insert(base.to_string(), (rev, a));
            }
        }
    }
    for (base, (rev, a)) in latest {
        // Poses of the other anchors an alignment used, as stored now.
        for o in &a.observations {
            if !poses.contains_key(&o.anchor) {
                match store.get_anchor(auth, &o.anchor, false).await {
                    Ok(x) => {
                        let p = convert::rigid("anchor.reference_pose", x.reference_pose.as_ref())?;
                        poses.insert(o.anchor.clone(), p.iso);
                    }
                    Err(Error::Upstream(s)) if s.code() == tonic::Code::NotFound => {}
                    Err(e) => return Err(e),
                }
            }
        }
        let Some(rc) = recompute(&a, &poses)? else {
            tracing::warn!(alignment = %a.name, "alignment has no local pose or no known anchor; not recomputed");
            continue;
        };
        let old = convert::rigid("alignment.transform", a.transform.as_ref())?;
        let id = next_id(&base, rev);
        let req = pb::CreateAlignmentRequest {
            parent: format!("sites/{site}"),
            alignment: Some(pb::Alignment {
                map: a.map.clone(),
                device_id: a.device_id.clone(),
                transform: Some(rigid_to_pb(&old.from_frame, &old.to_frame, &rc.map_from_local)),
                query_local_pose: a.query_local_pose.clone(),
                observations: a.observations.clone(),
                inlier_count: a.inlier_count,
                reprojection_rms_px: a.reprojection_rms_px,
                ..Default::default()
            }),
            request_id: format!("loop-closure-{id}"),
            alignment_id: id,
        };
        out.recomputed_alignments.push(store.create_alignment(auth, req).await?);
    }
    Ok(out)
}
