//! Turning a [`Solution`] into a `LocalizeResponse` and, when a device asked,
//! an `Alignment` resource in the map store.

use nalgebra::Isometry3;
use sim_kit::convert::{Rigid, rigid_to_pb};
use sim_proto::v1 as pb;

use crate::Error;
use crate::engine::{alignment, query_in_anchor};
use crate::solve::Solution;
use crate::store::{Auth, MapStore};

/// What the response needs besides the solution.
#[derive(Debug, Clone)]
pub struct QueryContext {
    /// `sites/{site}/maps/{map}`.
    pub map: String,
    pub site: String,
    pub device_id: String,
    /// `T_{c_q}^{rig}`: the reported query camera in the rig (identity for SSL,
    /// `T_{c_q0}^{m_q}` for rigs, identity for panoramas).
    pub query_in_rig: Isometry3<f64>,
    /// `T_{c_q}^{m_q}` of the reported camera, when the device tracks itself.
    pub local: Option<Rigid>,
    /// Frame name of the query camera (used when `local` is absent).
    pub query_frame: String,
}

/// The response of a solve; stores the alignment when `ctx.device_id` is set
/// and the query was localized with a local pose (see the crate docs).
pub async fn respond(
    store: &MapStore,
    auth: &Auth,
    sol: &Solution,
    ctx: &QueryContext,
) -> Result<pb::LocalizeResponse, Error> {
    let mut out = pb::LocalizeResponse {
        verdict: (if sol.localized() {
            pb::LocalizationVerdict::Localized
        } else {
            pb::LocalizationVerdict::NotLocalized
        }) as i32,
        failure: sol.failure.map_or(pb::LocalizationFailure::Unspecified, |f| f) as i32,
        message: sol.message.clone(),
        anchors_used: sol.used.iter().map(|(a, _)| a.name.clone()).collect(),
        match_count: sol.matches as i32,
        inlier_count: sol.inliers as i32,
        reprojection_rms_px: sol.rms_px,
        ..Default::default()
    };
    let (Some(rig_from_map), Some((first, _))) = (sol.rig_from_map, sol.used.first()) else { return Ok(out) };
    if !sol.localized() {
        return Ok(out);
    }
    let map_frame = first.map_frame.clone();
    let map_from_query = rig_from_map.inverse() * ctx.query_in_rig;
    let q_frame = ctx.local.as_ref().map_or(ctx.query_frame.clone(), |l| l.from_frame.clone());
    out.query_pose = Some(rigid_to_pb(&q_frame, &map_frame, &map_from_query));
    let Some(local) = &ctx.local else { return Ok(out) };
    let t = alignment(&map_from_query, &local.iso);
    out.alignment = Some(rigid_to_pb(&local.to_frame, &map_frame, &t));
    if ctx.device_id.is_empty() {
        return Ok(out);
    }
    let observations = sol
        .used
        .iter()
        .map(|(a, n)| pb::AnchorObservation {
            anchor: a.name.clone(),
            query_in_anchor: Some(rigid_to_pb(
                &q_frame,
                &a.ref_frame,
                &query_in_anchor(&a.map_from_ref, &map_from_query),
            )),
            inlier_count: *n as i32,
        })
        .collect();
    let req = pb::CreateAlignmentRequest {
        parent: format!("sites/{}", ctx.site),
        alignment: Some(pb::Alignment {
            map: ctx.map.clone(),
            device_id: ctx.device_id.clone(),
            transform: out.alignment.clone(),
            query_local_pose: Some(rigid_to_pb(&local.from_frame, &local.to_frame, &local.iso)),
            observations,
            inlier_count: sol.inliers as i32,
            reprojection_rms_px: sol.rms_px,
            ..Default::default()
        }),
        alignment_id: String::new(),
        request_id: String::new(),
    };
    out.alignment_name = store.create_alignment(auth, req).await?.name;
    Ok(out)
}
