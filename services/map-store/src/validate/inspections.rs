//! Inspections, annotations and alignments.

use sim_kit::Principal;
use sim_kit::names::{AlignmentName, AnchorName, AnnotationName, InspectionName, InspectionsParent, SiteName};
use sim_proto::v1 as pb;
use sim_proto::v1::annotation::Geometry;
use sim_store::alignments::{AlignmentFilter, NewAlignment, ObservationRow};
use sim_store::annotations::{AnnotationFilter, AnnotationGeometry, AnnotationPatch, NewAnnotation};
use sim_store::inspections::{InspectionFilter, InspectionPatch, NewInspection};
use sim_store::wkb::P3;

use super::{
    Create, List, MAX_LONG_TEXT, MAX_SHORT_TEXT, Mask, Update, authorized, box3, count, enum_value, in_site, new_id,
    non_negative, opt_in_site, p3, page_of, pose, request_id, text, time, time_range,
};
use crate::error::{Error, invalid};

/// The validated requests.
pub(crate) type CreateInspection = Create<InspectionName, NewInspection>;
pub(crate) type ListInspections = List<SiteName, InspectionFilter>;
pub(crate) type UpdateInspection = Update<InspectionName, InspectionPatch>;
pub(crate) type CreateAnnotation = Create<AnnotationName, NewAnnotation>;
pub(crate) type ListAnnotations = List<InspectionsParent, AnnotationFilter>;
pub(crate) type UpdateAnnotation = Update<AnnotationName, AnnotationPatch>;
pub(crate) type CreateAlignment = Create<AlignmentName, NewAlignment>;
pub(crate) type ListAlignments = List<SiteName, AlignmentFilter>;

const INSPECTION_FIELDS: &[&str] =
    &["structure", "map", "display_name", "description", "state", "start_time", "end_time"];
#[rustfmt::skip]
const ANNOTATION_FIELDS: &[&str] = &["element", "defect_type", "geometry", "boundary", "point", "box", "area_m2",
    "length_m", "max_width_mm", "condition_state", "notes"];
/// Most observations one alignment may carry.
const MAX_OBSERVATIONS: usize = 1024;

pub(crate) fn create_inspection(p: &Principal, r: &pb::CreateInspectionRequest) -> Result<CreateInspection, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let i = r.inspection.clone().unwrap_or_default();
    let new = NewInspection {
        structure: in_site("inspection.structure", &parent, &i.structure)?,
        map: opt_in_site("inspection.map", &parent, &i.map)?,
        display_name: text("inspection.display_name", &i.display_name, MAX_SHORT_TEXT)?,
        description: text("inspection.description", &i.description, MAX_LONG_TEXT)?,
        state: enum_value::<pb::InspectionState>("inspection.state", i.state)?,
        start_time: time("inspection.start_time", i.start_time.as_ref())?,
        end_time: time("inspection.end_time", i.end_time.as_ref())?,
    };
    let name = parent.inspection(new_id("inspection_id", &r.inspection_id)?)?;
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}

pub(crate) fn list_inspections(p: &Principal, r: &pb::ListInspectionsRequest) -> Result<ListInspections, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let (start_from, start_until) = time_range("start_time_range", r.start_time_range.as_ref())?;
    let structure = opt_in_site("structure", &parent, &r.structure)?;
    Ok(List { filter: InspectionFilter { structure, start_from, start_until }, parent, page: page_of(r)? })
}

pub(crate) fn update_inspection(p: &Principal, r: &pb::UpdateInspectionRequest) -> Result<UpdateInspection, Error> {
    let Some(i) = &r.inspection else { return invalid("inspection: required") };
    let name: InspectionName = authorized(p, "inspection.name", &i.name)?;
    let m = Mask::new(r.update_mask.as_ref(), INSPECTION_FIELDS)?;
    let patch = InspectionPatch {
        structure: m.get("structure", || in_site("inspection.structure", &name, &i.structure))?,
        map: m.get("map", || opt_in_site("inspection.map", &name, &i.map))?,
        display_name: m.get("display_name", || text("inspection.display_name", &i.display_name, MAX_SHORT_TEXT))?,
        description: m.get("description", || text("inspection.description", &i.description, MAX_LONG_TEXT))?,
        state: m.get("state", || enum_value::<pb::InspectionState>("inspection.state", i.state))?,
        start_time: m.get("start_time", || time("inspection.start_time", i.start_time.as_ref()))?,
        end_time: m.get("end_time", || time("inspection.end_time", i.end_time.as_ref()))?,
    };
    Ok(Update { name, patch, version: i.version })
}

