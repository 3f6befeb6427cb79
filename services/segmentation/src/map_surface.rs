//! `Measure` with `surface = map`: the site map and its mesh asset read from
//! the map store as the caller, then checked, parsed and kept with its BVH by
//! `sim_measure::surface` (which asset is the mesh, the PLY format and the
//! cache key are documented there).
//!
//! Every call reads the map (`GetMap`) as the caller, so the store still
//! authorizes each request; only the download, SHA-256 check, parse and BVH
//! build are cached.

use std::sync::Arc;

use sim_client::MapStoreClient;
use sim_geometry::bvh::Bvh;
use sim_kit::Principal;
use sim_kit::names::MapName;
use sim_measure::MeasureError;
use sim_measure::surface::{self, MapSurfaces, SurfaceKey};
use sim_proto::v1 as pb;
use tracing::Instrument as _;

use crate::{Error, proto_conv};

/// A loaded map surface.
#[derive(Debug)]
pub(crate) struct Loaded {
    pub(crate) map: MapName,
    /// The map's coordinate frame (the mesh's frame).
    pub(crate) frame: String,
    pub(crate) bvh: Arc<Bvh>,
}

/// The surface of `map` as `caller` may read it; assets larger than
/// `max_bytes` are refused.
pub(crate) async fn load(
    store: &MapStoreClient,
    surfaces: &MapSurfaces,
    caller: &Principal,
    map: MapName,
    max_bytes: u64,
) -> Result<Loaded, Error> {
    let m = {
        let req = store.request(caller, pb::GetMapRequest { name: map.to_string() });
        let mut grpc = store.grpc();
        async move { grpc.get_map(req).await.map(|r| r.into_inner()).map_err(Error::map_store) }
            .instrument(tracing::info_span!("segmentation.measure.get_map", name = %map))
            .await?
    };
    let assets: Vec<_> = m.assets.iter().map(proto_conv::asset_info).collect();
    let asset = surface::mesh_asset(&m.name, &assets)?.clone();
    let key = SurfaceKey::new(&m.name, m.version, &asset);
    if let Some(bvh) = surfaces.get(&key) {
        tracing::debug!(asset = %asset.name, cached = true, triangles = bvh.mesh().len(), "map surface");
        return Ok(Loaded { map, frame: m.frame, bvh });
    }
    if asset.size_bytes > max_bytes {
        return Err(MeasureError::MeshTooLarge { asset: asset.name, max_bytes }.into());
    }
    let bytes = download(store, caller, &asset.name, max_bytes).await?;
    let span = tracing::info_span!("segmentation.measure.load_mesh", asset = %asset.name, bytes = bytes.len());
    let job = asset.clone();
    let bvh = tokio::task::spawn_blocking(move || span.in_scope(|| surface::load_mesh(&job, &bytes)))
        .await
        .map_err(|e| Error::Internal(format!("mesh loading task failed: {e}")))??;
    let bvh = Arc::new(bvh);
    tracing::info!(asset = %asset.name, triangles = bvh.mesh().len(), "map mesh loaded");
    surfaces.insert(key, bvh.clone());
    Ok(Loaded { map, frame: m.frame, bvh })
}

/// `DownloadMapAsset(name)` as `caller`, all chunks joined; more than
/// `max_bytes` is `MeshTooLarge`.
async fn download(store: &MapStoreClient, caller: &Principal, name: &str, max_bytes: u64) -> Result<Vec<u8>, Error> {
    let req = store.request(caller, pb::DownloadMapAssetRequest { name: name.into() });
    let mut grpc = store.grpc();
    async move {
        let mut stream = grpc.download_map_asset(req).await.map_err(Error::map_store)?.into_inner();
        let mut out = Vec::new();
        while let Some(msg) = stream.message().await.map_err(Error::map_store)? {
            if out.len() as u64 + msg.chunk.len() as u64 > max_bytes {
                return Err(MeasureError::MeshTooLarge { asset: name.to_string(), max_bytes }.into());
            }
            out.extend_from_slice(&msg.chunk);
        }
        Ok(out)
    }
    .instrument(tracing::info_span!("segmentation.measure.download", name))
    .await
}
