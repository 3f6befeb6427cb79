//! gRPC surface of the localization service: validation, the blocking vision
//! work on the blocking pool, and the map store calls (forwarding the caller's
//! signed principal).

use std::sync::Arc;

use nalgebra::Isometry3;
use sim_features::DescriptorEncoding;
use sim_kit::convert;
use sim_kit::principal::Verifier;
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_server::LocalizationService;
use tonic::{Request, Response, Status};

use crate::Error;
use crate::anchor::{BuiltAnchor, select_keyframes};
use crate::engine::Engine;
use crate::extract::resolve_feature_type;
use crate::respond::{QueryContext, respond};
use crate::retrieval::Indexes;
use crate::sessions::{Sessions, superseded_by};
use crate::solve::{CandidateAnchor, QueryView, Solution, SolveOptions, solve_with};
use crate::store::{Auth, MapStore};
use crate::{panorama, update, validate};

/// Largest `max_anchors` honoured.
const MAX_ANCHORS: usize = 10;

/// The localization service.
#[derive(Debug, Clone)]
pub struct Localization {
    verifier: Verifier,
    max_bytes: usize,
    pub(crate) engine: Arc<Engine>,
    pub(crate) store: Arc<MapStore>,
    pub(crate) indexes: Arc<Indexes>,
    sessions: Sessions,
}

/// Runs CPU-heavy vision work off the async runtime.
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, Error> + Send + 'static,
) -> Result<T, Error> {
    tokio::task::spawn_blocking(f).await.map_err(|e| Error::Internal(format!("worker: {e}")))?
}

/// The stored form of a built anchor.
fn anchor_record(
    b: &BuiltAnchor,
    ft: pb::FeatureType,
    pose: Option<pb::RigidTransform>,
    camera: Option<pb::PinholeIntrinsics>,
) -> pb::Anchor {
    let enc = if b.features.kind.is_binary() { DescriptorEncoding::Binary } else { DescriptorEncoding::I8 };
    pb::Anchor {
        reference_pose: pose,
        camera,
        feature_type: ft as i32,
        keypoint_count: b.features.keypoints.len() as i32,
        features: b.features.to_bytes(enc),
        global_descriptor: b.global.data.clone(),
        ..Default::default()
    }
}

impl Localization {
    pub fn new(verifier: Verifier, max_bytes: usize, engine: Arc<Engine>, store: Arc<MapStore>) -> Self {
        Self { verifier, max_bytes, engine, store, indexes: Arc::default(), sessions: Sessions::default() }
    }

    /// Tells live sessions of stored panoramas and recomputed alignments.
    pub fn with_sessions(mut self, sessions: Sessions) -> Self {
        self.sessions = sessions;
        self
    }

    /// Retrieval among `anchors` (the map's VLAD vocabulary, trained on first
    /// use) and the joint solve, on the blocking pool; logs the stage times.
    async fn retrieve_and_solve(
        &self,
        map: &str,
        ft: pb::FeatureType,
        views: Vec<QueryView>,
        anchors: Vec<Arc<CandidateAnchor>>,
        opts: SolveOptions,
        (t_views, t_list): (f64, f64),
    ) -> Result<Solution, Error> {
        let (indexes, map_s) = (self.indexes.clone(), map.to_string());
        let (sol, t_index, t_solve) = blocking(move || {
            let t = std::time::Instant::now();
            let r = indexes.retriever(&map_s, ft as i32, &anchors)?;
            let t_index = t.elapsed().as_secs_f64() * 1e3;
            let sol = solve_with(&views, &anchors, &r, &opts)?;
            Ok((sol, t_index, t.elapsed().as_secs_f64() * 1e3 - t_index))
        })
        .await?;
        tracing::debug!(
            map,
            views_ms = t_views,
            list_ms = t_list,
            index_ms = t_index,
            solve_ms = t_solve,
            inliers = sol.inliers,
            anchors = sol.anchors_matched,
            "localization stages"
        );
        Ok(sol)
    }

    async fn store_anchor(
        &self,
        auth: &Auth,
        parent: &str,
        id: &str,
        rid: &str,
        rec: pb::Anchor,
    ) -> Result<pb::Anchor, Error> {
        let req = pb::CreateAnchorRecordRequest {
            parent: parent.into(),
            anchor: Some(rec),
            anchor_id: id.into(),
            request_id: rid.into(),
        };
        self.store.create_anchor(auth, req).await
    }
}

