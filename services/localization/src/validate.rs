//! Request validation: everything checkable before any pixel is decoded. Each
//! function returns the validated request, typed, which the handler then uses.

use sim_geometry::{CamRef, MapRef, NamedTransform, PinholeCamera, Transform};
use sim_kit::convert::{self, ConvertError};
use sim_kit::names::{self, AnchorName, MapName};
use sim_localize::{DepthEncoding, DepthImage, EncodedImage, FeatureType, PosedImage, RgbdView};
use sim_proto::v1 as pb;

use crate::Error;
use crate::conv::{self, Hint, feature_type, typed};

/// Largest `max_anchors` honoured.
const MAX_ANCHORS: usize = 10;

/// An RGB-D reference view with its pose `T_{c_r}^{m_r}`.
#[derive(Debug, Clone)]
pub(crate) struct Rgbd {
    pub view: RgbdView,
    pub pose: NamedTransform,
}

/// Where a new anchor's points come from.
#[derive(Debug)]
pub(crate) enum Source {
    Rgbd(Box<Rgbd>),
    /// Posed images; the first one's pose is the anchor's.
    Posed {
        images: Vec<PosedImage>,
        pose: NamedTransform,
    },
}

#[derive(Debug)]
pub(crate) struct CreateAnchor {
    pub parent: MapName,
    pub anchor_id: String,
    pub request_id: String,
    pub ft: FeatureType,
    pub source: Source,
}

#[derive(Debug)]
pub(crate) struct BatchCreateAnchors {
    pub parent: MapName,
    pub request_id: String,
    pub ft: FeatureType,
    pub frames: Vec<Rgbd>,
    pub min_translation_m: f64,
    pub min_rotation_deg: f64,
}

/// One query camera: image, intrinsics, and its pose `T_{c_q}^{m_q}` in the device map.
#[derive(Debug)]
pub(crate) struct QueryImage {
    pub image: EncodedImage,
    pub camera: PinholeCamera,
    pub local: NamedTransform,
}

#[derive(Debug)]
pub(crate) struct Localize {
    pub map: MapName,
    pub ft: FeatureType,
    pub device_id: String,
    pub query: QueryImage,
    pub max_anchors: usize,
    pub hint: Option<Hint>,
}

#[derive(Debug)]
pub(crate) struct LocalizeRig {
    pub map: MapName,
    pub ft: FeatureType,
    pub device_id: String,
    /// At least 2, all posed into the same device map.
    pub images: Vec<QueryImage>,
    pub hint: Option<Hint>,
}

#[derive(Debug)]
pub(crate) struct LocalizePanorama {
    pub map: MapName,
    pub ft: FeatureType,
    pub device_id: String,
    pub image: EncodedImage,
    /// 4 or 6.
    pub faces: u32,
    pub face_size: Option<u32>,
    pub local: Option<NamedTransform>,
    pub panorama_id: String,
    pub request_id: String,
}

#[derive(Debug)]
pub(crate) struct UpdateReferencePoses {
    pub map: MapName,
    /// Each anchor (in `map`) with its new `T_{c_r}^{m_r}`.
    pub updates: Vec<(AnchorName, NamedTransform)>,
}

impl Rgbd {
    /// `T_{c_r}^{m_r}`.
    pub fn map_from_ref(&self) -> Transform<MapRef, CamRef> {
        typed(&self.pose)
    }
}

fn invalid<T>(msg: impl Into<String>) -> Result<T, Error> {
    Err(Error::invalid(msg))
}

/// An image with its intrinsics (and a pose named `{field}.{pose}`).
fn view(
    field: &str,
    image: Option<pb::EncodedImage>,
    camera: Option<&pb::PinholeIntrinsics>,
    (pose, t): (&str, Option<&pb::RigidTransform>),
    max_bytes: usize,
) -> Result<(EncodedImage, PinholeCamera, NamedTransform), Error> {
    let image = conv::image(&format!("{field}.image"), image, max_bytes)?;
    let camera = convert::camera(&format!("{field}.camera"), camera)?;
    let pose = convert::rigid(&format!("{field}.{pose}"), t)?;
    Ok((image, camera, pose))
}

fn rgbd(field: &str, v: pb::RgbdView, max_bytes: usize) -> Result<Rgbd, Error> {
    let (image, camera, pose) =
        view(field, v.image, v.camera.as_ref(), ("reference_pose", v.reference_pose.as_ref()), max_bytes)?;
    let depth = v.depth.ok_or(ConvertError::Missing { field: format!("{field}.depth") })?;
    let depth = self::depth(&format!("{field}.depth"), depth)?;
    Ok(Rgbd { view: RgbdView { image, depth, camera }, pose })
}

