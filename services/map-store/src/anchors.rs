//! Anchors and panoramas (both placed in a map's frame).

use sim_proto::v1 as pb;
use sim_store::Pose;
use sim_store::anchors::{AnchorPatch, AnchorRow, NewAnchor, anchor_name};
use sim_store::panoramas::{NewPanorama, PanoramaRow, panorama_name};
use tonic::Request;
use tracing::instrument;

use crate::Svc;
use crate::conv;
use crate::error::{Error, invalid};
use crate::util::{enum_value, mask, new_id, page_of, parse, request_id, time, ts};

const ANCHOR_FIELDS: &[&str] =
    &["reference_pose", "camera", "feature_type", "keypoint_count", "features", "global_descriptor"];

fn anchor_pb(a: AnchorRow) -> pb::Anchor {
    pb::Anchor {
        name: anchor_name(&a.site_id, &a.map_id, &a.id),
        reference_pose: Some(conv::pose_pb(&a.pose)),
        camera: Some(conv::pinhole_pb(&a.camera)),
        feature_type: a.feature_type,
        keypoint_count: a.keypoint_count,
        features: a.features,
        global_descriptor: a.global_descriptor,
        create_time: Some(ts(a.create_time)),
        update_time: Some(ts(a.update_time)),
        version: a.version,
    }
}

fn panorama_pb(p: PanoramaRow) -> pb::Panorama {
    pb::Panorama {
        name: panorama_name(&p.site_id, &p.map_id, &p.id),
        pose: Some(conv::pose_pb(&p.pose)),
        camera: Some(pb::EquirectangularIntrinsics {
            width: u32::try_from(p.width).unwrap_or(0),
            height: u32::try_from(p.height).unwrap_or(0),
        }),
        image_asset: p.image_asset,
        inlier_count: p.inlier_count,
        capture_time: p.capture_time.map(ts),
        create_time: Some(ts(p.create_time)),
        version: p.version,
    }
}

fn full_view(v: i32) -> Result<bool, Error> {
    Ok(enum_value::<pb::AnchorView>("view", v)? == pb::AnchorView::Full as i32)
}

fn count(field: &str, v: i32) -> Result<i32, Error> {
    if v < 0 {
        return invalid(format!("{field}: must not be negative"));
    }
    Ok(v)
}

fn descriptor(v: &[f32]) -> Result<Vec<f32>, Error> {
    if v.iter().any(|x| !x.is_finite()) {
        return invalid("anchor.global_descriptor: values must be finite");
    }
    Ok(v.to_vec())
}

/// A pose into the map frame `frame`.
fn map_pose(field: &str, t: Option<&pb::RigidTransform>, frame: &str) -> Result<Pose, Error> {
    let pose = conv::pose(field, t)?;
    if pose.to_frame != frame {
        return invalid(format!("{field}.to_frame: {:?} differs from the map frame {frame:?}", pose.to_frame));
    }
    Ok(pose)
}

