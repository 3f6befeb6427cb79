//! Conversions between the API messages and `sim_localize`'s types, both ways.

use sim_geometry::{CamQuery, MapQuery, NamedTransform, Transform};
use sim_kit::convert::{self, ConvertError, camera_to_pb, rigid_to_pb};
use sim_localize::{
    AnchorObservation, BuiltAnchor, CandidateAnchor, EncodedImage, Failure, FeatureType, ImageFormat, Solution,
};
use sim_proto::v1 as pb;

use crate::Error;

/// A validated feature type (`UNSPECIFIED` -> ORB).
pub(crate) fn feature_type(field: &str, v: i32) -> Result<FeatureType, ConvertError> {
    Ok(match convert::enum_value::<pb::FeatureType>(field, v, true)? {
        pb::FeatureType::Sift => FeatureType::Sift,
        pb::FeatureType::Xfeat => FeatureType::XFeat,
        pb::FeatureType::Orb | pb::FeatureType::Unspecified => FeatureType::Orb,
    })
}

/// The message value of a (resolved) feature type.
pub(crate) fn feature_type_to_pb(ft: FeatureType) -> pb::FeatureType {
    match ft {
        FeatureType::Orb => pb::FeatureType::Orb,
        FeatureType::Sift => pb::FeatureType::Sift,
        FeatureType::XFeat => pb::FeatureType::Xfeat,
    }
}

/// A validated encoded image (known encoding, not empty, under `max_bytes`), its bytes moved.
pub(crate) fn image(field: &str, img: Option<pb::EncodedImage>, max_bytes: usize) -> Result<EncodedImage, Error> {
    let format = match convert::encoded_image(field, img.as_ref(), max_bytes)?.encoding() {
        pb::ImageEncoding::Jpeg => ImageFormat::Jpeg,
        _ => ImageFormat::Png,
    };
    Ok(EncodedImage { format, data: img.map(|i| i.data).unwrap_or_default() })
}

/// A validated named transform whose frames the algorithm knows: `T_A_B`.
pub(crate) fn typed<A, B>(t: &NamedTransform) -> Transform<A, B> {
    Transform::from_isometry(t.iso)
}

/// The stored form of a built anchor.
pub(crate) fn anchor_record(
    b: &BuiltAnchor,
    ft: FeatureType,
    pose: &NamedTransform,
    camera: &sim_geometry::PinholeCamera,
) -> pb::Anchor {
    pb::Anchor {
        reference_pose: Some(convert::named_to_pb(pose)),
        camera: Some(camera_to_pb(camera)),
        feature_type: feature_type_to_pb(ft) as i32,
        keypoint_count: b.features.keypoints.len() as i32,
        features: b.features_blob(),
        global_descriptor: b.global.data.clone(),
        ..Default::default()
    }
}

/// A FULL stored anchor as a solver candidate.
pub(crate) fn candidate(a: &pb::Anchor) -> Result<CandidateAnchor, Error> {
    let pose = convert::rigid("anchor.reference_pose", a.reference_pose.as_ref())?;
    Ok(CandidateAnchor::from_stored(&a.name, a.version, &pose, &a.features, a.global_descriptor.clone())?)
}

fn failure_to_pb(f: Failure) -> pb::LocalizationFailure {
    match f {
        Failure::NoCandidateAnchors => pb::LocalizationFailure::NoCandidateAnchors,
        Failure::TooFewMatches => pb::LocalizationFailure::TooFewMatches,
        Failure::TooFewInliers => pb::LocalizationFailure::TooFewInliers,
        Failure::DegenerateGeometry => pb::LocalizationFailure::DegenerateGeometry,
        Failure::HighReprojectionError => pb::LocalizationFailure::HighReprojectionError,
        Failure::IntrinsicsMismatch => pb::LocalizationFailure::IntrinsicsMismatch,
    }
}

/// The verdict and statistics of a solve (no poses yet).
pub(crate) fn response(sol: &Solution) -> pb::LocalizeResponse {
    let verdict =
        if sol.localized() { pb::LocalizationVerdict::Localized } else { pb::LocalizationVerdict::NotLocalized };
    pb::LocalizeResponse {
        verdict: verdict as i32,
        failure: sol.failure.map_or(pb::LocalizationFailure::Unspecified, failure_to_pb) as i32,
        message: sol.message.clone(),
        anchors_used: sol.used.iter().map(|(a, _)| a.name.clone()).collect(),
        match_count: sol.matches as i32,
        inlier_count: sol.inliers as i32,
        reprojection_rms_px: sol.rms_px,
        intrinsics_check: sol.focal.map(|f| pb::IntrinsicsCheck {
            given_focal_px: f.given_px,
            estimated_focal_px: f.estimated_px,
            estimated_focal_sd_px: if f.sd_px.is_finite() { f.sd_px } else { f64::MAX },
            observable: f.observable,
        }),
        confidence: sol.confidence,
        ..Default::default()
    }
}

/// The observations of a stored alignment as messages (`query_frame` = the query camera's frame name).
pub(crate) fn observations_to_pb(
    sol: &Solution,
    obs: Vec<AnchorObservation>,
    query_frame: &str,
) -> Vec<pb::AnchorObservation> {
    // `observations` are in the order of `used`.
    sol.used
        .iter()
        .zip(obs)
        .map(|((a, _), o)| pb::AnchorObservation {
            anchor: o.anchor,
            query_in_anchor: Some(rigid_to_pb(query_frame, &a.ref_frame, o.query_in_anchor.isometry())),
            inlier_count: o.inliers as i32,
        })
        .collect()
}

/// `T_{c_q}^{m_q}` of a stored alignment and its observations.
type Stored = (Transform<MapQuery, CamQuery>, Vec<AnchorObservation>);

/// What a stored alignment was computed from; `None` without a local pose.
pub(crate) fn stored_alignment(a: &pb::Alignment) -> Result<Option<Stored>, Error> {
    let Some(local) = a.query_local_pose.as_ref() else { return Ok(None) };
    let local = convert::rigid("alignment.query_local_pose", Some(local))?;
    let obs = a
        .observations
        .iter()
        .map(|o| {
            let t = convert::rigid("alignment.observations.query_in_anchor", o.query_in_anchor.as_ref())?;
            Ok(AnchorObservation {
                anchor: o.anchor.clone(),
                query_in_anchor: typed(&t),
                inliers: o.inlier_count.max(0) as usize,
            })
        })
        .collect::<Result<_, Error>>()?;
    Ok(Some((typed(&local), obs)))
}