pub(crate) fn create_anchor(r: pb::CreateAnchorRequest, max_bytes: usize) -> Result<CreateAnchor, Error> {
    let parent = MapName::parse("parent", &r.parent)?;
    if !r.anchor_id.is_empty() {
        names::check_id("anchor_id", &r.anchor_id)?;
    }
    let ft = feature_type("feature_type", r.feature_type)?;
    let source = match r.source {
        Some(pb::create_anchor_request::Source::Rgbd(v)) => Source::Rgbd(Box::new(rgbd("rgbd", v, max_bytes)?)),
        Some(pb::create_anchor_request::Source::PosedImages(p)) => {
            if p.images.len() < 2 {
                return invalid(format!(
                    "posed_images.images: triangulation needs at least 2 posed images, got {}",
                    p.images.len()
                ));
            }
            let mut images = Vec::with_capacity(p.images.len());
            let mut first = None;
            for (i, img) in p.images.into_iter().enumerate() {
                let field = format!("posed_images.images[{i}]");
                let (image, camera, pose) =
                    view(&field, img.image, img.camera.as_ref(), ("pose", img.pose.as_ref()), max_bytes)?;
                images.push(PosedImage { image, camera, pose: typed(&pose) });
                first.get_or_insert(pose);
            }
            let Some(pose) = first else { return invalid("posed_images.images: empty") };
            Source::Posed { images, pose }
        }
        None => return invalid("source: give rgbd or posed_images"),
    };
    Ok(CreateAnchor { parent, anchor_id: r.anchor_id, request_id: r.request_id, ft, source })
}

/// Depth metadata: known encoding, size, scale, and a payload of the right length.
fn depth(field: &str, d: pb::DepthImage) -> Result<DepthImage, Error> {
    let enc = convert::enum_value::<pb::DepthEncoding>(&format!("{field}.encoding"), d.encoding, false)?;
    if d.width == 0 || d.height == 0 {
        return invalid(format!("{field}: width and height must be positive"));
    }
    if d.data.is_empty() {
        return invalid(format!("{field}.data: empty"));
    }
    let px = u64::from(d.width) * u64::from(d.height);
    let (encoding, want) = match enc {
        pb::DepthEncoding::RawU16Le => (DepthEncoding::RawU16Le, Some(px * 2)),
        pb::DepthEncoding::RawF32Le => (DepthEncoding::RawF32Le, Some(px * 4)),
        pb::DepthEncoding::Png16 => (DepthEncoding::Png16, None),
        pb::DepthEncoding::Unspecified => return invalid(format!("{field}.encoding: unsupported")),
    };
    if let Some(want) = want {
        if d.data.len() as u64 != want {
            return invalid(format!(
                "{field}.data: {}x{} raw depth needs {want} bytes, got {}",
                d.width,
                d.height,
                d.data.len()
            ));
        }
    }
    if encoding != DepthEncoding::RawF32Le && !(d.units_per_metre.is_finite() && d.units_per_metre > 0.0) {
        return invalid(format!("{field}.units_per_metre: must be positive for 16-bit depth"));
    }
    Ok(DepthImage { encoding, data: d.data, width: d.width, height: d.height, units_per_metre: d.units_per_metre })
}

pub(crate) fn batch_create_anchors(
    r: pb::BatchCreateAnchorsRequest,
    max_bytes: usize,
) -> Result<BatchCreateAnchors, Error> {
    let parent = MapName::parse("parent", &r.parent)?;
    let ft = feature_type("feature_type", r.feature_type)?;
    if r.frames.is_empty() {
        return invalid("frames: at least one frame is required");
    }
    for (name, v) in [("min_translation_m", r.min_translation_m), ("min_rotation_deg", r.min_rotation_deg)] {
        if !(v.is_finite() && v >= 0.0) {
            return invalid(format!("{name}: must be a non-negative number"));
        }
    }
    let frames = r
        .frames
        .into_iter()
        .enumerate()
        .map(|(i, f)| rgbd(&format!("frames[{i}]"), f, max_bytes))
        .collect::<Result<_, _>>()?;
    Ok(BatchCreateAnchors {
        parent,
        request_id: r.request_id,
        ft,
        frames,
        min_translation_m: r.min_translation_m,
        min_rotation_deg: r.min_rotation_deg,
    })
}

fn query(
    field: &str,
    image: Option<pb::EncodedImage>,
    camera: Option<&pb::PinholeIntrinsics>,
    local: Option<&pb::RigidTransform>,
    max_bytes: usize,
) -> Result<QueryImage, Error> {
    let (image, camera, local) = view(field, image, camera, ("local_pose", local), max_bytes)?;
    Ok(QueryImage { image, camera, local })
}

pub(crate) fn localize(r: pb::LocalizeRequest, max_bytes: usize) -> Result<Localize, Error> {
    let map = MapName::parse("map", &r.map)?;
    let ft = feature_type("feature_type", r.feature_type)?;
    let query = query("query", r.image, r.camera.as_ref(), r.local_pose.as_ref(), max_bytes)?;
    if r.max_anchors < 0 {
        return invalid("max_anchors: must not be negative");
    }
    let max_anchors = if r.max_anchors == 0 { 3 } else { (r.max_anchors as usize).min(MAX_ANCHORS) };
    Ok(Localize { map, ft, device_id: r.device_id, query, max_anchors, hint: hint(r.position_hint.as_ref())? })
}

