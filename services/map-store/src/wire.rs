//! Store rows as `sim.v1` messages: the mechanical direction of the
//! conversion (the other direction validates, see [`crate::validate`]).

use chrono::{DateTime, Utc};
use sim_kit::convert::named_to_pb;
use sim_proto::v1 as pb;
use sim_store::alignments::AlignmentRow;
use sim_store::anchors::AnchorRow;
use sim_store::annotations::{AnnotationGeometry, AnnotationRow};
use sim_store::assets::AssetRow;
use sim_store::inspections::InspectionRow;
use sim_store::maps::MapRow;
use sim_store::panoramas::PanoramaRow;
use sim_store::sites::SiteRow;
use sim_store::structures::{ElementRow, StructureRow};
use sim_store::wkb::P3;

/// A stored row as its message.
pub(crate) trait IntoPb {
    type Pb;
    fn into_pb(self) -> Self::Pb;
}

/// UTC time as a protobuf timestamp.
pub(crate) fn ts(t: DateTime<Utc>) -> Option<prost_types::Timestamp> {
    Some(prost_types::Timestamp {
        seconds: t.timestamp(),
        nanos: i32::try_from(t.timestamp_subsec_nanos()).unwrap_or(0),
    })
}

fn vec3(p: P3) -> pb::Vector3 {
    pb::Vector3 { x: p[0], y: p[1], z: p[2] }
}

fn box3(frame: String, min: P3, max: P3) -> pb::Box3 {
    pb::Box3 { frame, min: Some(vec3(min)), max: Some(vec3(max)) }
}

fn ring(points: Vec<P3>) -> pb::Ring3 {
    pb::Ring3 { points: points.into_iter().map(vec3).collect() }
}

fn dim(v: i32) -> u32 {
    u32::try_from(v).unwrap_or(0)
}

/// `impl IntoPb for $row`: `name` as text, the fields `$same` as they are,
/// the other fields computed from the row `$r`.
macro_rules! into_pb {
    ($($row:ident => $msg:ident |$r:ident| { $($same:ident),*; $($f:ident: $e:expr),* $(,)? })+) => {$(
        impl IntoPb for $row {
            type Pb = pb::$msg;
            fn into_pb(self) -> pb::$msg {
                let $r = self;
                pb::$msg { name: $r.name.to_string(), $($f: $e,)* $($same: $r.$same,)* }
            }
        }
    )+};
}

#[rustfmt::skip]
into_pb! {
    SiteRow => Site |r| { display_name, description, version;
        location: r.location.map(|l| pb::LatLng { latitude: l.latitude, longitude: l.longitude }),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    StructureRow => Structure |r| { display_name, structure_type, description, version;
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    ElementRow => Element |r| { display_name, element_type, version; create_time: ts(r.create_time) }
    AssetRow => MapAsset |r| { media_type, size_bytes, sha256; create_time: ts(r.create_time) }
    MapRow => Map |r| { display_name, kind, version;
        bounds: r.bounds.map(|(min, max)| box3(r.frame.clone(), min, max)), frame: r.frame,
        assets: r.assets.into_iter().map(IntoPb::into_pb).collect(),
        georeference: r.georeference.map(|g| pb::Georeference {
            origin: Some(pb::LatLng { latitude: g.latitude, longitude: g.longitude }),
            ellipsoidal_height_m: g.height, map_to_enu: Some(named_to_pb(&g.map_to_enu)) }),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    AnchorRow => Anchor |r| { feature_type, keypoint_count, features, global_descriptor, version;
        reference_pose: Some(named_to_pb(&r.pose)),
        camera: Some(pb::PinholeIntrinsics {
            fx: r.camera.fx, fy: r.camera.fy, cx: r.camera.cx, cy: r.camera.cy,
            width: dim(r.camera.width), height: dim(r.camera.height),
            distortion: r.camera.distortion.map(|d| pb::Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] }),
        }),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    PanoramaRow => Panorama |r| { inlier_count, version;
        pose: Some(named_to_pb(&r.pose)),
        camera: Some(pb::EquirectangularIntrinsics { width: dim(r.width), height: dim(r.height) }),
        image_asset: r.image_asset.map(|a| a.to_string()).unwrap_or_default(),
        capture_time: r.capture_time.and_then(ts), create_time: ts(r.create_time) }
    InspectionRow => Inspection |r| { display_name, description, state, version;
        structure: r.structure.to_string(), map: r.map.map(|m| m.to_string()).unwrap_or_default(),
        start_time: r.start_time.and_then(ts), end_time: r.end_time.and_then(ts),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    AnnotationRow => Annotation |r| {
        defect_type, area_m2, length_m, max_width_mm, condition_state, notes, author, version;
        element: r.element.map(|e| e.to_string()).unwrap_or_default(),
        structure: r.structure.to_string(),
        geometry: r.geometry.map(|g| match g {
            AnnotationGeometry::Point(p) => pb::annotation::Geometry::Point(vec3(p)),
            AnnotationGeometry::Box { frame, min, max } => pb::annotation::Geometry::Box(box3(frame, min, max)),
            AnnotationGeometry::Boundary { frame, exterior, holes } => pb::annotation::Geometry::Boundary(
                pb::Polygon3 { frame, exterior: Some(ring(exterior)), holes: holes.into_iter().map(ring).collect() }),
        }),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
    AlignmentRow => Alignment |r| { device_id, inlier_count, reprojection_rms_px, version;
        map: r.map.to_string(),
        transform: Some(named_to_pb(&r.transform)),
        query_local_pose: r.query_local_pose.as_ref().map(named_to_pb),
        observations: r.observations.into_iter().map(|o| pb::AnchorObservation {
            anchor: o.anchor.to_string(),
            query_in_anchor: Some(named_to_pb(&o.query_in_anchor)),
            inlier_count: o.inlier_count,
        }).collect(),
        create_time: ts(r.create_time), update_time: ts(r.update_time) }
}
