//! gRPC surface of the segmentation service.

use std::sync::Arc;

use sim_kit::convert;
use sim_kit::principal::Verifier;
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_server::SegmentationService;
use tonic::{Request, Response, Status};

use sim_geometry::bvh::Bvh;

use crate::map_surface::MapSurfaces;
use crate::measure::crack::{CrackMeasurement, decode_mask, measure_crack};
use crate::measure::{AreaMeasurement, BvhCache, PosedCamera, measure_area};
use crate::segment::{self, Backends};
use crate::store::MapStore;
use crate::{Config, Error, proto_conv, validate};

/// BVHs kept for meshes that are sent again (a headset resends its spatial mesh).
const BVH_CACHE_ENTRIES: usize = 4;
/// Decoded images kept for the next rounds of interactive sessions.
const DECODED_IMAGE_ENTRIES: usize = 8;
/// Site-map meshes kept loaded (with their BVHs).
const MAP_SURFACE_ENTRIES: usize = 4;

/// The segmentation service.
#[derive(Debug, Clone)]
pub struct Segmentation {
    verifier: Verifier,
    max_bytes: usize,
    max_image_pixels: u64,
    bvh_cache: Arc<BvhCache>,
    map_surfaces: Arc<MapSurfaces>,
    store: MapStore,
    backends: Arc<Backends>,
    images: Arc<segment::DecodedImages>,
}

impl Segmentation {
    pub fn new(verifier: Verifier, config: &Config) -> Self {
        let max_bytes = config.server.max_message_bytes;
        Self {
            verifier,
            max_bytes,
            max_image_pixels: config.max_image_pixels,
            bvh_cache: Arc::new(BvhCache::new(BVH_CACHE_ENTRIES)),
            map_surfaces: Arc::new(MapSurfaces::new(MAP_SURFACE_ENTRIES, config.max_mesh_bytes)),
            store: MapStore::connect_lazy(&config.map_store_url, max_bytes),
            backends: Arc::new(Backends::new(&config.backend, config.model_manifest.clone())),
            images: Arc::new(segment::DecodedImages::new(DECODED_IMAGE_ENTRIES)),
        }
    }
}

/// What one measurement produced, plus the frame its 3D points are in.
struct Measured {
    area: AreaMeasurement,
    crack: Option<CrackMeasurement>,
    frame: String,
}

/// A site map's surface loaded before the CPU part runs.
struct Loaded {
    map: String,
    frame: String,
    bvh: Arc<Bvh>,
}

/// The CPU part of `Measure` (runs on the blocking pool).
fn compute(
    cache: &BvhCache,
    r: &pb::MeasureRequest,
    loaded: Option<Loaded>,
    max_bytes: usize,
    max_pixels: u64,
) -> Result<Measured, Error> {
    let intrinsics = convert::pinhole("camera", r.camera.as_ref())?;
    let pose = convert::rigid("camera_pose", r.camera_pose.as_ref())?;
    let kind = convert::enum_value::<pb::MeasureKind>("kind", r.kind, true)?;
    let mask = if kind == pb::MeasureKind::Crack {
        let img = convert::encoded_image("mask", r.mask.as_ref(), max_bytes)?;
        if img.encoding != pb::ImageEncoding::Png as i32 {
            return Err(InvalidRequest::Other("mask.encoding: crack masks must be PNG".into()).into());
        }
        Some(img)
    } else {
        None
    };
    let bvh = match (&r.surface, loaded) {
        (Some(pb::measure_request::Surface::Mesh(m)), _) => {
            let (bvh, cached) = cache.get_or_build(proto_conv::mesh(m, &pose.to_frame)?);
            tracing::debug!(cached, triangles = bvh.mesh().len(), "surface BVH");
            bvh
        }
        (Some(pb::measure_request::Surface::Map(_)), Some(l)) => {
            if pose.to_frame != l.frame {
                return Err(Error::MapFrame { map: l.map, map_frame: l.frame, pose_frame: pose.to_frame });
            }
            l.bvh
        }
        (Some(pb::measure_request::Surface::Map(_)), None) => {
            return Err(Error::Internal("map surface not loaded".into()));
        }
        (None, _) => return Err(InvalidRequest::Other("surface: give a mesh or a map".into()).into()),
    };
    let camera = proto_conv::camera(&intrinsics);
    let cam = PosedCamera::new(camera, pose.iso);
    let exterior = r.boundary.as_ref().map(proto_conv::ring2).unwrap_or_default();
    let holes: Vec<_> = r.holes.iter().map(proto_conv::ring2).collect();
    let area = measure_area(&bvh, &cam, &exterior, &holes)?;
    let crack = match mask {
        Some(img) => {
            let m = decode_mask(&img.data, camera.width, camera.height, max_pixels)?;
            Some(measure_crack(&bvh, &cam, &m)?)
        }
        None => None,
    };
    Ok(Measured { area, crack, frame: pose.to_frame })
}

