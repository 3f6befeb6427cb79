//! Inspections and annotations.

use sim_proto::v1 as pb;
use sim_proto::v1::annotation::Geometry as PbGeometry;
use sim_store::annotations::{
    AnnotationFilter, AnnotationGeometry, AnnotationPatch, AnnotationRow, NewAnnotation, annotation_name,
};
use sim_store::inspections::{InspectionFilter, InspectionPatch, InspectionRow, NewInspection, inspection_name};
use sim_store::maps::map_name;
use sim_store::structures::{element_name, structure_name};
use tonic::Request;
use tracing::instrument;

use crate::Svc;
use crate::conv;
use crate::error::{Error, invalid};
use crate::util::{
    MAX_LONG_TEXT, MAX_SHORT_TEXT, enum_value, mask, new_id, non_negative, page_of, parse, request_id, text, time,
    time_range, ts,
};

const INSPECTION_FIELDS: &[&str] =
    &["structure", "map", "display_name", "description", "state", "start_time", "end_time"];
const ANNOTATION_FIELDS: &[&str] = &[
    "element",
    "defect_type",
    "geometry",
    "boundary",
    "point",
    "box",
    "area_m2",
    "length_m",
    "max_width_mm",
    "condition_state",
    "notes",
];

fn inspection_pb(r: InspectionRow) -> pb::Inspection {
    pb::Inspection {
        name: inspection_name(&r.site_id, &r.id),
        structure: structure_name(&r.site_id, &r.structure_id),
        map: r.map_id.as_deref().map(|m| map_name(&r.site_id, m)).unwrap_or_default(),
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

fn annotation_pb(r: AnnotationRow) -> pb::Annotation {
    let geometry = r.geometry.map(|g| match g {
        AnnotationGeometry::Point(p) => PbGeometry::Point(conv::vec3_pb(p)),
        AnnotationGeometry::Box { frame, min, max } => PbGeometry::Box(conv::box3_pb(&frame, min, max)),
        AnnotationGeometry::Boundary { frame, exterior, holes } => {
            let ring = |pts: Vec<[f64; 3]>| pb::Ring3 { points: pts.into_iter().map(conv::vec3_pb).collect() };
            PbGeometry::Boundary(pb::Polygon3 {
                frame,
                exterior: Some(ring(exterior)),
                holes: holes.into_iter().map(ring).collect(),
            })
        }
    });
    pb::Annotation {
        name: annotation_name(&r.site_id, &r.inspection_id, &r.id),
        element: r.element.as_ref().map(|(s, e)| element_name(&r.site_id, s, e)).unwrap_or_default(),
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
        structure: structure_name(&r.site_id, &r.structure_id),
    }
}

/// A reference to a resource of `site`; rejects other sites.
fn same_site<'a>(field: &'static str, site: &str, name: &'a str, collections: &[&str]) -> Result<Vec<&'a str>, Error> {
    let ids = parse(field, name, collections)?;
    if ids[0] != site {
        return invalid(format!("{field}: must be in site {site:?}"));
    }
    Ok(ids[1..].to_vec())
}

fn optional_map(site: &str, name: &str, field: &'static str) -> Result<Option<String>, Error> {
    if name.is_empty() {
        return Ok(None);
    }
    Ok(Some(same_site(field, site, name, &["sites", "maps"])?[0].to_string()))
}

fn optional_element(site: &str, name: &str, field: &'static str) -> Result<Option<(String, String)>, Error> {
    if name.is_empty() {
        return Ok(None);
    }
    let ids = same_site(field, site, name, &["sites", "structures", "elements"])?;
    Ok(Some((ids[0].to_string(), ids[1].to_string())))
}

fn geometry(g: Option<&PbGeometry>) -> Result<Option<AnnotationGeometry>, Error> {
    Ok(match g {
        None => None,
        Some(PbGeometry::Point(p)) => Some(AnnotationGeometry::Point(conv::p3("annotation.point", Some(p))?)),
        Some(PbGeometry::Box(b)) => {
            let (frame, min, max) = conv::box3("annotation.box", b)?;
            Some(AnnotationGeometry::Box { frame, min, max })
        }
        Some(PbGeometry::Boundary(poly)) => {
            let ring = |field: &str, r: Option<&pb::Ring3>| -> Result<Vec<[f64; 3]>, Error> {
                let mut pts: Vec<[f64; 3]> =
                    sim_kit::convert::ring3(field, r)?.into_iter().map(|p| [p.x, p.y, p.z]).collect();
                if pts.len() > 3 && pts.first() == pts.last() {
                    pts.pop();
                }
                Ok(pts)
            };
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

impl Svc {
    /// The frame annotations of `site/inspection` must use, if its map is set.
    async fn inspection_frame(&self, site: &str, inspection: &str) -> Result<Option<String>, Error> {
        let ins = self.store.get_inspection(site, inspection).await?;
        match ins.map_id {
            Some(m) => Ok(Some(self.store.get_map(site, &m).await?.frame)),
            None => Ok(None),
        }
    }

    fn check_frame(g: Option<&AnnotationGeometry>, frame: Option<&str>) -> Result<(), Error> {
        let given = match g {
            Some(AnnotationGeometry::Boundary { frame, .. } | AnnotationGeometry::Box { frame, .. }) => frame,
            _ => return Ok(()),
        };
        match frame {
            Some(f) if f != given => {
                invalid(format!("annotation geometry frame {given:?} differs from the map frame {f:?}"))
            }
            _ => Ok(()),
        }
    }

    #[instrument(name = "map_store.inspection.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_inspection(
        &self,
        req: Request<pb::CreateInspectionRequest>,
    ) -> Result<pb::Inspection, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let i = r.inspection.clone().unwrap_or_default();
        if i.structure.is_empty() {
            return invalid("inspection.structure: required");
        }
        let new = NewInspection {
            structure_id: same_site("inspection.structure", site, &i.structure, &["sites", "structures"])?[0]
                .to_string(),
            map_id: optional_map(site, &i.map, "inspection.map")?,
            display_name: text("inspection.display_name", &i.display_name, MAX_SHORT_TEXT)?,
            description: text("inspection.description", &i.description, MAX_LONG_TEXT)?,
            state: enum_value::<pb::InspectionState>("inspection.state", i.state)?,
            start_time: time("inspection.start_time", i.start_time.as_ref())?,
            end_time: time("inspection.end_time", i.end_time.as_ref())?,
        };
        let id = new_id("inspection_id", &r.inspection_id)?;
        Ok(inspection_pb(self.store.create_inspection(site, &id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.inspection.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_inspection(&self, req: Request<pb::GetInspectionRequest>) -> Result<pb::Inspection, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "inspections"])?;
        p.require_site(ids[0])?;
        Ok(inspection_pb(self.store.get_inspection(ids[0], ids[1]).await?))
    }

    #[instrument(name = "map_store.inspection.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_inspections(
        &self,
        req: Request<pb::ListInspectionsRequest>,
    ) -> Result<pb::ListInspectionsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let (start_from, start_until) = time_range("start_time_range", r.start_time_range.as_ref())?;
        let structure_id = if r.structure.is_empty() {
            None
        } else {
            Some(same_site("structure", site, &r.structure, &["sites", "structures"])?[0].to_string())
        };
        let filter = InspectionFilter { structure_id, start_from, start_until };
        let out = self.store.list_inspections(site, &filter, &page_of(r)?).await?;
        Ok(pb::ListInspectionsResponse {
            inspections: out.items.into_iter().map(inspection_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.inspection.update", skip_all)]
    pub(crate) async fn update_inspection(
        &self,
        req: Request<pb::UpdateInspectionRequest>,
    ) -> Result<pb::Inspection, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(i) = &r.inspection else { return invalid("inspection: required") };
        let ids = parse("inspection.name", &i.name, &["sites", "inspections"])?;
        let site = ids[0];
        p.require_site(site)?;
        let m = mask(r.update_mask.as_ref(), INSPECTION_FIELDS)?;
        let has = |f: &str| m.contains(f);
        let patch = InspectionPatch {
            structure_id: if has("structure") {
                Some(same_site("inspection.structure", site, &i.structure, &["sites", "structures"])?[0].to_string())
            } else {
                None
            },
            map_id: has("map").then(|| optional_map(site, &i.map, "inspection.map")).transpose()?,
            display_name: has("display_name")
                .then(|| text("inspection.display_name", &i.display_name, MAX_SHORT_TEXT))
                .transpose()?,
            description: has("description")
                .then(|| text("inspection.description", &i.description, MAX_LONG_TEXT))
                .transpose()?,
            state: has("state").then(|| enum_value::<pb::InspectionState>("inspection.state", i.state)).transpose()?,
            start_time: has("start_time").then(|| time("inspection.start_time", i.start_time.as_ref())).transpose()?,
            end_time: has("end_time").then(|| time("inspection.end_time", i.end_time.as_ref())).transpose()?,
        };
        Ok(inspection_pb(self.store.update_inspection(site, ids[1], &patch, i.version).await?))
    }

    #[instrument(name = "map_store.inspection.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_inspection(
        &self,
        req: Request<pb::DeleteInspectionRequest>,
    ) -> Result<pb::DeleteInspectionResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "inspections"])?;
        p.require_site(ids[0])?;
        self.store.delete_inspection(ids[0], ids[1], req.get_ref().version).await?;
        Ok(pb::DeleteInspectionResponse {})
    }

    #[instrument(name = "map_store.annotation.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_annotation(
        &self,
        req: Request<pb::CreateAnnotationRequest>,
    ) -> Result<pb::Annotation, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = parse("parent", &r.parent, &["sites", "inspections"])?;
        let (site, inspection) = (ids[0], ids[1]);
        p.require_site(site)?;
        let a = r.annotation.clone().unwrap_or_default();
        let new = NewAnnotation {
            element: optional_element(site, &a.element, "annotation.element")?,
            defect_type: enum_value::<pb::DefectType>("annotation.defect_type", a.defect_type)?,
            geometry: geometry(a.geometry.as_ref())?,
            area_m2: non_negative("annotation.area_m2", a.area_m2)?,
            length_m: non_negative("annotation.length_m", a.length_m)?,
            max_width_mm: non_negative("annotation.max_width_mm", a.max_width_mm)?,
            condition_state: condition_state(a.condition_state)?,
            notes: text("annotation.notes", &a.notes, MAX_LONG_TEXT)?,
            author: p.subject.clone(),
        };
        let id = new_id("annotation_id", &r.annotation_id)?;
        let frame = self.inspection_frame(site, inspection).await?;
        Self::check_frame(new.geometry.as_ref(), frame.as_deref())?;
        Ok(annotation_pb(self.store.create_annotation(site, inspection, &id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.annotation.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_annotation(&self, req: Request<pb::GetAnnotationRequest>) -> Result<pb::Annotation, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "inspections", "annotations"])?;
        p.require_site(ids[0])?;
        Ok(annotation_pb(self.store.get_annotation(ids[0], ids[1], ids[2]).await?))
    }

    #[instrument(name = "map_store.annotation.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_annotations(
        &self,
        req: Request<pb::ListAnnotationsRequest>,
    ) -> Result<pb::ListAnnotationsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let ids = sim_kit::names::parse("parent", &r.parent, &["sites", "inspections"], true)?;
        let site = ids[0];
        p.require_site(site)?;
        let (create_from, create_until) = time_range("create_time_range", r.create_time_range.as_ref())?;
        let within_radius = match &r.within_radius {
            None => None,
            Some(f) => {
                let c = conv::p3("within_radius.center", f.center.as_ref())?;
                if !(f.radius_m.is_finite() && f.radius_m > 0.0) {
                    return invalid("within_radius.radius_m: must be a positive finite number");
                }
                Some((c, f.radius_m))
            }
        };
        let within_box = match &r.within_box {
            None => None,
            Some(b) => {
                let (_, min, max) = conv::box3("within_box", b)?;
                Some((min, max))
            }
        };
        let filter = AnnotationFilter {
            inspection_id: (ids[1] != "-").then(|| ids[1].to_string()),
            structure_id: if r.structure.is_empty() {
                None
            } else {
                Some(same_site("structure", site, &r.structure, &["sites", "structures"])?[0].to_string())
            },
            element: optional_element(site, &r.element, "element")?,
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
        let out = self.store.list_annotations(site, &filter, &page_of(r)?).await?;
        Ok(pb::ListAnnotationsResponse {
            annotations: out.items.into_iter().map(annotation_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.annotation.update", skip_all)]
    pub(crate) async fn update_annotation(
        &self,
        req: Request<pb::UpdateAnnotationRequest>,
    ) -> Result<pb::Annotation, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(a) = &r.annotation else { return invalid("annotation: required") };
        let ids = parse("annotation.name", &a.name, &["sites", "inspections", "annotations"])?;
        let (site, inspection) = (ids[0], ids[1]);
        p.require_site(site)?;
        let m = mask(r.update_mask.as_ref(), ANNOTATION_FIELDS)?;
        let has = |f: &str| m.contains(f);
        let geom_set = has("geometry") || has("boundary") || has("point") || has("box");
        let patch = AnnotationPatch {
            element: has("element").then(|| optional_element(site, &a.element, "annotation.element")).transpose()?,
            defect_type: has("defect_type")
                .then(|| enum_value::<pb::DefectType>("annotation.defect_type", a.defect_type))
                .transpose()?,
            geometry: geom_set.then(|| geometry(a.geometry.as_ref())).transpose()?,
            area_m2: has("area_m2").then(|| non_negative("annotation.area_m2", a.area_m2)).transpose()?,
            length_m: has("length_m").then(|| non_negative("annotation.length_m", a.length_m)).transpose()?,
            max_width_mm: has("max_width_mm")
                .then(|| non_negative("annotation.max_width_mm", a.max_width_mm))
                .transpose()?,
            condition_state: has("condition_state").then(|| condition_state(a.condition_state)).transpose()?,
            notes: has("notes").then(|| text("annotation.notes", &a.notes, MAX_LONG_TEXT)).transpose()?,
        };
        if let Some(g) = &patch.geometry {
            let frame = self.inspection_frame(site, inspection).await?;
            Self::check_frame(g.as_ref(), frame.as_deref())?;
        }
        Ok(annotation_pb(self.store.update_annotation(site, inspection, ids[2], &patch, a.version).await?))
    }

    #[instrument(name = "map_store.annotation.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_annotation(
        &self,
        req: Request<pb::DeleteAnnotationRequest>,
    ) -> Result<pb::DeleteAnnotationResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "inspections", "annotations"])?;
        p.require_site(ids[0])?;
        self.store.delete_annotation(ids[0], ids[1], ids[2], req.get_ref().version).await?;
        Ok(pb::DeleteAnnotationResponse {})
    }
}
