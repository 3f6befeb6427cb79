//! The surface of a site map (`Measure` with `surface = map`, thesis §4.4:
//! defects are localized on the site's reconstructed 3D map): which of the
//! map's assets is its mesh, the checks and parse of the downloaded bytes, and
//! a cache of loaded meshes with their BVHs. Downloading is the caller's job.
//!
//! Which asset is the mesh ([`mesh_asset`]): the map's assets whose media type
//! is PLY ([`PLY_MEDIA_TYPES`]); if there are several, the one with asset id
//! [`PREFERRED_ASSET_ID`], else the most recently uploaded. The asset format is
//! described in [`crate::ply`] (canonical: binary little-endian, `float x y z`,
//! `list uchar int vertex_indices`, coordinates in metres in the map's frame).
//!
//! The cache ([`MapSurfaces`]) is keyed by (map name, map version, asset name,
//! asset SHA-256), so a re-uploaded mesh is a different asset or digest and
//! misses. Two concurrent first loads of the same map may both load it; the
//! second insert replaces the first (same content).

use std::sync::{Arc, Mutex};

use sha2::{Digest, Sha256};
use sim_geometry::bvh::Bvh;

use crate::MeasureError;
use crate::ply::parse_ply;

/// Media types accepted as a PLY mesh asset.
pub const PLY_MEDIA_TYPES: &[&str] = &["application/vnd.ply", "application/ply", "model/ply"];

/// Asset id preferred when a map has several PLY assets.
pub const PREFERRED_ASSET_ID: &str = "mesh";

/// What [`mesh_asset`] needs to know of one map asset.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct AssetInfo {
    /// Resource name.
    pub name: String,
    /// The last segment of the name (the asset id).
    pub id: String,
    pub media_type: String,
    /// Upload time as (seconds, nanoseconds); newer wins.
    pub created: (i64, i32),
    /// Hex SHA-256 recorded by the store (empty: not checked).
    pub sha256: String,
    pub size_bytes: u64,
}

/// The mesh asset of map `map` among `assets` (see the module docs for the rule).
pub fn mesh_asset<'a>(map: &str, assets: &'a [AssetInfo]) -> Result<&'a AssetInfo, MeasureError> {
    let ply: Vec<&AssetInfo> = assets.iter().filter(|a| PLY_MEDIA_TYPES.contains(&a.media_type.as_str())).collect();
    if let Some(a) = ply.iter().find(|a| a.id == PREFERRED_ASSET_ID) {
        return Ok(a);
    }
    ply.into_iter().max_by(|a, b| a.created.cmp(&b.created).then_with(|| a.name.cmp(&b.name))).ok_or_else(|| {
        MeasureError::NoMeshAsset {
            map: map.to_string(),
            assets: assets.iter().map(|a| format!("{} ({})", a.name, a.media_type)).collect(),
        }
    })
}

/// Checks the downloaded bytes of `asset` against its recorded SHA-256,
/// parses them as PLY and builds the BVH (CPU work: run it off the async runtime).
pub fn load_mesh(asset: &AssetInfo, bytes: &[u8]) -> Result<Bvh, MeasureError> {
    let got = hex::encode(Sha256::digest(bytes));
    if !asset.sha256.is_empty() && got != asset.sha256 {
        return Err(MeasureError::MeshChecksum {
            asset: asset.name.clone(),
            expected: asset.sha256.clone(),
            actual: got,
        });
    }
    let mesh = parse_ply(bytes).map_err(|error| MeasureError::MeshAsset { asset: asset.name.clone(), error })?;
    Ok(Bvh::build_owned(mesh))
}

/// What identifies a loaded map mesh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SurfaceKey {
    pub map: String,
    pub version: i64,
    pub asset: String,
    pub sha256: String,
}

impl SurfaceKey {
    /// The key of `asset` of version `version` of map `map`.
    pub fn new(map: &str, version: i64, asset: &AssetInfo) -> Self {
        Self { map: map.to_string(), version, asset: asset.name.clone(), sha256: asset.sha256.clone() }
    }
}