/// A ring of at least 3 finite points, open (a closing point is dropped).
fn ring(field: &str, r: Option<&pb::Ring3>) -> Result<Vec<P3>, Error> {
    let mut pts: Vec<P3> = sim_kit::convert::ring3(field, r)?.into_iter().map(|p| [p.x, p.y, p.z]).collect();
    if pts.len() > 3 && pts.first() == pts.last() {
        pts.pop();
    }
    Ok(pts)
}

fn geometry(g: Option<&Geometry>) -> Result<Option<AnnotationGeometry>, Error> {
    Ok(match g {
        None => None,
        Some(Geometry::Point(p)) => Some(AnnotationGeometry::Point(p3("annotation.point", Some(p))?)),
        Some(Geometry::Box(b)) => {
            let (frame, min, max) = box3("annotation.box", b)?;
            Some(AnnotationGeometry::Box { frame, min, max })
        }
        Some(Geometry::Boundary(poly)) => {
            let exterior = ring("annotation.boundary.exterior", poly.exterior.as_ref())?;
            let holes = poly
                .holes
                .iter()
                .enumerate()
                .map(|(i, h)| ring(&format!("annotation.boundary.holes[{i}]"), Some(h)))
                .collect::<Result<Vec<_>, _>>()?;
            Some(AnnotationGeometry::Boundary { frame: poly.frame.clone(), exterior, holes })
        }
    })
}

fn condition_state(v: i32) -> Result<i32, Error> {
    if !(0..=4).contains(&v) {
        return invalid(format!("annotation.condition_state: must be 0..4, got {v}"));
    }
    Ok(v)
}

pub(crate) fn create_annotation(p: &Principal, r: &pb::CreateAnnotationRequest) -> Result<CreateAnnotation, Error> {
    let parent: InspectionName = authorized(p, "parent", &r.parent)?;
    let a = r.annotation.clone().unwrap_or_default();
    let new = NewAnnotation {
        element: opt_in_site("annotation.element", &parent, &a.element)?,
        defect_type: enum_value::<pb::DefectType>("annotation.defect_type", a.defect_type)?,
        geometry: geometry(a.geometry.as_ref())?,
        area_m2: non_negative("annotation.area_m2", a.area_m2)?,
        length_m: non_negative("annotation.length_m", a.length_m)?,
        max_width_mm: non_negative("annotation.max_width_mm", a.max_width_mm)?,
        condition_state: condition_state(a.condition_state)?,
        notes: text("annotation.notes", &a.notes, MAX_LONG_TEXT)?,
        author: p.subject.clone(),
    };
    let name = parent.annotation(new_id("annotation_id", &r.annotation_id)?)?;
    Ok(Create { name, new, request_id: request_id(&r.request_id)? })
}

pub(crate) fn list_annotations(p: &Principal, r: &pb::ListAnnotationsRequest) -> Result<ListAnnotations, Error> {
    let parent: InspectionsParent = authorized(p, "parent", &r.parent)?;
    let (create_from, create_until) = time_range("create_time_range", r.create_time_range.as_ref())?;
    let within_radius = match &r.within_radius {
        None => None,
        Some(f) => {
            let c = p3("within_radius.center", f.center.as_ref())?;
            if !(f.radius_m.is_finite() && f.radius_m > 0.0) {
                return invalid("within_radius.radius_m: must be a positive finite number");
            }
            Some((c, f.radius_m))
        }
    };
    let within_box =
        r.within_box.as_ref().map(|b| box3("within_box", b).map(|(_, min, max)| (min, max))).transpose()?;
    let filter = AnnotationFilter {
        structure: opt_in_site("structure", &parent, &r.structure)?,
        element: opt_in_site("element", &parent, &r.element)?,
        defect_types: r
            .defect_types
            .iter()
            .map(|d| enum_value::<pb::DefectType>("defect_types", *d))
            .collect::<Result<_, _>>()?,
        create_from,
        create_until,
        within_radius,
        within_box,
    };
    Ok(List { parent, filter, page: page_of(r)? })
}

