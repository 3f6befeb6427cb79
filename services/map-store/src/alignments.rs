//! Alignments of devices to reference maps.

use sim_proto::v1 as pb;
use sim_store::alignments::{AlignmentFilter, AlignmentRow, NewAlignment, ObservationRow, alignment_name};
use sim_store::anchors::anchor_name;
use sim_store::maps::map_name;
use tonic::Request;
use tracing::instrument;

use crate::Svc;
use crate::conv;
use crate::error::{Error, invalid};
use crate::util::{MAX_SHORT_TEXT, new_id, non_negative, page_of, parse, request_id, text, ts};

/// Most observations one alignment may carry.
const MAX_OBSERVATIONS: usize = 1024;

fn alignment_pb(a: AlignmentRow) -> pb::Alignment {
    pb::Alignment {
        name: alignment_name(&a.site_id, &a.id),
        map: map_name(&a.site_id, &a.map_id),
        device_id: a.device_id,
        transform: Some(conv::pose_pb(&a.transform)),
        query_local_pose: a.query_local_pose.as_ref().map(conv::pose_pb),
        observations: a
            .observations
            .iter()
            .map(|o| pb::AnchorObservation {
                anchor: anchor_name(&a.site_id, &o.anchor_map_id, &o.anchor_id),
                query_in_anchor: Some(conv::pose_pb(&o.query_in_anchor)),
                inlier_count: o.inlier_count,
            })
            .collect(),
        inlier_count: a.inlier_count,
        reprojection_rms_px: a.reprojection_rms_px,
        create_time: Some(ts(a.create_time)),
        update_time: Some(ts(a.update_time)),
        version: a.version,
    }
}

fn anchor_ref(field: &'static str, site: &str, name: &str) -> Result<(String, String), Error> {
    let ids = parse(field, name, &["sites", "maps", "anchors"])?;
    if ids[0] != site {
        return invalid(format!("{field}: must be in site {site:?}"));
    }
    Ok((ids[1].to_string(), ids[2].to_string()))
}

impl Svc {
    #[instrument(name = "map_store.alignment.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_alignment(
        &self,
        req: Request<pb::CreateAlignmentRequest>,
    ) -> Result<pb::Alignment, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let Some(a) = &r.alignment else { return invalid("alignment: required") };
        let id = new_id("alignment_id", &r.alignment_id)?;
        let rid = request_id(&r.request_id)?;
        if a.map.is_empty() {
            return invalid("alignment.map: required");
        }
        let m = parse("alignment.map", &a.map, &["sites", "maps"])?;
        if m[0] != site {
            return invalid(format!("alignment.map: must be in site {site:?}"));
        }
        if a.observations.len() > MAX_OBSERVATIONS {
            return invalid(format!("alignment.observations: at most {MAX_OBSERVATIONS}"));
        }
        if a.inlier_count < 0 {
            return invalid("alignment.inlier_count: must not be negative");
        }
        let transform = conv::pose("alignment.transform", a.transform.as_ref())?;
        let query_local_pose =
            a.query_local_pose.as_ref().map(|q| conv::pose("alignment.query_local_pose", Some(q))).transpose()?;
        let mut observations = Vec::with_capacity(a.observations.len());
        for (i, o) in a.observations.iter().enumerate() {
            let (anchor_map_id, anchor_id) = anchor_ref("alignment.observations.anchor", site, &o.anchor)?;
            if o.inlier_count < 0 {
                return invalid(format!("alignment.observations[{i}].inlier_count: must not be negative"));
            }
            observations.push(ObservationRow {
                anchor_map_id,
                anchor_id,
                query_in_anchor: conv::pose(
                    &format!("alignment.observations[{i}].query_in_anchor"),
                    o.query_in_anchor.as_ref(),
                )?,
                inlier_count: o.inlier_count,
            });
        }
        let new = NewAlignment {
            map_id: m[1].to_string(),
            device_id: text("alignment.device_id", &a.device_id, MAX_SHORT_TEXT)?,
            transform,
            query_local_pose,
            observations,
            inlier_count: a.inlier_count,
            reprojection_rms_px: non_negative("alignment.reprojection_rms_px", a.reprojection_rms_px)?,
        };
        let frame = self.store.get_map(site, &new.map_id).await?.frame;
        if new.transform.to_frame != frame {
            return invalid(format!(
                "alignment.transform.to_frame: {:?} differs from the map frame {frame:?}",
                new.transform.to_frame
            ));
        }
        Ok(alignment_pb(self.store.create_alignment(site, &id, &new, rid).await?))
    }

    #[instrument(name = "map_store.alignment.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_alignment(&self, req: Request<pb::GetAlignmentRequest>) -> Result<pb::Alignment, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "alignments"])?;
        p.require_site(ids[0])?;
        Ok(alignment_pb(self.store.get_alignment(ids[0], ids[1]).await?))
    }

    #[instrument(name = "map_store.alignment.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_alignments(
        &self,
        req: Request<pb::ListAlignmentsRequest>,
    ) -> Result<pb::ListAlignmentsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let filter = AlignmentFilter {
            anchor: if r.anchor.is_empty() { None } else { Some(anchor_ref("anchor", site, &r.anchor)?) },
            device_id: (!r.device_id.is_empty()).then(|| r.device_id.clone()),
        };
        let out = self.store.list_alignments(site, &filter, &page_of(r)?).await?;
        Ok(pb::ListAlignmentsResponse {
            alignments: out.items.into_iter().map(alignment_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }
}