#[tonic::async_trait]
impl SegmentationService for Segmentation {
    #[tracing::instrument(name = "segmentation.segment.run", skip_all)]
    async fn segment(&self, req: Request<pb::SegmentRequest>) -> Result<Response<pb::SegmentResponse>, Status> {
        self.verifier.principal(&req)?;
        validate::segment(req.get_ref(), self.max_bytes)?;
        let r = req.into_inner();
        let (backends, images, max_pixels) = (self.backends.clone(), self.images.clone(), self.max_image_pixels);
        let span = tracing::Span::current();
        let resp =
            tokio::task::spawn_blocking(move || span.in_scope(|| segment::compute(&backends, &images, &r, max_pixels)))
                .await
                .map_err(|e| Status::internal(format!("segmentation task failed: {e}")))??;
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
        if let Some(site) = validate::measure(req.get_ref())? {
            p.require_site(&site)?;
        }
        let metadata = req.metadata().clone();
        let r = Arc::new(req.into_inner());
        let loaded = match &r.surface {
            Some(pb::measure_request::Surface::Map(name)) => {
                let s = self.map_surfaces.load(&self.store, &metadata, name).await?;
                tracing::debug!(asset = %s.asset, cached = s.cached, triangles = s.bvh.mesh().len(), "map surface");
                Some(Loaded { map: name.clone(), frame: s.frame, bvh: s.bvh })
            }
            _ => None,
        };
        let (cache, job, max_bytes, max_pixels) =
            (self.bvh_cache.clone(), r.clone(), self.max_bytes, self.max_image_pixels);
        let span = tracing::Span::current();
        let measured =
            tokio::task::spawn_blocking(move || span.in_scope(|| compute(&cache, &job, loaded, max_bytes, max_pixels)))
                .await
                .map_err(|e| Status::internal(format!("measurement task failed: {e}")))??;
        tracing::info!(
            area_m2 = measured.area.area_m2,
            rays_total = measured.area.rays_total,
            rays_missed = measured.area.rays_missed,
            working_distance_m = measured.area.working_distance_m,
            surface_area = measured.area.surface_area_m2.is_some(),
            "measured"
        );
        let mut resp = proto_conv::response(&measured.area, measured.crack.as_ref(), &measured.frame);
        if !r.annotation_parent.is_empty() {
            let mut a = r.annotation.clone().unwrap_or_default();
            a.geometry =
                Some(pb::annotation::Geometry::Boundary(proto_conv::polygon3(&measured.area, &measured.frame)));
            a.area_m2 = measured.area.area_m2;
            if let Some(c) = &measured.crack {
                a.length_m = c.length_m;
                a.max_width_mm = c.max_width_mm;
            }
            let stored = self.store.create_annotation(&metadata, &r.annotation_parent, a, &r.request_id).await?;
            resp.annotation = Some(stored);
        }
        Ok(Response::new(resp))
    }
}
