//! gRPC surface of the localization service: validate, run the vision work of
//! `sim_localize` on the blocking pool, map the result, and call the map store
//! for the verified caller.

use std::sync::Arc;
use std::time::Instant;

use sim_geometry::{NamedTransform, Transform};
use sim_kit::Principal;
use sim_kit::convert::rigid_to_pb;
use sim_kit::names::{InSite, MapName};
use sim_kit::principal::Verifier;
use sim_kit::service_error::ServiceError;
use sim_localize::{
    CandidateAnchor, Engine, FeatureType, Indexes, Matcher, QueryView, Rig, Solution, SolveOptions, select_keyframes,
    solve_matching,
};
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_server::LocalizationService;
use tonic::{Request, Response, Status};

use crate::conv::{self, typed};
use crate::sessions::{Sessions, superseded_by};
use crate::store::MapStore;
use crate::validate::{self, Source};
use crate::{Error, update};

/// The localization service.
#[derive(Debug, Clone)]
pub(crate) struct Localization {
    verifier: Verifier,
    max_bytes: usize,
    engine: Arc<Engine>,
    store: Arc<MapStore>,
    indexes: Arc<Indexes>,
    sessions: Sessions,
    /// Matcher of XFeat queries that name none.
    xfeat_matcher: Matcher,
    /// Build a map's index when anchors are created ([`Localization::warm`]).
    warm_maps: bool,
}

/// Runs CPU-heavy vision work off the async runtime.
async fn blocking<T: Send + 'static>(f: impl FnOnce() -> Result<T, Error> + Send + 'static) -> Result<T, Error> {
    tokio::task::spawn_blocking(f).await.map_err(|e| Error::Internal(format!("worker: {e}")))?
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// What a response needs besides the solution.
struct Query<'a> {
    map: &'a MapName,
    device_id: &'a str,
    /// `T_{c_q}^{rig}` of the reported query camera.
    query_in_rig: Transform<Rig, sim_geometry::CamQuery>,
    /// `T_{c_q}^{m_q}` of the reported camera, when the device tracks itself.
    local: Option<&'a NamedTransform>,
    /// Frame name of the query camera when `local` is absent.
    query_frame: &'a str,
}

impl Localization {
    pub fn new(
        verifier: Verifier,
        max_bytes: usize,
        engine: Arc<Engine>,
        store: Arc<MapStore>,
        sessions: Sessions,
    ) -> Self {
        Self {
            verifier,
            max_bytes,
            engine,
            store,
            indexes: Arc::default(),
            sessions,
            xfeat_matcher: Matcher::Auto,
            warm_maps: true,
        }
    }

    pub fn with_xfeat_matcher(self, xfeat_matcher: Matcher) -> Self {
        Self { xfeat_matcher, ..self }
    }

    pub fn with_warm_maps(self, warm_maps: bool) -> Self {
        Self { warm_maps, ..self }
    }

    /// Builds in the background what the first query of `map` would build
    /// (issue 16, no cold start): the decoded anchors and the retrieval
    /// vocabulary with the anchors' VLADs. Called after anchors are created.
    fn warm(&self, p: &Principal, map: &MapName, ft: FeatureType) {
        if !self.warm_maps {
            return;
        }
        let (store, indexes, p, map) = (self.store.clone(), self.indexes.clone(), p.clone(), map.clone());
        tokio::spawn(async move {
            let t = Instant::now();
            let anchors = match store.candidates(&p, &map, ft).await {
                Ok(a) => a,
                Err(e) => {
                    tracing::debug!(map = %map, error = %e, "warm-up skipped");
                    return;
                }
            };
            let (n, map_s) = (anchors.len(), map.to_string());
            let r = tokio::task::spawn_blocking(move || indexes.retriever(&map_s, ft, &anchors).map(|_| ())).await;
            tracing::debug!(map = %map, anchors = n, ms = ms(t), ok = matches!(r, Ok(Ok(()))), "map warmed up");
        });
    }

