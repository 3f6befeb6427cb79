//! Request validation: everything checkable before any pixel is decoded. Each
//! function returns the validated request, typed, which the handler then uses.

use sim_geometry::{NamedTransform, PinholeCamera};
use sim_kit::convert::{self, ConvertError};
use sim_kit::names::{self, AnchorName, MapName};
use sim_localize::hint::DEFAULT_REACH_M;
use sim_localize::{
    DepthEncoding, DepthImage, EncodedImage, FeatureType, Matcher, PosedImage, PositionHint, RgbdView, SolveOptions,
};
use sim_proto::v1 as pb;

use crate::Error;
use crate::conv::{self, feature_type, typed};

/// Largest `max_anchors` honoured.
const MAX_ANCHORS: usize = 10;

/// An RGB-D reference view with its pose `T_{c_r}^{m_r}`.
pub(crate) struct Rgbd {
    pub view: RgbdView,
    pub pose: NamedTransform,
}

/// Where a new anchor's points come from.
pub(crate) enum Source {
    Rgbd(RgbdView),
    Posed(Vec<PosedImage>),
}

pub(crate) struct CreateAnchor {
    pub parent: MapName,
    pub anchor_id: String,
    pub request_id: String,
    pub ft: FeatureType,
    pub source: Source,
    /// The anchor's reference pose and camera (of the first posed image).
    pub pose: NamedTransform,
    pub camera: PinholeCamera,
}

pub(crate) struct BatchCreateAnchors {
    pub parent: MapName,
    pub request_id: String,
    pub ft: FeatureType,
    pub frames: Vec<Rgbd>,
    pub min_translation_m: f64,
    pub min_rotation_deg: f64,
}

/// One query camera: image, intrinsics, and its pose `T_{c_q}^{m_q}` in the device map.
pub(crate) struct QueryImage {
    pub image: EncodedImage,
    pub camera: PinholeCamera,
    pub local: NamedTransform,
}

/// A pinhole query (SSL) or a rig of them (MSL).
pub(crate) struct Localize {
    pub map: MapName,
    pub ft: FeatureType,
    pub device_id: String,
    /// One image (SSL), or at least 2 all posed into the same device map (rig).
    pub images: Vec<QueryImage>,
    pub rig: bool,
    pub opts: SolveOptions,
    pub hint: Option<PositionHint>,
    /// The requested matcher; `None`: the configured default of the feature type.
    pub matcher: Option<Matcher>,
}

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

pub(crate) struct UpdateReferencePoses {
    pub map: MapName,
    /// Each anchor (in `map`) with its new `T_{c_r}^{m_r}`.
    pub updates: Vec<(AnchorName, NamedTransform)>,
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
    let (source, pose, camera) = match r.source {
        Some(pb::create_anchor_request::Source::Rgbd(v)) => {
            let Rgbd { view, pose } = rgbd("rgbd", v, max_bytes)?;
            let camera = view.camera;
            (Source::Rgbd(view), pose, camera)
        }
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
                first.get_or_insert((pose, camera));
            }
            let Some((pose, camera)) = first else { return invalid("posed_images.images: empty") };
            (Source::Posed(images), pose, camera)
        }
        None => return invalid("source: give rgbd or posed_images"),
    };
    Ok(CreateAnchor { parent, anchor_id: r.anchor_id, request_id: r.request_id, ft, source, pose, camera })
}

/// A depth image: a known encoding, and what `DepthImage::check` checks before decoding.
fn depth(field: &str, d: pb::DepthImage) -> Result<DepthImage, Error> {
    let encoding = match convert::enum_value::<pb::DepthEncoding>(&format!("{field}.encoding"), d.encoding, false)? {
        pb::DepthEncoding::RawU16Le => DepthEncoding::RawU16Le,
        pb::DepthEncoding::RawF32Le => DepthEncoding::RawF32Le,
        pb::DepthEncoding::Png16 => DepthEncoding::Png16,
        pb::DepthEncoding::Unspecified => return invalid(format!("{field}.encoding: required")),
    };
    let d = DepthImage { encoding, data: d.data, width: d.width, height: d.height, units_per_metre: d.units_per_metre };
    d.check(field)?;
    Ok(d)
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
    let matcher = matcher(r.matcher, ft)?;
    let opts = SolveOptions { max_anchors, ..Default::default() };
    let hint = hint(r.position_hint.as_ref())?;
    Ok(Localize { map, ft, device_id: r.device_id, images: vec![query], rig: false, opts, hint, matcher })
}

/// The requested matcher (`None`: the configured default); LighterGlue only for XFeat.
fn matcher(v: i32, ft: FeatureType) -> Result<Option<Matcher>, Error> {
    let m = match convert::enum_value::<pb::Matcher>("matcher", v, true)? {
        pb::Matcher::Unspecified => return Ok(None),
        pb::Matcher::MutualNn => Matcher::MutualNn,
        pb::Matcher::Lighterglue => Matcher::LighterGlue,
        pb::Matcher::Auto => Matcher::Auto,
    };
    if m != Matcher::MutualNn && ft != FeatureType::XFeat {
        return invalid(format!(
            "matcher: {} matches XFeat features only (feature_type XFEAT)",
            pb::Matcher::try_from(v).map_or("", |m| m.as_str_name())
        ));
    }
    Ok(Some(m))
}

fn hint(h: Option<&pb::PositionHint>) -> Result<Option<PositionHint>, Error> {
    let Some(h) = h else { return Ok(None) };
    let position = convert::point3("position_hint.position", h.position.as_ref())?;
    if !(h.radius_m.is_finite() && h.radius_m > 0.0) {
        return invalid("position_hint.radius_m: must be positive");
    }
    Ok(Some(PositionHint { position, radius_m: h.radius_m, reach_m: DEFAULT_REACH_M }))
}

pub(crate) fn localize_rig(r: pb::LocalizeRigRequest, max_bytes: usize) -> Result<Localize, Error> {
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
    // Every camera matches all its top anchors (no early stop).
    let opts = SolveOptions::multi_view();
    Ok(Localize { map, ft, device_id: r.device_id, images, rig: true, opts, hint, matcher: None })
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
    let mut updates: Vec<(AnchorName, NamedTransform)> = Vec::with_capacity(r.updates.len());
    for (i, u) in r.updates.iter().enumerate() {
        let anchor = AnchorName::parse("updates.anchor", &u.anchor)?;
        if anchor.map_name() != map {
            return invalid(format!("updates[{i}].anchor: {} is not in map {}", u.anchor, r.map));
        }
        // One pose per anchor: a batch is applied as a whole, never twice.
        if let Some(j) = updates.iter().position(|(a, _)| *a == anchor) {
            return invalid(format!("updates[{i}].anchor: {} is already updated by updates[{j}]", u.anchor));
        }
        updates.push((anchor, convert::rigid(&format!("updates[{i}].reference_pose"), u.reference_pose.as_ref())?));
    }
    Ok(UpdateReferencePoses { map, updates })
}
