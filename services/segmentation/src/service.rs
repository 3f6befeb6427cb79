//! gRPC surface of the segmentation service: verify the caller, validate,
//! run the library on the blocking pool, map the result.

use std::sync::Arc;

use sim_client::{MapStoreClient, Secret};
use sim_geometry::bvh::Bvh;
use sim_kit::principal::Verifier;
use sim_measure::{AreaMeasurement, BvhCache, CrackMeasurement, MapSurfaces, Plausibility, PosedCamera};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_server::SegmentationService;
use tonic::{Request, Response, Status};
use tracing::Instrument as _;

use crate::backends::Backends;
use crate::segment::{self, DecodedImages};
use crate::validate::{self, Measure, Surface};
use crate::{Config, Error, map_surface, proto_conv};

/// BVHs kept for meshes that are sent again (a headset resends its spatial mesh).
const BVH_CACHE_ENTRIES: usize = 4;
/// Decoded images kept for the next rounds of interactive sessions.
const DECODED_IMAGE_ENTRIES: usize = 8;
/// Site-map meshes kept loaded (with their BVHs).
const MAP_SURFACE_ENTRIES: usize = 4;

/// The segmentation service.
#[derive(Debug, Clone)]
pub(crate) struct Segmentation {
    verifier: Verifier,
    max_bytes: usize,
    max_image_pixels: u64,
    max_mesh_bytes: u64,
    bvh_cache: Arc<BvhCache>,
    map_surfaces: Arc<MapSurfaces>,
    /// The map store, acting for each verified caller (an invalid URL is
    /// reported on first use; the service still starts).
    store: Result<MapStoreClient, (String, String)>,
    backends: Arc<Backends>,
    images: Arc<DecodedImages>,
}

impl Segmentation {
    pub(crate) fn new(verifier: Verifier, config: &Config) -> Self {
        let max_bytes = config.server.max_message_bytes;
        let secret = Secret::new(verifier.secret().to_vec());
        let store = MapStoreClient::connect_lazy(&config.map_store_url, secret, max_bytes).map_err(|e| match e {
            sim_client::ClientError::Url { url, message } => (url, message),
        });
        Self {
            verifier,
            max_bytes,
            max_image_pixels: config.max_image_pixels,
            max_mesh_bytes: config.max_mesh_bytes,
            bvh_cache: Arc::new(BvhCache::new(BVH_CACHE_ENTRIES)),
            map_surfaces: Arc::new(MapSurfaces::new(MAP_SURFACE_ENTRIES)),
            store,
            backends: Arc::new(Backends::new(&config.backend, config.model_manifest.clone())),
            images: Arc::new(DecodedImages::new(DECODED_IMAGE_ENTRIES)),
        }
    }

    fn store(&self) -> Result<&MapStoreClient, Error> {
        self.store.as_ref().map_err(|(url, message)| Error::MapStoreUrl { url: url.clone(), message: message.clone() })
    }
}

/// What one measurement produced, plus the frame its 3D points are in.
struct Measured {
    area: AreaMeasurement,
    plausibility: Plausibility,
    crack: Option<CrackMeasurement>,
    frame: String,
}

/// The CPU part of `Measure` (runs on the blocking pool): the surface's BVH,
/// then area (Algorithm 1, Eq. 3.1-3.5) and, for cracks, length and width.
fn compute(cache: &BvhCache, m: Measure, map: Option<map_surface::Loaded>, max_pixels: u64) -> Result<Measured, Error> {
    let bvh: Arc<Bvh> = match (m.surface, map) {
        (Surface::Mesh(mesh), _) => {
            let (bvh, cached) = cache.get_or_build(mesh);
            tracing::debug!(cached, triangles = bvh.mesh().len(), "surface BVH");
            bvh
        }
        (Surface::Map(_), Some(l)) => {
            if m.pose.to_frame != l.frame {
                return Err(Error::MapFrame {
                    map: l.map.to_string(),
                    map_frame: l.frame,
                    pose_frame: m.pose.to_frame,
                });
            }
            l.bvh
        }
        (Surface::Map(_), None) => return Err(Error::Internal("map surface not loaded".into())),
    };
    let cam = PosedCamera::new(m.camera, m.pose.iso);
    let area = sim_measure::measure_area(&bvh, &cam, &m.exterior, &m.holes)?;
    let plausibility = sim_measure::plausible::check(&bvh, &cam, &m.exterior, &m.holes, &area);
    let crack = match m.crack_mask {
        Some(png) => {
            let mask = sim_measure::decode_mask(&png, m.camera.width, m.camera.height, max_pixels)?;
            Some(sim_measure::measure_crack(&bvh, &cam, &mask)?)
        }
        None => None,
    };
    Ok(Measured { area, plausibility, crack, frame: m.pose.to_frame })
}