    /// Retrieval among `anchors` (the map's VLAD vocabulary, trained on first
    /// use) and the joint solve, on the blocking pool; logs the stage times.
    async fn solve(
        &self,
        map: &MapName,
        ft: FeatureType,
        views: Vec<QueryView>,
        anchors: Vec<Arc<CandidateAnchor>>,
        opts: SolveOptions,
        (t_views, t_list): (f64, f64),
    ) -> Result<Solution, Error> {
        let (indexes, map_s, engine) = (self.indexes.clone(), map.to_string(), self.engine.clone());
        let (sol, t_index, t_solve) = blocking(move || {
            let t = Instant::now();
            let r = indexes.retriever(&map_s, ft, &anchors)?;
            let t_index = ms(t);
            let glue = match opts.matcher {
                Matcher::MutualNn => None,
                // Asked for by name: a missing model is the caller's answer.
                Matcher::LighterGlue => Some(engine.extractors.glue()?),
                Matcher::Auto => engine
                    .extractors
                    .glue()
                    .inspect_err(|e| tracing::warn!(error = %e, "LighterGlue unavailable; mutual NN only"))
                    .ok(),
            };
            let sol = solve_matching(&views, &anchors, &r, &opts, glue.as_deref())?;
            Ok((sol, t_index, ms(t) - t_index))
        })
        .await?;
        tracing::debug!(
            map = %map,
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

    /// SSL of one pinhole image (the camera is the rig), or MSL of a rig
    /// whose cameras are posed in the device map `m_q` (the rig frame); the
    /// reported query camera is the first.
    async fn localize_pinhole(&self, p: &Principal, r: validate::Localize) -> Result<pb::LocalizeResponse, Error> {
        let t0 = Instant::now();
        let (engine, ft, rig, images) = (self.engine.clone(), r.ft, r.rig, r.images);
        let matcher = match (r.matcher, ft) {
            (Some(m), _) => m,
            (None, FeatureType::XFeat) => self.xfeat_matcher,
            (None, _) => Matcher::MutualNn,
        };
        let opts = SolveOptions { matcher, ..r.opts };
        let (views, images) = blocking(move || {
            let views = images
                .iter()
                .enumerate()
                .map(|(i, q)| match rig {
                    true => engine.pinhole_view(ft, &format!("images[{i}]"), &q.image, &q.camera, typed(&q.local)),
                    false => engine.pinhole_view(ft, "query", &q.image, &q.camera, Transform::identity()),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok((views, images))
        })
        .await?;
        let (t_views, t) = (ms(t0), Instant::now());
        let mut anchors = self.store.candidates(p, &r.map, ft).await?;
        let mut unseen = None;
        if let Some(h) = &r.hint {
            let (kept, report) = sim_localize::visible_from(anchors, h);
            tracing::debug!(?report, kept = kept.len(), "position hint");
            if kept.is_empty() && report.anchors > 0 {
                unseen = Some(Solution::no_candidates(report.message(h)));
            }
            anchors = kept;
        }
        let sol = match unseen {
            Some(s) => s,
            None => self.solve(&r.map, ft, views, anchors, opts, (t_views, ms(t))).await?,
        };
        let first = &images[0];
        let query = Query {
            map: &r.map,
            device_id: &r.device_id,
            query_in_rig: if rig { typed(&first.local) } else { Transform::identity() },
            local: Some(&first.local),
            query_frame: &first.local.from_frame,
        };
        self.respond(p, &sol, query).await
    }

    /// The response of a solve; stores the alignment when a device asked
    /// (`device_id` set) and the query was localized with a local pose.
    async fn respond(&self, p: &Principal, sol: &Solution, q: Query<'_>) -> Result<pb::LocalizeResponse, Error> {
        let mut out = conv::response(sol);
        let Some(place) = sol.place(&q.query_in_rig, q.local.map(typed).as_ref()) else { return Ok(out) };
        let q_frame = q.local.map_or(q.query_frame, |l| l.from_frame.as_str());
        out.query_pose = Some(rigid_to_pb(q_frame, &place.map_frame, place.map_from_query.isometry()));
        let (Some(local), Some(alignment)) = (q.local, place.alignment) else { return Ok(out) };
        out.alignment = Some(rigid_to_pb(&local.to_frame, &place.map_frame, alignment.isometry()));
        if q.device_id.is_empty() {
            return Ok(out);
        }
        let req = pb::CreateAlignmentRequest {
            parent: q.map.site_name().to_string(),
            alignment: Some(pb::Alignment {
                map: q.map.to_string(),
                device_id: q.device_id.to_string(),
                transform: out.alignment.clone(),
                query_local_pose: Some(sim_kit::convert::named_to_pb(local)),
                observations: conv::observations_to_pb(sol, sol.observations(&place.map_from_query), q_frame),
                inlier_count: sol.inliers as i32,
                reprojection_rms_px: sol.rms_px,
                ..Default::default()
            }),
            alignment_id: String::new(),
            request_id: String::new(),
        };
        out.alignment_name = self.store.create_alignment(p, req).await?.name;
        Ok(out)
    }
}

#[tonic::async_trait]
impl LocalizationService for Localization {
    #[tracing::instrument(name = "localization.anchor.create", skip_all)]
    async fn create_anchor(&self, req: Request<pb::CreateAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = validate::create_anchor(req.into_inner(), self.max_bytes)?;
        p.require_site(r.parent.site())?;
        let (engine, ft, source) = (self.engine.clone(), r.ft, r.source);
        let built = blocking(move || match &source {
            Source::Rgbd(v) => Ok(engine.rgbd_anchor(ft, "rgbd", v)?),
            Source::Posed(images) => Ok(engine.posed_anchor(ft, "posed_images.images", images)?),
        })
        .await?;
        let rec = conv::anchor_record(&built, ft, &r.pose, &r.camera);
        let anchor = self.store.create_anchor(&p, &r.parent, rec, r.anchor_id, r.request_id).await?;
        self.warm(&p, &r.parent, ft);
        Ok(Response::new(anchor))
    }

    #[tracing::instrument(name = "localization.anchor.batch_create", skip_all)]
    async fn batch_create_anchors(
        &self,
        req: Request<pb::BatchCreateAnchorsRequest>,
    ) -> Result<Response<pb::BatchCreateAnchorsResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = validate::batch_create_anchors(req.into_inner(), self.max_bytes)?;
        p.require_site(r.parent.site())?;
        let poses: Vec<_> = r.frames.iter().map(|f| typed(&f.pose)).collect();
        let kept = select_keyframes(&poses, r.min_translation_m, r.min_rotation_deg);
        let frames = Arc::new(r.frames);
        let mut out = pb::BatchCreateAnchorsResponse::default();
        let mut skipped = Vec::new();
        for i in kept {
            let (engine, fr) = (self.engine.clone(), frames.clone());
            let built =
                match blocking(move || Ok(engine.rgbd_anchor(r.ft, &format!("frames[{i}]"), &fr[i].view)?)).await {
                    Ok(b) => b,
                    // A frame without enough depth is not an anchor; the others still are.
                    Err(e) if e.code() == tonic::Code::FailedPrecondition => {
                        skipped.push(format!("frames[{i}]: {}", e.message()));
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                };
            let rec = conv::anchor_record(&built, r.ft, &frames[i].pose, &frames[i].view.camera);
            let request_id = if r.request_id.is_empty() { String::new() } else { format!("{}-{i}", r.request_id) };
            out.anchors.push(self.store.create_anchor(&p, &r.parent, rec, String::new(), request_id).await?);
            out.kept_frames.push(i as i32);
        }
        if out.anchors.is_empty() {
            return Err(Error::NoAnchors(skipped.join("; ")).into());
        }
        self.warm(&p, &r.parent, r.ft);
        Ok(Response::new(out))
    }

    #[tracing::instrument(name = "localization.ssl.localize", skip_all)]
    async fn localize(&self, req: Request<pb::LocalizeRequest>) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = validate::localize(req.into_inner(), self.max_bytes)?;
        p.require_site(r.map.site())?;
        Ok(Response::new(self.localize_pinhole(&p, r).await?))
    }

    #[tracing::instrument(name = "localization.msl.localize_rig", skip_all)]
    async fn localize_rig(
        &self,
        req: Request<pb::LocalizeRigRequest>,
    ) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = validate::localize_rig(req.into_inner(), self.max_bytes)?;
        p.require_site(r.map.site())?;
        Ok(Response::new(self.localize_pinhole(&p, r).await?))
    }

    #[tracing::instrument(name = "localization.msl.localize_panorama", skip_all)]
    async fn localize_panorama(
        &self,
        req: Request<pb::LocalizePanoramaRequest>,
    ) -> Result<Response<pb::LocalizePanoramaResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = validate::localize_panorama(req.into_inner(), self.max_bytes)?;
        p.require_site(r.map.site())?;
        let (engine, ft, img, faces, size) = (self.engine.clone(), r.ft, r.image, r.faces, r.face_size);
        let (views, pano) = blocking(move || Ok(engine.panorama_views(ft, "image", &img, faces, size)?)).await?;
        let anchors = self.store.candidates(&p, &r.map, ft).await?;
        // Cubemap faces have an exact focal length: nothing to check.
        let opts = SolveOptions { check_intrinsics: false, ..SolveOptions::multi_view() };
        let sol = self.solve(&r.map, ft, views, anchors, opts, (f64::NAN, f64::NAN)).await?;
        let query = Query {
            map: &r.map,
            device_id: &r.device_id,
            query_in_rig: Transform::identity(),
            local: r.local.as_ref(),
            query_frame: "c_pano",
        };
        let result = self.respond(&p, &sol, query).await?;
        let mut out = pb::LocalizePanoramaResponse { result: Some(result.clone()), panorama: None };
        if let Some(pose) = result.query_pose.filter(|_| sol.localized()) {
            let req = pb::CreatePanoramaRequest {
                parent: r.map.to_string(),
                panorama: Some(pb::Panorama {
                    pose: Some(pose),
                    camera: Some(pb::EquirectangularIntrinsics { width: pano.width, height: pano.height }),
                    inlier_count: sol.inliers as i32,
                    ..Default::default()
                }),
                panorama_id: r.panorama_id,
                request_id: r.request_id,
            };
            let stored = self.store.create_panorama(&p, req).await?;
            self.sessions.notify(&p, &r.map.site_name(), vec![stored.name.clone()], vec![]).await;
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
        let r = validate::update_reference_poses(req.into_inner())?;
        p.require_site(r.map.site())?;
        let out = update::update_reference_poses(&self.store, &p, &r).await?;
        self.sessions.notify(&p, &r.map.site_name(), vec![], superseded_by(&out.recomputed_alignments)).await;
        Ok(Response::new(out))
    }
}
