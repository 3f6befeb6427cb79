//! `Measure` with `surface = map`: the mesh asset of a site map from the map
//! store, parsed once and kept with its BVH.
//!
//! Which asset is the mesh: the map's assets whose media type is PLY
//! ([`PLY_MEDIA_TYPES`]); if there are several, the one with asset id `mesh`,
//! else the most recently uploaded. The asset format is described in
//! [`crate::measure::ply`] (canonical: binary little-endian, `float x y z`,
//! `list uchar int vertex_indices`, coordinates in metres in the map's frame).
//!
//! Every call reads the map (`GetMap`) as the caller, so the store still
//! authorizes each request; only the download, SHA-256 check, parse and BVH
//! build are cached, keyed by (map name, map version, asset name, asset
//! SHA-256) — a re-uploaded mesh is a different asset or digest and misses.
//! Two concurrent first requests for the same map may both load it; the
//! second insert replaces the first (same content).

use std::sync::{Arc, Mutex};

use sha2::{Digest, Sha256};
use sim_geometry::bvh::Bvh;
use sim_proto::v1 as pb;
use tonic::metadata::MetadataMap;

use crate::Error;
use crate::measure::ply::parse_ply;
use crate::store::MapStore;

/// Media types accepted as a PLY mesh asset.
pub const PLY_MEDIA_TYPES: &[&str] = &["application/vnd.ply", "application/ply", "model/ply"];

/// Asset id preferred when a map has several PLY assets.
pub const PREFERRED_ASSET_ID: &str = "mesh";

#[derive(Debug, Clone, PartialEq, Eq)]
struct Key {
    map: String,
    version: i64,
    asset: String,
    sha256: String,
}

/// A loaded map surface.
#[derive(Debug, Clone)]
pub struct MapSurface {
    /// BVH over the map's mesh.
    pub bvh: Arc<Bvh>,
    /// The map's coordinate frame (the mesh's frame).
    pub frame: String,
    /// The mesh asset's resource name.
    pub asset: String,
    /// True if this call did not download or build anything.
    pub cached: bool,
}

/// An LRU of loaded map meshes.
#[derive(Debug)]
pub struct MapSurfaces {
    capacity: usize,
    max_bytes: u64,
    entries: Mutex<Vec<(Key, Arc<Bvh>)>>,
}

/// The mesh asset of `map` (see the module docs for the rule).
pub fn mesh_asset(map: &pb::Map) -> Result<&pb::MapAsset, Error> {
    let ply: Vec<&pb::MapAsset> =
        map.assets.iter().filter(|a| PLY_MEDIA_TYPES.contains(&a.media_type.as_str())).collect();
    if let Some(a) = ply.iter().find(|a| a.name.rsplit('/').next() == Some(PREFERRED_ASSET_ID)) {
        return Ok(a);
    }
    let ts = |a: &pb::MapAsset| a.create_time.as_ref().map_or((0, 0), |t| (t.seconds, t.nanos));
    ply.into_iter().max_by(|a, b| ts(a).cmp(&ts(b)).then_with(|| a.name.cmp(&b.name))).ok_or_else(|| Error::MapNoMesh {
        map: map.name.clone(),
        assets: map.assets.iter().map(|a| format!("{} ({})", a.name, a.media_type)).collect(),
    })
}

impl MapSurfaces {
    /// At most `capacity` meshes; assets larger than `max_bytes` are refused.
    pub fn new(capacity: usize, max_bytes: u64) -> Self {
        Self { capacity: capacity.max(1), max_bytes, entries: Mutex::new(Vec::new()) }
    }

    fn lookup(&self, key: &Key) -> Option<Arc<Bvh>> {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let i = e.iter().position(|(k, _)| k == key)?;
        let entry = e.remove(i);
        let bvh = entry.1.clone();
        e.push(entry);
        Some(bvh)
    }

    fn insert(&self, key: Key, bvh: Arc<Bvh>) {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        e.retain(|(k, _)| k.map != key.map);
        if e.len() >= self.capacity {
            e.remove(0);
        }
        e.push((key, bvh));
    }

    /// Number of cached meshes.
    pub fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }

    /// True if nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The surface of map `name`, read as the caller of `incoming`.
    pub async fn load(&self, store: &MapStore, incoming: &MetadataMap, name: &str) -> Result<MapSurface, Error> {
        let map = store.get_map(incoming, name).await?;
        let asset = mesh_asset(&map)?;
        let key = Key {
            map: map.name.clone(),
            version: map.version,
            asset: asset.name.clone(),
            sha256: asset.sha256.clone(),
        };
        if let Some(bvh) = self.lookup(&key) {
            return Ok(MapSurface { bvh, frame: map.frame.clone(), asset: asset.name.clone(), cached: true });
        }
        if u64::try_from(asset.size_bytes).unwrap_or(u64::MAX) > self.max_bytes {
            return Err(Error::MapMeshTooLarge { asset: asset.name.clone(), max_bytes: self.max_bytes });
        }
        let bytes = store.download_asset(incoming, &asset.name, self.max_bytes).await?;
        let asset_name = asset.name.clone();
        let want = asset.sha256.clone();
        let span = tracing::info_span!("segmentation.measure.load_mesh", asset = %asset_name, bytes = bytes.len());
        let job_name = asset_name.clone();
        let bvh = tokio::task::spawn_blocking(move || {
            span.in_scope(|| {
                let got = hex::encode(Sha256::digest(&bytes));
                if !want.is_empty() && got != want {
                    return Err(Error::MapMeshChecksum { asset: job_name, expected: want, actual: got });
                }
                let mesh = parse_ply(&bytes).map_err(|error| Error::MapMesh { asset: job_name, error })?;
                Ok(Bvh::build_owned(mesh))
            })
        })
        .await
        .map_err(|e| Error::Internal(format!("mesh loading task failed: {e}")))??;
        let bvh = Arc::new(bvh);
        tracing::info!(asset = %asset_name, triangles = bvh.mesh().len(), "map mesh loaded");
        self.insert(key, bvh.clone());
        Ok(MapSurface { bvh, frame: map.frame, asset: asset_name, cached: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn asset(id: &str, media: &str, secs: i64) -> pb::MapAsset {
        pb::MapAsset {
            name: format!("sites/s/maps/m/assets/{id}"),
            media_type: media.into(),
            create_time: Some(prost_types::Timestamp { seconds: secs, nanos: 0 }),
            ..Default::default()
        }
    }

    #[test]
    fn picks_the_mesh_asset() {
        let mut map = pb::Map { name: "sites/s/maps/m".into(), ..Default::default() };
        assert!(matches!(mesh_asset(&map), Err(Error::MapNoMesh { .. })));
        map.assets = vec![asset("photo", "image/png", 5)];
        match mesh_asset(&map) {
            Err(Error::MapNoMesh { assets, .. }) => {
                assert_eq!(assets, vec!["sites/s/maps/m/assets/photo (image/png)".to_string()])
            }
            other => panic!("{other:?}"),
        }
        map.assets.push(asset("old", "application/vnd.ply", 1));
        map.assets.push(asset("new", "model/ply", 2));
        assert!(mesh_asset(&map).is_ok_and(|a| a.name.ends_with("/new")));
        map.assets.push(asset("mesh", "application/vnd.ply", 0));
        assert!(mesh_asset(&map).is_ok_and(|a| a.name.ends_with("/mesh")));
    }
}