fn task_failed(what: &str, e: tokio::task::JoinError) -> Error {
    Error::Internal(format!("{what} task failed: {e}"))
}

#[tonic::async_trait]
impl SegmentationService for Segmentation {
    #[tracing::instrument(name = "segmentation.segment.run", skip_all)]
    async fn segment(&self, req: Request<pb::SegmentRequest>) -> Result<Response<pb::SegmentResponse>, Status> {
        self.verifier.principal(&req)?;
        let r = validate::segment(req.into_inner(), self.max_bytes)?;
        let (backends, images, max_pixels) = (self.backends.clone(), self.images.clone(), self.max_image_pixels);
        let span = tracing::Span::current();
        let resp =
            tokio::task::spawn_blocking(move || span.in_scope(|| segment::compute(&backends, &images, r, max_pixels)))
                .await
                .map_err(|e| task_failed("segmentation", e))??;
        tracing::info!(
            backend = %resp.backend,
            regions = resp.regions.len(),
            rejected_seeds = resp.rejected_seeds.len(),
            quality = resp.quality,
            "segmented"
        );
        Ok(Response::new(resp))
    }

    #[tracing::instrument(name = "segmentation.measure.run", skip_all)]
    async fn measure(&self, req: Request<pb::MeasureRequest>) -> Result<Response<pb::MeasureResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let mut m = validate::measure(req.into_inner(), self.max_bytes)?;
        if let Some(site) = m.site() {
            p.require_site(site)?;
        }
        let map = match &m.surface {
            Surface::Map(name) => {
                let store = self.store()?;
                Some(map_surface::load(store, &self.map_surfaces, &p, name.clone(), self.max_mesh_bytes).await?)
            }
            Surface::Mesh(_) => None,
        };
        let target = m.annotation.take();
        let (cache, max_pixels) = (self.bvh_cache.clone(), self.max_image_pixels);
        let span = tracing::Span::current();
        let measured = tokio::task::spawn_blocking(move || span.in_scope(|| compute(&cache, m, map, max_pixels)))
            .await
            .map_err(|e| task_failed("measurement", e))??;
        let (area, crack) = (&measured.area, measured.crack.as_ref());
        tracing::info!(
            area_m2 = area.area_m2,
            rays_total = area.rays_total,
            rays_missed = area.rays_missed,
            working_distance_m = area.working_distance_m,
            surface_area = area.surface_area_m2.is_some(),
            "measured"
        );
        let mut resp = proto_conv::response(area, crack, &measured.frame);
        proto_conv::flags(&mut resp, &measured.plausibility);
        if !measured.plausibility.plausible() {
            tracing::info!(detail = %measured.plausibility.detail, "measurement flagged");
        }
        let target = match target {
            Some(t) if !measured.plausibility.plausible() && !t.store_flagged => {
                resp.annotation_withheld = true;
                None
            }
            t => t,
        };
        if let Some(t) = target {
            let store = self.store()?;
            let annotation = proto_conv::annotation(t.annotation, area, crack, &measured.frame);
            let req = store.request(
                &p,
                pb::CreateAnnotationRequest {
                    parent: t.parent.to_string(),
                    annotation: Some(annotation),
                    annotation_id: String::new(),
                    request_id: t.request_id,
                },
            );
            let mut grpc = store.grpc();
            let stored = grpc
                .create_annotation(req)
                .instrument(tracing::info_span!("segmentation.measure.store", parent = %t.parent))
                .await
                .map_err(Error::map_store)?;
            resp.annotation = Some(stored.into_inner());
        }
        Ok(Response::new(resp))
    }
}