impl Svc {
    #[instrument(name = "map_store.anchor.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_anchor(&self, req: Request<pb::CreateAnchorRecordRequest>) -> Result<pb::Anchor, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        let Some(a) = &r.anchor else { return invalid("anchor: required") };
        let id = new_id("anchor_id", &r.anchor_id)?;
        let rid = request_id(&r.request_id)?;
        let camera = conv::pinhole("anchor.camera", a.camera.as_ref())?;
        let feature_type = enum_value::<pb::FeatureType>("anchor.feature_type", a.feature_type)?;
        let keypoint_count = count("anchor.keypoint_count", a.keypoint_count)?;
        let global_descriptor = descriptor(&a.global_descriptor)?;
        let frame = self.store.get_map(ids[0], ids[1]).await?.frame;
        let new = NewAnchor {
            pose: map_pose("anchor.reference_pose", a.reference_pose.as_ref(), &frame)?,
            camera,
            feature_type,
            keypoint_count,
            features: a.features.clone(),
            global_descriptor,
        };
        Ok(anchor_pb(self.store.create_anchor(ids[0], ids[1], &id, &new, rid).await?))
    }

    #[instrument(name = "map_store.anchor.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_anchor(&self, req: Request<pb::GetAnchorRequest>) -> Result<pb::Anchor, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("name", &r.name, &["sites", "maps", "anchors"])?;
        p.require_site(ids[0])?;
        let full = full_view(r.view)?;
        Ok(anchor_pb(self.store.get_anchor(ids[0], ids[1], ids[2], full).await?))
    }

    #[instrument(name = "map_store.anchor.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_anchors(
        &self,
        req: Request<pb::ListAnchorsRequest>,
    ) -> Result<pb::ListAnchorsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        let full = full_view(r.view)?;
        let near = match &r.near {
            None if r.radius_m != 0.0 => return invalid("near: required when radius_m is set"),
            None => None,
            Some(n) => {
                let c = conv::p3("near", Some(n))?;
                if !(r.radius_m.is_finite() && r.radius_m > 0.0) {
                    return invalid("radius_m: must be a positive finite number when near is set");
                }
                Some((c, r.radius_m))
            }
        };
        let out = self.store.list_anchors(ids[0], ids[1], near, full, &page_of(r)?).await?;
        Ok(pb::ListAnchorsResponse {
            anchors: out.items.into_iter().map(anchor_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.anchor.update", skip_all)]
    pub(crate) async fn update_anchor(&self, req: Request<pb::UpdateAnchorRequest>) -> Result<pb::Anchor, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(a) = &r.anchor else { return invalid("anchor: required") };
        let ids = parse("anchor.name", &a.name, &["sites", "maps", "anchors"])?;
        p.require_site(ids[0])?;
        let m = mask(r.update_mask.as_ref(), ANCHOR_FIELDS)?;
        let pose = if m.contains("reference_pose") {
            let frame = self.store.get_map(ids[0], ids[1]).await?.frame;
            Some(map_pose("anchor.reference_pose", a.reference_pose.as_ref(), &frame)?)
        } else {
            None
        };
        let patch = AnchorPatch {
            pose,
            camera: m.contains("camera").then(|| conv::pinhole("anchor.camera", a.camera.as_ref())).transpose()?,
            feature_type: m
                .contains("feature_type")
                .then(|| enum_value::<pb::FeatureType>("anchor.feature_type", a.feature_type))
                .transpose()?,
            keypoint_count: m
                .contains("keypoint_count")
                .then(|| count("anchor.keypoint_count", a.keypoint_count))
                .transpose()?,
            features: m.contains("features").then(|| a.features.clone()),
            global_descriptor: m.contains("global_descriptor").then(|| descriptor(&a.global_descriptor)).transpose()?,
        };
        Ok(anchor_pb(self.store.update_anchor(ids[0], ids[1], ids[2], &patch, a.version).await?))
    }

    #[instrument(name = "map_store.anchor.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_anchor(
        &self,
        req: Request<pb::DeleteAnchorRequest>,
    ) -> Result<pb::DeleteAnchorResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps", "anchors"])?;
        p.require_site(ids[0])?;
        self.store.delete_anchor(ids[0], ids[1], ids[2], req.get_ref().version).await?;
        Ok(pb::DeleteAnchorResponse {})
    }

    #[instrument(name = "map_store.panorama.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_panorama(&self, req: Request<pb::CreatePanoramaRequest>) -> Result<pb::Panorama, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        let Some(pano) = &r.panorama else { return invalid("panorama: required") };
        let id = new_id("panorama_id", &r.panorama_id)?;
        let rid = request_id(&r.request_id)?;
        if !pano.image_asset.is_empty() {
            let a = parse("panorama.image_asset", &pano.image_asset, &["sites", "maps", "assets"])?;
            if a[0] != ids[0] {
                return invalid("panorama.image_asset: must be in the panorama's site");
            }
        }
        let (cam_w, cam_h) = pano.camera.as_ref().map(|c| (c.width, c.height)).unwrap_or((0, 0));
        let dim =
            |v: u32, f: &str| i32::try_from(v).map_err(|_| Error::Invalid(format!("panorama.camera.{f}: too large")));
        let inlier_count = count("panorama.inlier_count", pano.inlier_count)?;
        let capture_time = time("panorama.capture_time", pano.capture_time.as_ref())?;
        let frame = self.store.get_map(ids[0], ids[1]).await?.frame;
        let new = NewPanorama {
            pose: map_pose("panorama.pose", pano.pose.as_ref(), &frame)?,
            width: dim(cam_w, "width")?,
            height: dim(cam_h, "height")?,
            image_asset: pano.image_asset.clone(),
            inlier_count,
            capture_time,
        };
        Ok(panorama_pb(self.store.create_panorama(ids[0], ids[1], &id, &new, rid).await?))
    }

    #[instrument(name = "map_store.panorama.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_panorama(&self, req: Request<pb::GetPanoramaRequest>) -> Result<pb::Panorama, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps", "panoramas"])?;
        p.require_site(ids[0])?;
        Ok(panorama_pb(self.store.get_panorama(ids[0], ids[1], ids[2]).await?))
    }

    #[instrument(name = "map_store.panorama.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_panoramas(
        &self,
        req: Request<pb::ListPanoramasRequest>,
    ) -> Result<pb::ListPanoramasResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        let out = self.store.list_panoramas(ids[0], ids[1], &page_of(r)?).await?;
        Ok(pb::ListPanoramasResponse {
            panoramas: out.items.into_iter().map(panorama_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.panorama.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_panorama(
        &self,
        req: Request<pb::DeletePanoramaRequest>,
    ) -> Result<pb::DeletePanoramaResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps", "panoramas"])?;
        p.require_site(ids[0])?;
        self.store.delete_panorama(ids[0], ids[1], ids[2], req.get_ref().version).await?;
        Ok(pb::DeletePanoramaResponse {})
    }
}
