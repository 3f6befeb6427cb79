//! Request validation: everything checkable before any pixel is decoded.

use sim_kit::convert::{self, ConvertError};
use sim_kit::names;
use sim_kit::service_error::InvalidRequest;
use sim_proto::v1 as pb;

use crate::Error;

/// `sites/{site}/maps/{map}` -> (site, map).
pub fn map_name(field: &'static str, name: &str) -> Result<(String, String), Error> {
    let ids = names::parse(field, name, &["sites", "maps"], false)?;
    Ok((ids[0].to_string(), ids[1].to_string()))
}

fn feature_type(field: &str, v: i32) -> Result<(), Error> {
    convert::enum_value::<pb::FeatureType>(field, v, true)?;
    Ok(())
}

/// An image + intrinsics pair; with `pose`, also a valid rigid pose.
fn view(
    field: &str,
    image: Option<&pb::EncodedImage>,
    camera: Option<&pb::PinholeIntrinsics>,
    pose: Option<(&str, Option<&pb::RigidTransform>)>,
    max_bytes: usize,
) -> Result<(), Error> {
    convert::encoded_image(&format!("{field}.image"), image, max_bytes)?;
    convert::pinhole(&format!("{field}.camera"), camera)?;
    if let Some((name, p)) = pose {
        convert::rigid(&format!("{field}.{name}"), p)?;
    }
    Ok(())
}

pub fn create_anchor(r: &pb::CreateAnchorRequest, max_bytes: usize) -> Result<String, Error> {
    let (site, _) = map_name("parent", &r.parent)?;
    if !r.anchor_id.is_empty() {
        names::check_id("anchor_id", &r.anchor_id)?;
    }
    feature_type("feature_type", r.feature_type)?;
    match &r.source {
        Some(pb::create_anchor_request::Source::Rgbd(v)) => {
            view(
                "rgbd",
                v.image.as_ref(),
                v.camera.as_ref(),
                Some(("reference_pose", v.reference_pose.as_ref())),
                max_bytes,
            )?;
            let d = v.depth.as_ref().ok_or(ConvertError::Missing { field: "rgbd.depth".into() })?;
            depth("rgbd.depth", d)?;
        }
        Some(pb::create_anchor_request::Source::PosedImages(p)) => {
            if p.images.len() < 2 {
                return Err(InvalidRequest::Other(format!(
                    "posed_images.images: triangulation needs at least 2 posed images, got {}",
                    p.images.len()
                ))
                .into());
            }
            for (i, img) in p.images.iter().enumerate() {
                view(
                    &format!("posed_images.images[{i}]"),
                    img.image.as_ref(),
                    img.camera.as_ref(),
                    Some(("pose", img.pose.as_ref())),
                    max_bytes,
                )?;
            }
        }
        None => return Err(InvalidRequest::Other("source: give rgbd or posed_images".into()).into()),
    }
    Ok(site)
}

/// Depth metadata: known encoding, size, scale, and a payload of the right length.
pub fn depth(field: &str, d: &pb::DepthImage) -> Result<(), Error> {
    let enc = convert::enum_value::<pb::DepthEncoding>(&format!("{field}.encoding"), d.encoding, false)?;
    if d.width == 0 || d.height == 0 {
        return Err(InvalidRequest::Other(format!("{field}: width and height must be positive")).into());
    }
    if d.data.is_empty() {
        return Err(InvalidRequest::Other(format!("{field}.data: empty")).into());
    }
    let px = u64::from(d.width) * u64::from(d.height);
    let want = match enc {
        pb::DepthEncoding::RawU16Le => Some(px * 2),
        pb::DepthEncoding::RawF32Le => Some(px * 4),
        _ => None,
    };
    if let Some(want) = want {
        if d.data.len() as u64 != want {
            return Err(InvalidRequest::Other(format!(
                "{field}.data: {}x{} raw depth needs {want} bytes, got {}",
                d.width,
                d.height,
                d.data.len()
            ))
            .into());
        }
    }
    if matches!(enc, pb::DepthEncoding::Png16 | pb::DepthEncoding::RawU16Le)
        && !(d.units_per_metre.is_finite() && d.units_per_metre > 0.0)
    {
        return Err(InvalidRequest::Other(format!("{field}.units_per_metre: must be positive for 16-bit depth")).into());
    }
    Ok(())
}

