//! Maps, assets, anchors and panoramas.

use sim_kit::Principal;
use sim_kit::convert;
use sim_kit::names::{AnchorName, AssetName, MapName, PanoramaName, SiteName};
use sim_proto::v1 as pb;
use sim_store::anchors::{AnchorPatch, NewAnchor, Pinhole};
use sim_store::assets::NewAsset;
use sim_store::georef::Georeference;
use sim_store::maps::{Bounds, MapPatch, NewMap};
use sim_store::panoramas::NewPanorama;
use sim_store::wkb::P3;

use super::{
    Create, List, MAX_FRAME, MAX_SHORT_TEXT, Mask, Update, authorized, box3, count, enum_value, new_id, opt_in_site,
    p3, page_of, pose, request_id, required_text, text, time,
};
use crate::error::{Error, invalid};

/// The validated requests.
pub(crate) type CreateMap = Create<MapName, NewMap>;
pub(crate) type UpdateMap = Update<MapName, MapPatch>;
pub(crate) type UploadAsset = Create<AssetName, NewAsset>;
pub(crate) type CreateAnchor = Create<AnchorName, NewAnchor>;
pub(crate) type ListAnchors = List<MapName, AnchorQuery>;
pub(crate) type UpdateAnchor = Update<AnchorName, AnchorPatch>;
pub(crate) type CreatePanorama = Create<PanoramaName, NewPanorama>;

const MAP_FIELDS: &[&str] = &["display_name", "kind", "frame", "bounds", "georeference"];
const ANCHOR_FIELDS: &[&str] =
    &["reference_pose", "camera", "feature_type", "keypoint_count", "features", "global_descriptor"];

/// A GetAnchor: features and descriptor only in the full view.
#[derive(Debug)]
pub(crate) struct GetAnchor {
    pub(crate) name: AnchorName,
    pub(crate) full: bool,
}

/// The filters of ListAnchors: camera centre within a radius of a point.
#[derive(Debug)]
pub(crate) struct AnchorQuery {
    pub(crate) near: Option<(P3, f64)>,
    pub(crate) full: bool,
}

/// Map bounds: a valid box (its frame is checked against the map's by the store).
fn bounds(b: Option<&pb::Box3>) -> Result<Option<Bounds>, Error> {
    let Some(b) = b else { return Ok(None) };
    let (frame, min, max) = box3("map.bounds", b)?;
    Ok(Some(Bounds { frame, min, max }))
}

/// A georeference: origin in range, finite height, a valid `map_to_enu`
/// (its frames are checked against the map's by the store).
fn georeference(g: Option<&pb::Georeference>) -> Result<Option<Georeference>, Error> {
    let Some(g) = g else { return Ok(None) };
    let Some(o) = &g.origin else { return invalid("map.georeference.origin: required") };
    if !(o.latitude.is_finite() && (-90.0..=90.0).contains(&o.latitude)) {
        return invalid("map.georeference.origin.latitude: must be in [-90, 90]");
    }
    if !(o.longitude.is_finite() && (-180.0..=180.0).contains(&o.longitude)) {
        return invalid("map.georeference.origin.longitude: must be in [-180, 180]");
    }
    if !(g.ellipsoidal_height_m.is_finite() && g.ellipsoidal_height_m.abs() < 1.0e5) {
        return invalid("map.georeference.ellipsoidal_height_m: must be a finite height within 100 km");
    }
    Ok(Some(Georeference {
        latitude: o.latitude,
        longitude: o.longitude,
        height: g.ellipsoidal_height_m,
        map_to_enu: pose("map.georeference.map_to_enu", g.map_to_enu.as_ref())?,
    }))
}

pub(crate) fn create_map(p: &Principal, r: &pb::CreateMapRequest) -> Result<CreateMap, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let m = r.map.clone().unwrap_or_default();
    let new = NewMap {
        frame: required_text("map.frame", &m.frame, MAX_FRAME)?,
        display_name: text("map.display_name", &m.display_name, MAX_SHORT_TEXT)?,
        kind: enum_value::<pb::MapKind>("map.kind", m.kind)?,
        bounds: bounds(m.bounds.as_ref())?,
        georeference: georeference(m.georeference.as_ref())?,
    };
    let name = parent.map(new_id("map_id", &r.map_id)?)?;
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}

pub(crate) fn update_map(p: &Principal, r: &pb::UpdateMapRequest) -> Result<UpdateMap, Error> {
    let Some(m) = &r.map else { return invalid("map: required") };
    let name = authorized(p, "map.name", &m.name)?;
    let mk = Mask::new(r.update_mask.as_ref(), MAP_FIELDS)?;
    let patch = MapPatch {
        frame: mk.get("frame", || required_text("map.frame", &m.frame, MAX_FRAME))?,
        display_name: mk.get("display_name", || text("map.display_name", &m.display_name, MAX_SHORT_TEXT))?,
        kind: mk.get("kind", || enum_value::<pb::MapKind>("map.kind", m.kind))?,
        bounds: mk.get("bounds", || bounds(m.bounds.as_ref()))?,
        georeference: mk.get("georeference", || georeference(m.georeference.as_ref()))?,
    };
    Ok(Update { name, patch, version: m.version })
}

fn sha256_hex(field: &str, s: &str) -> Result<Option<String>, Error> {
    if s.is_empty() {
        return Ok(None);
    }
    if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
        return invalid(format!("{field}: must be 64 lower-case hex characters"));
    }
    Ok(Some(s.to_string()))
}