#[tonic::async_trait]
impl LocalizationService for Localization {
    #[tracing::instrument(name = "localization.anchor.create", skip_all)]
    async fn create_anchor(&self, req: Request<pb::CreateAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::create_anchor(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let r = req.into_inner();
        let ft = resolve_feature_type(r.feature_type);
        let engine = self.engine.clone();
        let source = r.source.clone();
        let (built, pose, camera) = blocking(move || match source {
            Some(pb::create_anchor_request::Source::Rgbd(v)) => {
                Ok((engine.rgbd_anchor(ft, &v)?, v.reference_pose, v.camera))
            }
            Some(pb::create_anchor_request::Source::PosedImages(p)) => {
                let (pose, camera) = (p.images[0].pose.clone(), p.images[0].camera.clone());
                Ok((engine.posed_anchor(ft, &p.images)?, pose, camera))
            }
            None => Err(Error::invalid("source: give rgbd or posed_images")),
        })
        .await?;
        let rec = anchor_record(&built, ft, pose, camera);
        Ok(Response::new(self.store_anchor(&auth, &r.parent, &r.anchor_id, &r.request_id, rec).await?))
    }

    #[tracing::instrument(name = "localization.anchor.batch_create", skip_all)]
    async fn batch_create_anchors(
        &self,
        req: Request<pb::BatchCreateAnchorsRequest>,
    ) -> Result<Response<pb::BatchCreateAnchorsResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::batch_create_anchors(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let r = req.into_inner();
        let ft = resolve_feature_type(r.feature_type);
        let poses: Vec<Isometry3<f64>> = r
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                convert::rigid(&format!("frames[{i}].reference_pose"), f.reference_pose.as_ref()).map(|x| x.iso)
            })
            .collect::<Result<_, _>>()
            .map_err(Error::from)?;
        let kept = select_keyframes(&poses, r.min_translation_m, r.min_rotation_deg);
        let mut out = pb::BatchCreateAnchorsResponse::default();
        let mut skipped = Vec::new();
        for i in kept {
            let (engine, frame) = (self.engine.clone(), r.frames[i].clone());
            let built = match blocking(move || engine.rgbd_anchor(ft, &frame)).await {
                Ok(b) => b,
                // A frame without enough depth is not an anchor; the others still are.
                Err(Error::Precondition(m)) => {
                    skipped.push(format!("frames[{i}]: {m}"));
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let f = &r.frames[i];
            let rec = anchor_record(&built, ft, f.reference_pose.clone(), f.camera.clone());
            let rid = if r.request_id.is_empty() { String::new() } else { format!("{}-{i}", r.request_id) };
            out.anchors.push(self.store_anchor(&auth, &r.parent, "", &rid, rec).await?);
            out.kept_frames.push(i as i32);
        }
        if out.anchors.is_empty() {
            return Err(Error::Precondition(format!("no frame became an anchor: {}", skipped.join("; "))).into());
        }
        Ok(Response::new(out))
    }

    #[tracing::instrument(name = "localization.ssl.localize", skip_all)]
    async fn localize(&self, req: Request<pb::LocalizeRequest>) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let r = req.into_inner();
        let ft = resolve_feature_type(r.feature_type);
        let local = convert::rigid("local_pose", r.local_pose.as_ref()).map_err(Error::from)?;
        let (engine, img, k) = (self.engine.clone(), r.image.clone(), r.camera.clone());
        let t0 = std::time::Instant::now();
        let view =
            blocking(move || engine.pinhole_view(ft, "query", img.as_ref(), k.as_ref(), Isometry3::identity())).await?;
        let t1 = t0.elapsed().as_secs_f64() * 1e3;
        let anchors = self.store.candidates(&auth, &r.map, ft, r.position_hint.as_ref()).await?;
        let t2 = t0.elapsed().as_secs_f64() * 1e3 - t1;
        let opts = SolveOptions { max_anchors: max_anchors(r.max_anchors), ..Default::default() };
        let sol = self.retrieve_and_solve(&r.map, ft, vec![view], anchors, opts, (t1, t2)).await?;
        let ctx = QueryContext {
            map: r.map.clone(),
            site,
            device_id: r.device_id.clone(),
            query_in_rig: Isometry3::identity(),
            query_frame: local.from_frame.clone(),
            local: Some(local),
        };
        Ok(Response::new(respond(&self.store, &auth, &sol, &ctx).await?))
    }