pub fn batch_create_anchors(r: &pb::BatchCreateAnchorsRequest, max_bytes: usize) -> Result<String, Error> {
    let (site, _) = map_name("parent", &r.parent)?;
    feature_type("feature_type", r.feature_type)?;
    if r.frames.is_empty() {
        return Err(InvalidRequest::Other("frames: at least one frame is required".into()).into());
    }
    for (name, v) in [("min_translation_m", r.min_translation_m), ("min_rotation_deg", r.min_rotation_deg)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(InvalidRequest::Other(format!("{name}: must be a non-negative number")).into());
        }
    }
    for (i, f) in r.frames.iter().enumerate() {
        let field = format!("frames[{i}]");
        view(
            &field,
            f.image.as_ref(),
            f.camera.as_ref(),
            Some(("reference_pose", f.reference_pose.as_ref())),
            max_bytes,
        )?;
        let d = f.depth.as_ref().ok_or(ConvertError::Missing { field: format!("{field}.depth") })?;
        depth(&format!("{field}.depth"), d)?;
    }
    Ok(site)
}

pub fn localize(r: &pb::LocalizeRequest, max_bytes: usize) -> Result<String, Error> {
    let (site, _) = map_name("map", &r.map)?;
    feature_type("feature_type", r.feature_type)?;
    view("query", r.image.as_ref(), r.camera.as_ref(), Some(("local_pose", r.local_pose.as_ref())), max_bytes)?;
    if r.max_anchors < 0 {
        return Err(InvalidRequest::Other("max_anchors: must not be negative".into()).into());
    }
    hint(r.position_hint.as_ref())?;
    Ok(site)
}

fn hint(h: Option<&pb::PositionHint>) -> Result<(), Error> {
    if let Some(h) = h {
        convert::vector3("position_hint.position", h.position.as_ref())?;
        if !(h.radius_m.is_finite() && h.radius_m > 0.0) {
            return Err(InvalidRequest::Other("position_hint.radius_m: must be positive".into()).into());
        }
    }
    Ok(())
}

pub fn localize_rig(r: &pb::LocalizeRigRequest, max_bytes: usize) -> Result<String, Error> {
    let (site, _) = map_name("map", &r.map)?;
    feature_type("feature_type", r.feature_type)?;
    if r.images.len() < 2 {
        return Err(InvalidRequest::Other(format!(
            "images: a rig query needs at least 2 images, got {}",
            r.images.len()
        ))
        .into());
    }
    for (i, img) in r.images.iter().enumerate() {
        view(
            &format!("images[{i}]"),
            img.image.as_ref(),
            img.camera.as_ref(),
            Some(("local_pose", img.local_pose.as_ref())),
            max_bytes,
        )?;
    }
    hint(r.position_hint.as_ref())?;
    Ok(site)
}

pub fn localize_panorama(r: &pb::LocalizePanoramaRequest, max_bytes: usize) -> Result<String, Error> {
    let (site, _) = map_name("map", &r.map)?;
    feature_type("feature_type", r.feature_type)?;
    convert::encoded_image("image", r.image.as_ref(), max_bytes)?;
    if !matches!(r.cubemap_faces, 0 | 4 | 6) {
        return Err(InvalidRequest::Other(format!("cubemap_faces: must be 4 or 6, got {}", r.cubemap_faces)).into());
    }
    if r.face_size < 0 || r.face_size > 4096 {
        return Err(InvalidRequest::Other(format!("face_size: must be 0 (auto) .. 4096, got {}", r.face_size)).into());
    }
    if r.local_pose.is_some() {
        convert::rigid("local_pose", r.local_pose.as_ref())?;
    }
    if !r.panorama_id.is_empty() {
        names::check_id("panorama_id", &r.panorama_id)?;
    }
    Ok(site)
}

pub fn update_reference_poses(r: &pb::UpdateReferencePosesRequest) -> Result<String, Error> {
    let (site, map) = map_name("map", &r.map)?;
    if r.updates.is_empty() {
        return Err(InvalidRequest::Other("updates: at least one anchor pose update is required".into()).into());
    }
    for (i, u) in r.updates.iter().enumerate() {
        let ids = names::parse("updates.anchor", &u.anchor, &["sites", "maps", "anchors"], false)?;
        if ids[0] != site || ids[1] != map {
            return Err(
                InvalidRequest::Other(format!("updates[{i}].anchor: {} is not in map {}", u.anchor, r.map)).into()
            );
        }
        convert::rigid(&format!("updates[{i}].reference_pose"), u.reference_pose.as_ref())?;
    }
    Ok(site)
}