pub(crate) fn upload(p: &Principal, meta: &pb::MapAssetMetadata) -> Result<UploadAsset, Error> {
    let parent: MapName = authorized(p, "metadata.parent", &meta.parent)?;
    let name = parent.asset(new_id("metadata.asset_id", &meta.asset_id)?)?;
    let media_type = text("metadata.media_type", &meta.media_type, MAX_SHORT_TEXT)?;
    if meta.size_bytes < 0 {
        return invalid("metadata.size_bytes: must not be negative");
    }
    let new =
        NewAsset { media_type, size_bytes: meta.size_bytes, sha256: sha256_hex("metadata.sha256", &meta.sha256)? };
    Ok(Create { name, new, request_id: request_id(&meta.request_id)? })
}

fn full_view(v: i32) -> Result<bool, Error> {
    Ok(enum_value::<pb::AnchorView>("view", v)? == pb::AnchorView::Full as i32)
}

fn pinhole(field: &str, k: Option<&pb::PinholeIntrinsics>) -> Result<Pinhole, Error> {
    let k = convert::pinhole(field, k)?;
    let dim = |v: u32, f: &str| i32::try_from(v).or_else(|_| invalid(format!("{field}.{f}: too large")));
    Ok(Pinhole {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        width: dim(k.width, "width")?,
        height: dim(k.height, "height")?,
        distortion: k.distortion.map(|d| [d.k1, d.k2, d.p1, d.p2, d.k3]),
    })
}

fn descriptor(v: &[f32]) -> Result<Vec<f32>, Error> {
    if v.iter().any(|x| !x.is_finite()) {
        return invalid("anchor.global_descriptor: values must be finite");
    }
    Ok(v.to_vec())
}

pub(crate) fn create_anchor(p: &Principal, r: &pb::CreateAnchorRecordRequest) -> Result<CreateAnchor, Error> {
    let parent: MapName = authorized(p, "parent", &r.parent)?;
    let Some(a) = &r.anchor else { return invalid("anchor: required") };
    let name = parent.anchor(new_id("anchor_id", &r.anchor_id)?)?;
    let request_id = request_id(&r.request_id)?;
    let new = NewAnchor {
        camera: pinhole("anchor.camera", a.camera.as_ref())?,
        feature_type: enum_value::<pb::FeatureType>("anchor.feature_type", a.feature_type)?,
        keypoint_count: count("anchor.keypoint_count", a.keypoint_count)?,
        global_descriptor: descriptor(&a.global_descriptor)?,
        features: a.features.clone(),
        pose: pose("anchor.reference_pose", a.reference_pose.as_ref())?,
    };
    Ok(Create { name, new, request_id })
}

pub(crate) fn get_anchor(p: &Principal, r: &pb::GetAnchorRequest) -> Result<GetAnchor, Error> {
    Ok(GetAnchor { name: authorized(p, "name", &r.name)?, full: full_view(r.view)? })
}

pub(crate) fn list_anchors(p: &Principal, r: &pb::ListAnchorsRequest) -> Result<ListAnchors, Error> {
    let parent = authorized(p, "parent", &r.parent)?;
    let full = full_view(r.view)?;
    let near = match &r.near {
        None if r.radius_m != 0.0 => return invalid("near: required when radius_m is set"),
        None => None,
        Some(n) => {
            let c = p3("near", Some(n))?;
            if !(r.radius_m.is_finite() && r.radius_m > 0.0) {
                return invalid("radius_m: must be a positive finite number when near is set");
            }
            Some((c, r.radius_m))
        }
    };
    Ok(List { parent, filter: AnchorQuery { near, full }, page: page_of(r)? })
}

pub(crate) fn update_anchor(p: &Principal, r: &pb::UpdateAnchorRequest) -> Result<UpdateAnchor, Error> {
    let Some(a) = &r.anchor else { return invalid("anchor: required") };
    let name = authorized(p, "anchor.name", &a.name)?;
    let m = Mask::new(r.update_mask.as_ref(), ANCHOR_FIELDS)?;
    let patch = AnchorPatch {
        pose: m.get("reference_pose", || pose("anchor.reference_pose", a.reference_pose.as_ref()))?,
        camera: m.get("camera", || pinhole("anchor.camera", a.camera.as_ref()))?,
        feature_type: m.get("feature_type", || enum_value::<pb::FeatureType>("anchor.feature_type", a.feature_type))?,
        keypoint_count: m.get("keypoint_count", || count("anchor.keypoint_count", a.keypoint_count))?,
        features: m.get("features", || Ok(a.features.clone()))?,
        global_descriptor: m.get("global_descriptor", || descriptor(&a.global_descriptor))?,
    };
    Ok(Update { name, patch, version: a.version })
}

pub(crate) fn create_panorama(p: &Principal, r: &pb::CreatePanoramaRequest) -> Result<CreatePanorama, Error> {
    let parent: MapName = authorized(p, "parent", &r.parent)?;
    let Some(pano) = &r.panorama else { return invalid("panorama: required") };
    let name = parent.panorama(new_id("panorama_id", &r.panorama_id)?)?;
    let request_id = request_id(&r.request_id)?;
    let image_asset = opt_in_site("panorama.image_asset", &parent, &pano.image_asset)?;
    let (w, h) = pano.camera.as_ref().map(|c| (c.width, c.height)).unwrap_or((0, 0));
    let dim = |v: u32, f: &str| i32::try_from(v).or_else(|_| invalid(format!("panorama.camera.{f}: too large")));
    let new = NewPanorama {
        inlier_count: count("panorama.inlier_count", pano.inlier_count)?,
        capture_time: time("panorama.capture_time", pano.capture_time.as_ref())?,
        pose: pose("panorama.pose", pano.pose.as_ref())?,
        width: dim(w, "width")?,
        height: dim(h, "height")?,
        image_asset,
    };
    Ok(Create { name, new, request_id })
}