fn hint(h: Option<&pb::PositionHint>) -> Result<Option<Hint>, Error> {
    let Some(h) = h else { return Ok(None) };
    let position = convert::point3("position_hint.position", h.position.as_ref())?;
    if !(h.radius_m.is_finite() && h.radius_m > 0.0) {
        return invalid("position_hint.radius_m: must be positive");
    }
    Ok(Some(Hint { position, radius_m: h.radius_m }))
}

pub(crate) fn localize_rig(r: pb::LocalizeRigRequest, max_bytes: usize) -> Result<LocalizeRig, Error> {
    let map = MapName::parse("map", &r.map)?;
    let ft = feature_type("feature_type", r.feature_type)?;
    if r.images.len() < 2 {
        return invalid(format!("images: a rig query needs at least 2 images, got {}", r.images.len()));
    }
    let images: Vec<QueryImage> = r
        .images
        .into_iter()
        .enumerate()
        .map(|(i, im)| query(&format!("images[{i}]"), im.image, im.camera.as_ref(), im.local_pose.as_ref(), max_bytes))
        .collect::<Result<_, _>>()?;
    let hint = hint(r.position_hint.as_ref())?;
    let device_map = &images[0].local.to_frame;
    if let Some(bad) = images.iter().position(|q| &q.local.to_frame != device_map) {
        return invalid(format!(
            "images[{bad}].local_pose.to_frame: every camera must pose into the same device map {device_map:?}"
        ));
    }
    Ok(LocalizeRig { map, ft, device_id: r.device_id, images, hint })
}

pub(crate) fn localize_panorama(r: pb::LocalizePanoramaRequest, max_bytes: usize) -> Result<LocalizePanorama, Error> {
    let map = MapName::parse("map", &r.map)?;
    let ft = feature_type("feature_type", r.feature_type)?;
    let image = conv::image("image", r.image, max_bytes)?;
    if !matches!(r.cubemap_faces, 0 | 4 | 6) {
        return invalid(format!("cubemap_faces: must be 4 or 6, got {}", r.cubemap_faces));
    }
    if r.face_size < 0 || r.face_size > 4096 {
        return invalid(format!("face_size: must be 0 (auto) .. 4096, got {}", r.face_size));
    }
    let local = r.local_pose.as_ref().map(|l| convert::rigid("local_pose", Some(l))).transpose()?;
    if !r.panorama_id.is_empty() {
        names::check_id("panorama_id", &r.panorama_id)?;
    }
    Ok(LocalizePanorama {
        map,
        ft,
        device_id: r.device_id,
        image,
        faces: if r.cubemap_faces == 6 { 6 } else { 4 },
        face_size: (r.face_size > 0).then_some(r.face_size as u32),
        local,
        panorama_id: r.panorama_id,
        request_id: r.request_id,
    })
}

pub(crate) fn update_reference_poses(r: pb::UpdateReferencePosesRequest) -> Result<UpdateReferencePoses, Error> {
    let map = MapName::parse("map", &r.map)?;
    if r.updates.is_empty() {
        return invalid("updates: at least one anchor pose update is required");
    }
    let mut updates = Vec::with_capacity(r.updates.len());
    for (i, u) in r.updates.iter().enumerate() {
        let anchor = AnchorName::parse("updates.anchor", &u.anchor)?;
        if anchor.map_name() != map {
            return invalid(format!("updates[{i}].anchor: {} is not in map {}", u.anchor, r.map));
        }
        updates.push((anchor, convert::rigid(&format!("updates[{i}].reference_pose"), u.reference_pose.as_ref())?));
    }
    Ok(UpdateReferencePoses { map, updates })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_pose_is_invalid_argument_naming_the_field() {
        let mut pose = convert::rigid_to_pb("c_r", "m_r", &nalgebra::Isometry3::identity());
        pose.translation.get_or_insert_default().x = f64::NAN;
        let k = pb::PinholeIntrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
            width: 160,
            height: 120,
            distortion: None,
        };
        let r = pb::CreateAnchorRequest {
            parent: "sites/s/maps/m".into(),
            source: Some(pb::create_anchor_request::Source::Rgbd(pb::RgbdView {
                image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: vec![1] }),
                depth: None,
                camera: Some(k),
                reference_pose: Some(pose),
            })),
            ..Default::default()
        };
        let s = tonic::Status::from(create_anchor(r, 64 << 20).unwrap_err());
        assert_eq!(s.code(), tonic::Code::InvalidArgument);
        assert!(s.message().contains("rgbd.reference_pose") && s.message().contains("finite"), "{}", s.message());
    }
}