pub(crate) fn update_annotation(p: &Principal, r: &pb::UpdateAnnotationRequest) -> Result<UpdateAnnotation, Error> {
    let Some(a) = &r.annotation else { return invalid("annotation: required") };
    let name: AnnotationName = authorized(p, "annotation.name", &a.name)?;
    let m = Mask::new(r.update_mask.as_ref(), ANNOTATION_FIELDS)?;
    let geometry_set = ["geometry", "boundary", "point", "box"].iter().any(|f| m.has(f));
    let patch = AnnotationPatch {
        element: m.get("element", || opt_in_site("annotation.element", &name, &a.element))?,
        defect_type: m.get("defect_type", || enum_value::<pb::DefectType>("annotation.defect_type", a.defect_type))?,
        geometry: if geometry_set { Some(geometry(a.geometry.as_ref())?) } else { None },
        area_m2: m.get("area_m2", || non_negative("annotation.area_m2", a.area_m2))?,
        length_m: m.get("length_m", || non_negative("annotation.length_m", a.length_m))?,
        max_width_mm: m.get("max_width_mm", || non_negative("annotation.max_width_mm", a.max_width_mm))?,
        condition_state: m.get("condition_state", || condition_state(a.condition_state))?,
        notes: m.get("notes", || text("annotation.notes", &a.notes, MAX_LONG_TEXT))?,
    };
    Ok(Update { name, patch, version: a.version })
}

pub(crate) fn create_alignment(p: &Principal, r: &pb::CreateAlignmentRequest) -> Result<CreateAlignment, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let Some(a) = &r.alignment else { return invalid("alignment: required") };
    let name = parent.alignment(new_id("alignment_id", &r.alignment_id)?)?;
    let request_id = request_id(&r.request_id)?;
    let map = in_site("alignment.map", &parent, &a.map)?;
    if a.observations.len() > MAX_OBSERVATIONS {
        return invalid(format!("alignment.observations: at most {MAX_OBSERVATIONS}"));
    }
    let inlier_count = count("alignment.inlier_count", a.inlier_count)?;
    let transform = pose("alignment.transform", a.transform.as_ref())?;
    let query_local_pose =
        a.query_local_pose.as_ref().map(|q| pose("alignment.query_local_pose", Some(q))).transpose()?;
    let observations = a
        .observations
        .iter()
        .enumerate()
        .map(|(i, o)| {
            Ok(ObservationRow {
                anchor: in_site::<AnchorName>("alignment.observations.anchor", &parent, &o.anchor)?,
                inlier_count: count(&format!("alignment.observations[{i}].inlier_count"), o.inlier_count)?,
                query_in_anchor: pose(
                    &format!("alignment.observations[{i}].query_in_anchor"),
                    o.query_in_anchor.as_ref(),
                )?,
            })
        })
        .collect::<Result<_, Error>>()?;
    let new = NewAlignment {
        map,
        device_id: text("alignment.device_id", &a.device_id, MAX_SHORT_TEXT)?,
        transform,
        query_local_pose,
        observations,
        inlier_count,
        reprojection_rms_px: non_negative("alignment.reprojection_rms_px", a.reprojection_rms_px)?,
    };
    Ok(Create { name, new, request_id })
}

pub(crate) fn list_alignments(p: &Principal, r: &pb::ListAlignmentsRequest) -> Result<ListAlignments, Error> {
    let parent: SiteName = authorized(p, "parent", &r.parent)?;
    let filter = AlignmentFilter {
        anchor: opt_in_site("anchor", &parent, &r.anchor)?,
        device_id: (!r.device_id.is_empty()).then(|| r.device_id.clone()),
    };
    Ok(List { parent, filter, page: page_of(r)? })
}