    #[tracing::instrument(name = "localization.msl.localize_rig", skip_all)]
    async fn localize_rig(
        &self,
        req: Request<pb::LocalizeRigRequest>,
    ) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize_rig(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let r = req.into_inner();
        let ft = resolve_feature_type(r.feature_type);
        let locals: Vec<convert::Rigid> = r
            .images
            .iter()
            .enumerate()
            .map(|(i, im)| convert::rigid(&format!("images[{i}].local_pose"), im.local_pose.as_ref()))
            .collect::<Result<_, _>>()
            .map_err(Error::from)?;
        if let Some(bad) = locals.iter().position(|l| l.to_frame != locals[0].to_frame) {
            return Err(Error::invalid(format!(
                "images[{bad}].local_pose.to_frame: every camera must pose into the same device map {:?}",
                locals[0].to_frame
            ))
            .into());
        }
        let (engine, images, rigs) =
            (self.engine.clone(), r.images.clone(), locals.iter().map(|l| l.iso).collect::<Vec<_>>());
        let views = blocking(move || {
            images
                .iter()
                .zip(rigs)
                .enumerate()
                .map(|(i, (im, rig))| {
                    engine.pinhole_view(ft, &format!("images[{i}]"), im.image.as_ref(), im.camera.as_ref(), rig)
                })
                .collect::<Result<Vec<_>, _>>()
        })
        .await?;
        let anchors = self.store.candidates(&auth, &r.map, ft, r.position_hint.as_ref()).await?;
        let sol = self
            .retrieve_and_solve(&r.map, ft, views, anchors, SolveOptions::multi_view(), (f64::NAN, f64::NAN))
            .await?;
        let ctx = QueryContext {
            map: r.map.clone(),
            site,
            device_id: r.device_id.clone(),
            query_in_rig: locals[0].iso,
            query_frame: locals[0].from_frame.clone(),
            local: Some(locals[0].clone()),
        };
        Ok(Response::new(respond(&self.store, &auth, &sol, &ctx).await?))
    }

    #[tracing::instrument(name = "localization.msl.localize_panorama", skip_all)]
    async fn localize_panorama(
        &self,
        req: Request<pb::LocalizePanoramaRequest>,
    ) -> Result<Response<pb::LocalizePanoramaResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize_panorama(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let r = req.into_inner();
        let ft = resolve_feature_type(r.feature_type);
        let local =
            r.local_pose.as_ref().map(|l| convert::rigid("local_pose", Some(l))).transpose().map_err(Error::from)?;
        let (engine, img, faces, size) =
            (self.engine.clone(), r.image.clone().unwrap_or_default(), r.cubemap_faces, r.face_size);
        let (views, pano) = blocking(move || panorama::views(&engine, ft, &img, faces, size)).await?;
        let anchors = self.store.candidates(&auth, &r.map, ft, None).await?;
        let sol = self
            .retrieve_and_solve(&r.map, ft, views, anchors, SolveOptions::multi_view(), (f64::NAN, f64::NAN))
            .await?;
        let ctx = QueryContext {
            map: r.map.clone(),
            site,
            device_id: r.device_id.clone(),
            query_in_rig: Isometry3::identity(),
            query_frame: "c_pano".into(),
            local,
        };
        let result = respond(&self.store, &auth, &sol, &ctx).await?;
        let mut out = pb::LocalizePanoramaResponse { result: Some(result.clone()), panorama: None };
        if let Some(pose) = result.query_pose.filter(|_| sol.localized()) {
            let req = pb::CreatePanoramaRequest {
                parent: r.map.clone(),
                panorama: Some(pb::Panorama {
                    pose: Some(pose),
                    camera: Some(pb::EquirectangularIntrinsics { width: pano.width, height: pano.height }),
                    inlier_count: sol.inliers as i32,
                    ..Default::default()
                }),
                panorama_id: r.panorama_id.clone(),
                request_id: r.request_id.clone(),
            };
            let stored = self.store.create_panorama(&auth, req).await?;
            self.sessions.notify(&auth, &ctx.site, vec![stored.name.clone()], vec![]).await;
            out.panorama = Some(stored);
        }
        Ok(Response::new(out))
    }

    #[tracing::instrument(name = "localization.anchor.update_reference_poses", skip_all)]
    async fn update_reference_poses(
        &self,
        req: Request<pb::UpdateReferencePosesRequest>,
    ) -> Result<Response<pb::UpdateReferencePosesResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::update_reference_poses(req.get_ref())?;
        p.require_site(&site)?;
        let auth = Auth::from_metadata(req.metadata());
        let out = update::update_reference_poses(&self.store, &auth, &site, &req.into_inner()).await?;
        self.sessions.notify(&auth, &site, vec![], superseded_by(&out.recomputed_alignments)).await;
        Ok(Response::new(out))
    }
}

fn max_anchors(v: i32) -> usize {
    if v <= 0 { 3 } else { (v as usize).min(MAX_ANCHORS) }
}
