//! Store rows as `sim.v1` messages: the mechanical direction of the
//! conversion (the other direction validates, see [`crate::validate`]).

use chrono::{DateTime, Utc};
use sim_kit::convert::named_to_pb;
use sim_proto::v1 as pb;
use sim_store::alignments::AlignmentRow;
use sim_store::anchors::{AnchorRow, Pinhole};
use sim_store::annotations::{AnnotationGeometry, AnnotationRow};
use sim_store::assets::AssetRow;
use sim_store::inspections::InspectionRow;
use sim_store::maps::MapRow;
use sim_store::panoramas::PanoramaRow;
use sim_store::sites::SiteRow;
use sim_store::structures::{ElementRow, StructureRow};
use sim_store::wkb::P3;

/// UTC time as a protobuf timestamp.
pub(crate) fn ts(t: DateTime<Utc>) -> prost_types::Timestamp {
    prost_types::Timestamp { seconds: t.timestamp(), nanos: i32::try_from(t.timestamp_subsec_nanos()).unwrap_or(0) }
}

fn vec3(p: P3) -> pb::Vector3 {
    pb::Vector3 { x: p[0], y: p[1], z: p[2] }
}

fn box3(frame: String, min: P3, max: P3) -> pb::Box3 {
    pb::Box3 { frame, min: Some(vec3(min)), max: Some(vec3(max)) }
}

fn dim(v: i32) -> u32 {
    u32::try_from(v).unwrap_or(0)
}

pub(crate) fn site(r: SiteRow) -> pb::Site {
    pb::Site {
        name: r.name.to_string(),
        display_name: r.display_name,
        description: r.description,
        location: r.location.map(|l| pb::LatLng { latitude: l.latitude, longitude: l.longitude }),
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
    }
}

pub(crate) fn structure(r: StructureRow) -> pb::Structure {
    pb::Structure {
        name: r.name.to_string(),
        display_name: r.display_name,
        structure_type: r.structure_type,
        description: r.description,
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
    }
}

pub(crate) fn element(r: ElementRow) -> pb::Element {
    pb::Element {
        name: r.name.to_string(),
        display_name: r.display_name,
        element_type: r.element_type,
        create_time: Some(ts(r.create_time)),
        version: r.version,
    }
}

pub(crate) fn asset(a: AssetRow) -> pb::MapAsset {
    pb::MapAsset {
        name: a.name.to_string(),
        media_type: a.media_type,
        size_bytes: a.size_bytes,
        sha256: a.sha256,
        create_time: Some(ts(a.create_time)),
    }
}

pub(crate) fn map(m: MapRow) -> pb::Map {
    pb::Map {
        name: m.name.to_string(),
        display_name: m.display_name,
        kind: m.kind,
        bounds: m.bounds.map(|(min, max)| box3(m.frame.clone(), min, max)),
        frame: m.frame,
        assets: m.assets.into_iter().map(asset).collect(),
        create_time: Some(ts(m.create_time)),
        update_time: Some(ts(m.update_time)),
        version: m.version,
    }
}

fn pinhole(k: Pinhole) -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        width: dim(k.width),
        height: dim(k.height),
        distortion: k.distortion.map(|d| pb::Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] }),
    }
}

pub(crate) fn anchor(a: AnchorRow) -> pb::Anchor {
    pb::Anchor {
        name: a.name.to_string(),
        reference_pose: Some(named_to_pb(&a.pose)),
        camera: Some(pinhole(a.camera)),
        feature_type: a.feature_type,
        keypoint_count: a.keypoint_count,
        features: a.features,
        global_descriptor: a.global_descriptor,
        create_time: Some(ts(a.create_time)),
        update_time: Some(ts(a.update_time)),
        version: a.version,
    }
}

pub(crate) fn panorama(p: PanoramaRow) -> pb::Panorama {
    pb::Panorama {
        name: p.name.to_string(),
        pose: Some(named_to_pb(&p.pose)),
        camera: Some(pb::EquirectangularIntrinsics { width: dim(p.width), height: dim(p.height) }),
        image_asset: p.image_asset.map(|a| a.to_string()).unwrap_or_default(),
        inlier_count: p.inlier_count,
        capture_time: p.capture_time.map(ts),
        create_time: Some(ts(p.create_time)),
        version: p.version,
    }
}

pub(crate) fn inspection(r: InspectionRow) -> pb::Inspection {
    pb::Inspection {
        name: r.name.to_string(),
        structure: r.structure.to_string(),
        map: r.map.map(|m| m.to_string()).unwrap_or_default(),
        display_name: r.display_name,
        description: r.description,
        state: r.state,
        start_time: r.start_time.map(ts),
        end_time: r.end_time.map(ts),
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
    }
}

pub(crate) fn annotation(r: AnnotationRow) -> pb::Annotation {
    use pb::annotation::Geometry;
    let ring = |pts: Vec<P3>| pb::Ring3 { points: pts.into_iter().map(vec3).collect() };
    let geometry = r.geometry.map(|g| match g {
        AnnotationGeometry::Point(p) => Geometry::Point(vec3(p)),
        AnnotationGeometry::Box { frame, min, max } => Geometry::Box(box3(frame, min, max)),
        AnnotationGeometry::Boundary { frame, exterior, holes } => Geometry::Boundary(pb::Polygon3 {
            frame,
            exterior: Some(ring(exterior)),
            holes: holes.into_iter().map(ring).collect(),
        }),
    });
    pb::Annotation {
        name: r.name.to_string(),
        element: r.element.map(|e| e.to_string()).unwrap_or_default(),
        defect_type: r.defect_type,
        geometry,
        area_m2: r.area_m2,
        length_m: r.length_m,
        max_width_mm: r.max_width_mm,
        condition_state: r.condition_state,
        notes: r.notes,
        author: r.author,
        create_time: Some(ts(r.create_time)),
        update_time: Some(ts(r.update_time)),
        version: r.version,
        structure: r.structure.to_string(),
    }
}

pub(crate) fn alignment(a: AlignmentRow) -> pb::Alignment {
    pb::Alignment {
        name: a.name.to_string(),
        map: a.map.to_string(),
        device_id: a.device_id,
        transform: Some(named_to_pb(&a.transform)),
        query_local_pose: a.query_local_pose.as_ref().map(named_to_pb),
        observations: a
            .observations
            .into_iter()
            .map(|o| pb::AnchorObservation {
                anchor: o.anchor.to_string(),
                query_in_anchor: Some(named_to_pb(&o.query_in_anchor)),
                inlier_count: o.inlier_count,
            })
            .collect(),
        inlier_count: a.inlier_count,
        reprojection_rms_px: a.reprojection_rms_px,
        create_time: Some(ts(a.create_time)),
        update_time: Some(ts(a.update_time)),
        version: a.version,
    }
}