/// An LRU of loaded map meshes.
#[derive(Debug)]
pub struct MapSurfaces {
    capacity: usize,
    /// Most recently used last.
    entries: Mutex<Vec<(SurfaceKey, Arc<Bvh>)>>,
}

impl MapSurfaces {
    /// At most `capacity` meshes (at least one).
    pub fn new(capacity: usize) -> Self {
        Self { capacity: capacity.max(1), entries: Mutex::new(Vec::new()) }
    }

    /// The loaded mesh of `key`, if cached.
    pub fn get(&self, key: &SurfaceKey) -> Option<Arc<Bvh>> {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let i = e.iter().position(|(k, _)| k == key)?;
        let entry = e.remove(i);
        let bvh = entry.1.clone();
        e.push(entry);
        Some(bvh)
    }

    /// Caches `bvh` as the mesh of `key`, replacing any older mesh of the same map.
    pub fn insert(&self, key: SurfaceKey, bvh: Arc<Bvh>) {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ply::write_binary_ply;
    use nalgebra::Point3;
    use sim_geometry::mesh::TriMesh;

    fn asset(id: &str, media: &str, secs: i64) -> AssetInfo {
        AssetInfo {
            name: format!("sites/s/maps/m/assets/{id}"),
            id: id.into(),
            media_type: media.into(),
            created: (secs, 0),
            ..Default::default()
        }
    }

    #[test]
    fn picks_the_mesh_asset() {
        let mut assets = vec![];
        assert!(matches!(mesh_asset("sites/s/maps/m", &assets), Err(MeasureError::NoMeshAsset { .. })));
        assets = vec![asset("photo", "image/png", 5)];
        match mesh_asset("sites/s/maps/m", &assets) {
            Err(MeasureError::NoMeshAsset { assets, .. }) => {
                assert_eq!(assets, vec!["sites/s/maps/m/assets/photo (image/png)".to_string()])
            }
            other => panic!("{other:?}"),
        }
        assets.push(asset("old", "application/vnd.ply", 1));
        assets.push(asset("new", "model/ply", 2));
        assert!(mesh_asset("m", &assets).is_ok_and(|a| a.name.ends_with("/new")));
        assets.push(asset("mesh", "application/vnd.ply", 0));
        assert!(mesh_asset("m", &assets).is_ok_and(|a| a.name.ends_with("/mesh")));
    }

    #[test]
    fn loads_checks_and_caches() {
        let v = vec![Point3::new(0.0, 0.0, 1.0), Point3::new(1.0, 0.0, 1.0), Point3::new(0.0, 1.0, 1.0)];
        let bytes = write_binary_ply(&TriMesh { vertices: v, triangles: vec![[0, 1, 2]] });
        let mut a = asset("mesh", "model/ply", 0);
        a.sha256 = hex::encode(Sha256::digest(&bytes));
        let bvh = Arc::new(load_mesh(&a, &bytes).expect("loads"));
        assert_eq!(bvh.mesh().len(), 1);
        assert!(matches!(load_mesh(&a, &bytes[..bytes.len() - 1]), Err(MeasureError::MeshChecksum { .. })));
        a.sha256.clear();
        assert!(matches!(load_mesh(&a, b"solid"), Err(MeasureError::MeshAsset { .. })));

        let cache = MapSurfaces::new(1);
        let k1 = SurfaceKey::new("sites/s/maps/m", 1, &a);
        cache.insert(k1.clone(), bvh.clone());
        assert!(cache.get(&k1).is_some());
        let k2 = SurfaceKey::new("sites/s/maps/m", 2, &a);
        assert!(cache.get(&k2).is_none(), "another version misses");
        cache.insert(k2.clone(), bvh);
        assert_eq!(cache.len(), 1);
        assert!(cache.get(&k1).is_none() && cache.get(&k2).is_some());
    }
}
