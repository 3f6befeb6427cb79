//! Annotations `sites/{site}/inspections/{inspection}/annotations/{annotation}`
//! with spatial, time and attribute filters.
//!
//! Geometry is stored as PostGIS geometry with SRID 0 (the map frame):
//! boundaries as PolygonZ, points as PointZ, boxes as the PolyhedralSurfaceZ
//! of their faces (exact bounds kept in `box_min`/`box_max`). Spatial filters
//! use the n-D GiST index via `&&&` and refine exactly.

use chrono::{DateTime, Utc};
use sim_kit::names::{AnnotationName, ElementName, InSite, InspectionName, InspectionsParent, StructureName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, delete_versioned, push_after, push_order, same_site, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::wkb::{self, P3};

/// The geometry of an annotation, in the frame of its inspection's map.
#[derive(Debug, Clone, PartialEq)]
pub enum AnnotationGeometry {
    /// A polygon; rings are open (the last point connects to the first).
    Boundary { frame: String, exterior: Vec<P3>, holes: Vec<Vec<P3>> },
    /// A point.
    Point(P3),
    /// An axis-aligned box.
    Box { frame: String, min: P3, max: P3 },
}

/// A stored annotation.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotationRow {
    pub name: AnnotationName,
    /// The element (of the same site), if any.
    pub element: Option<ElementName>,
    /// The structure of the inspection.
    pub structure: StructureName,
    /// `sim.v1.DefectType` value.
    pub defect_type: i32,
    pub geometry: Option<AnnotationGeometry>,
    pub area_m2: f64,
    pub length_m: f64,
    pub max_width_mm: f64,
    pub condition_state: i32,
    pub notes: String,
    pub author: String,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new annotation; its element is in its site.
#[derive(Debug, Clone, Default)]
pub struct NewAnnotation {
    pub element: Option<ElementName>,
    pub defect_type: i32,
    pub geometry: Option<AnnotationGeometry>,
    pub area_m2: f64,
    pub length_m: f64,
    pub max_width_mm: f64,
    pub condition_state: i32,
    pub notes: String,
    pub author: String,
}

/// Changes to an annotation; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct AnnotationPatch {
    pub element: Option<Option<ElementName>>,
    pub defect_type: Option<i32>,
    pub geometry: Option<Option<AnnotationGeometry>>,
    pub area_m2: Option<f64>,
    pub length_m: Option<f64>,
    pub max_width_mm: Option<f64>,
    pub condition_state: Option<i32>,
    pub notes: Option<String>,
}

/// Filters of [`Store::list_annotations`]; all given ones must hold. Names
/// are in the site listed.
#[derive(Debug, Clone, Default)]
pub struct AnnotationFilter {
    pub structure: Option<StructureName>,
    pub element: Option<ElementName>,
    /// Any of these defect types; empty = all.
    pub defect_types: Vec<i32>,
    pub create_from: Option<DateTime<Utc>>,
    pub create_until: Option<DateTime<Utc>>,
    /// Geometry within `radius` metres of the centre.
    pub within_radius: Option<(P3, f64)>,
    /// Geometry intersecting the box `(min, max)`.
    pub within_box: Option<(P3, P3)>,
}

/// Selected columns; `a` is the annotation row, `i` its inspection.
pub(crate) const COLS: &str = "a.site_id, a.inspection_id, a.id, a.element_structure_id, a.element_id, i.structure_id, \
    a.defect_type, a.geometry_kind, a.geometry_frame, ST_AsBinary(a.geometry) AS geometry_wkb, a.box_min, a.box_max, \
    a.area_m2, a.length_m, a.max_width_mm, a.condition_state, a.notes, a.author, a.version, a.create_time, a.update_time";
pub(crate) const JOIN: &str = " JOIN inspections i ON i.site_id = a.site_id AND i.id = a.inspection_id";

const VERSION: &str = "SELECT version FROM annotations WHERE site_id = $1 AND inspection_id = $2 AND id = $3";

fn p3(v: Option<Vec<f64>>) -> Result<P3> {
    match v.as_deref() {
        Some([x, y, z]) => Ok([*x, *y, *z]),
        _ => Err(Error::Corrupt("box bounds must have 3 values".into())),
    }
}

pub(crate) fn decode(row: &PgRow) -> Result<AnnotationRow> {
    let kind: Option<String> = row.try_get("geometry_kind")?;
    let frame: String = row.try_get("geometry_frame")?;
    let geometry = match kind.as_deref() {
        None => None,
        Some("box") => Some(AnnotationGeometry::Box {
            frame,
            min: p3(row.try_get("box_min")?)?,
            max: p3(row.try_get("box_max")?)?,
        }),
        Some(k) => {
            let bytes: Vec<u8> = row.try_get("geometry_wkb")?;
            match (k, wkb::decode(&bytes)?) {
                ("point", wkb::Geometry::Point(p)) => Some(AnnotationGeometry::Point(p)),
                ("boundary", wkb::Geometry::Polygon(mut rings)) if !rings.is_empty() => {
                    let exterior = rings.remove(0);
                    Some(AnnotationGeometry::Boundary { frame, exterior, holes: rings })
                }
                _ => return Err(Error::Corrupt(format!("geometry does not match kind {k}"))),
            }
        }
    };
    let name = AnnotationName::new(
        row.try_get::<String, _>("site_id")?,
        row.try_get::<String, _>("inspection_id")?,
        row.try_get::<String, _>("id")?,
    )?;
    let es: Option<String> = row.try_get("element_structure_id")?;
    let ei: Option<String> = row.try_get("element_id")?;
    let site = name.site_name();
    Ok(AnnotationRow {
        element: es.zip(ei).map(|(s, e)| site.structure(s)?.element(e)).transpose()?,
        structure: site.structure(row.try_get::<String, _>("structure_id")?)?,
        name,
        defect_type: row.try_get("defect_type")?,
        geometry,
        area_m2: row.try_get("area_m2")?,
        length_m: row.try_get("length_m")?,
        max_width_mm: row.try_get("max_width_mm")?,
        condition_state: row.try_get("condition_state")?,
        notes: row.try_get("notes")?,
        author: row.try_get("author")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

/// Column values of a geometry: kind, frame, WKB, box min, box max.
type GeomCols = (Option<&'static str>, String, Option<Vec<u8>>, Option<Vec<f64>>, Option<Vec<f64>>);

fn geom_cols(g: Option<&AnnotationGeometry>) -> GeomCols {
    match g {
        None => (None, String::new(), None, None, None),
        Some(AnnotationGeometry::Point(p)) => (Some("point"), String::new(), Some(wkb::point(*p)), None, None),
        Some(AnnotationGeometry::Boundary { frame, exterior, holes }) => {
            let mut rings = vec![exterior.clone()];
            rings.extend(holes.iter().cloned());
            (Some("boundary"), frame.clone(), Some(wkb::polygon(&rings)), None, None)
        }
        Some(AnnotationGeometry::Box { frame, min, max }) => {
            (Some("box"), frame.clone(), Some(wkb::box_surface(*min, *max)), Some(min.to_vec()), Some(max.to_vec()))
        }
    }
}

fn fk_error(inspection: InspectionName, element: Option<ElementName>) -> impl Fn(&str) -> Error {
    move |constraint: &str| match (constraint, &element) {
        ("annotations_element_fkey", Some(e)) => Error::not_found("element", e),
        ("annotations_element_fkey", None) => Error::not_found("element", ""),
        _ => Error::not_found("inspection", &inspection),
    }
}

impl Store {
    /// `InvalidArgument` unless a framed geometry of annotation `name` is in
    /// the frame of its inspection's map (if it has one); NotFound without the
    /// inspection.
    async fn check_geometry_frame(&self, name: &AnnotationName, g: Option<&AnnotationGeometry>) -> Result<()> {
        let frame = self.inspection_frame(&name.inspection_name()).await?;
        match (g, frame) {
            (
                Some(AnnotationGeometry::Boundary { frame: given, .. } | AnnotationGeometry::Box { frame: given, .. }),
                Some(f),
            ) if *given != f => {
                Err(Error::invalid(format!("annotation geometry frame {given:?} differs from the map frame {f:?}")))
            }
            _ => Ok(()),
        }
    }

    /// Creates annotation `name`, its geometry in the frame of its
    /// inspection's map; idempotent on `request_id`.
    pub async fn create_annotation(
        &self,
        name: &AnnotationName,
        new: &NewAnnotation,
        request_id: Option<&str>,
    ) -> Result<AnnotationRow> {
        if let Some(e) = &new.element {
            same_site(name, "element", e)?;
        }
        self.check_geometry_frame(name, new.geometry.as_ref()).await?;
        let (kind, frame, wkb, bmin, bmax) = geom_cols(new.geometry.as_ref());
        let sql = format!(
            "WITH a AS (INSERT INTO annotations (site_id, inspection_id, id, element_structure_id, element_id, \
             defect_type, geometry_kind, geometry_frame, geometry, box_min, box_max, area_m2, length_m, max_width_mm, \
             condition_state, notes, author, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, \
             ST_GeomFromWKB($9, 0), $10, $11, $12, $13, $14, $15, $16, $17, $18) \
             ON CONFLICT (site_id, inspection_id, request_id) DO NOTHING RETURNING *) SELECT {COLS} FROM a{JOIN}"
        );
        let row = bind_key(sqlx::query(sqlx::AssertSqlSafe(sql)), name)
            .bind(new.element.as_ref().map(|e| e.structure().to_string()))
            .bind(new.element.as_ref().map(|e| e.element().to_string()))
            .bind(new.defect_type)
            .bind(kind)
            .bind(frame)
            .bind(wkb)
            .bind(bmin)
            .bind(bmax)
            .bind(new.area_m2)
            .bind(new.length_m)
            .bind(new.max_width_mm)
            .bind(new.condition_state)
            .bind(&new.notes)
            .bind(&new.author)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "annotation", name, fk_error(name.inspection_name(), new.element.clone())))?;
        if let Some(row) = row {
            return decode(&row);
        }
        let sql = format!(
            "SELECT {COLS} FROM annotations a{JOIN} WHERE a.site_id = $1 AND a.inspection_id = $2 AND a.request_id = $3"
        );
        let row = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.site())
            .bind(name.inspection())
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("annotation", name))?;
        decode(&row)
    }

    /// The annotation `name`.
    pub async fn get_annotation(&self, name: &AnnotationName) -> Result<AnnotationRow> {
        let sql = format!(
            "SELECT {COLS} FROM annotations a{JOIN} WHERE a.site_id = $1 AND a.inspection_id = $2 AND a.id = $3"
        );
        let row = bind_key(sqlx::query(sqlx::AssertSqlSafe(sql)), name)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("annotation", name))?;
        decode(&row)
    }

    /// Lists the annotations of one inspection or of every inspection of a
    /// site (`parent`) matching `filter`, ordered by
    /// `(create_time, inspection_id, id)`.
    pub async fn list_annotations(
        &self,
        parent: &InspectionsParent,
        filter: &AnnotationFilter,
        page: &PageRequest,
    ) -> Result<Page<AnnotationRow>> {
        let cursor = page.cursor(2)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM annotations a{JOIN} WHERE a.site_id = "));
        qb.push_bind(parent.site_id().to_string());
        if let Some(i) = parent.inspection() {
            qb.push(" AND a.inspection_id = ").push_bind(i.inspection().to_string());
        }
        if let Some(s) = &filter.structure {
            same_site(parent, "structure", s)?;
            qb.push(" AND i.structure_id = ").push_bind(s.structure().to_string());
        }
        if let Some(e) = &filter.element {
            same_site(parent, "element", e)?;
            qb.push(" AND a.element_structure_id = ").push_bind(e.structure().to_string());
            qb.push(" AND a.element_id = ").push_bind(e.element().to_string());
        }
        if !filter.defect_types.is_empty() {
            qb.push(" AND a.defect_type = ANY(").push_bind(filter.defect_types.clone()).push(")");
        }
        if let Some(t) = filter.create_from {
            qb.push(" AND a.create_time >= ").push_bind(t);
        }
        if let Some(t) = filter.create_until {
            qb.push(" AND a.create_time < ").push_bind(t);
        }
        if let Some(([x, y, z], r)) = filter.within_radius {
            // Index prefilter on the sphere's bounding box, then the exact test
            // (distance to the solid box for boxes, 3D distance otherwise).
            qb.push(" AND a.geometry &&& ST_3DMakeBox(ST_MakePoint(")
                .push_bind(x - r)
                .push(", ")
                .push_bind(y - r)
                .push(", ")
                .push_bind(z - r)
                .push("), ST_MakePoint(")
                .push_bind(x + r)
                .push(", ")
                .push_bind(y + r)
                .push(", ")
                .push_bind(z + r)
                .push(")) AND (CASE WHEN a.geometry_kind = 'box' THEN sqrt(");
            for (i, c) in [x, y, z].into_iter().enumerate() {
                let idx = i + 1;
                if i > 0 {
                    qb.push(" + ");
                }
                qb.push(format!("power(greatest(a.box_min[{idx}] - "))
                    .push_bind(c)
                    .push(", 0, ")
                    .push_bind(c)
                    .push(format!(" - a.box_max[{idx}]), 2)"));
            }
            qb.push(") <= ")
                .push_bind(r)
                .push(" ELSE ST_3DDWithin(a.geometry, ST_MakePoint(")
                .push_bind(x)
                .push(", ")
                .push_bind(y)
                .push(", ")
                .push_bind(z)
                .push("), ")
                .push_bind(r)
                .push(") END)");
        }
        if let Some((min, max)) = filter.within_box {
            // Bounding boxes intersect (exact for points and boxes); a polygon
            // also needs to lie inside the box or cross one of its faces.
            let surface = wkb::box_surface(min, max);
            qb.push(" AND a.geometry &&& ST_GeomFromWKB(").push_bind(surface.clone()).push(", 0)");
            qb.push(" AND (a.geometry_kind <> 'boundary' OR (ST_XMin(a.geometry) >= ")
                .push_bind(min[0])
                .push(" AND ST_XMax(a.geometry) <= ")
                .push_bind(max[0])
                .push(" AND ST_YMin(a.geometry) >= ")
                .push_bind(min[1])
                .push(" AND ST_YMax(a.geometry) <= ")
                .push_bind(max[1])
                .push(" AND ST_ZMin(a.geometry) >= ")
                .push_bind(min[2])
                .push(" AND ST_ZMax(a.geometry) <= ")
                .push_bind(max[2])
                .push(") OR ST_3DIntersects(a.geometry, ST_GeomFromWKB(")
                .push_bind(surface)
                .push(", 0)))");
        }
        push_after(&mut qb, cursor.as_ref(), "a.create_time", &["a.inspection_id", "a.id"]);
        push_order(&mut qb, page, "a.create_time", &["a.inspection_id", "a.id"]);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.inspection().to_string(), r.name.annotation().to_string()],
        }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_annotation(
        &self,
        name: &AnnotationName,
        patch: &AnnotationPatch,
        expected_version: i64,
    ) -> Result<AnnotationRow> {
        if let Some(Some(e)) = &patch.element {
            same_site(name, "element", e)?;
        }
        if let Some(g) = &patch.geometry {
            self.check_geometry_frame(name, g.as_ref()).await?;
        }
        let (kind, frame, wkb, bmin, bmax) = geom_cols(patch.geometry.as_ref().and_then(Option::as_ref));
        let element = patch.element.clone().flatten();
        let sql = format!(
            "WITH a AS (UPDATE annotations SET \
             element_structure_id = CASE WHEN $4 THEN $5 ELSE element_structure_id END, \
             element_id = CASE WHEN $4 THEN $6 ELSE element_id END, \
             defect_type = COALESCE($7, defect_type), \
             geometry_kind = CASE WHEN $8 THEN $9 ELSE geometry_kind END, \
             geometry_frame = CASE WHEN $8 THEN $10 ELSE geometry_frame END, \
             geometry = CASE WHEN $8 THEN ST_GeomFromWKB($11, 0) ELSE geometry END, \
             box_min = CASE WHEN $8 THEN $12 ELSE box_min END, \
             box_max = CASE WHEN $8 THEN $13 ELSE box_max END, \
             area_m2 = COALESCE($14, area_m2), length_m = COALESCE($15, length_m), \
             max_width_mm = COALESCE($16, max_width_mm), condition_state = COALESCE($17, condition_state), \
             notes = COALESCE($18, notes), version = version + 1, update_time = now() \
             WHERE site_id = $1 AND inspection_id = $2 AND id = $3 AND ($19 = 0 OR version = $19) RETURNING *) \
             SELECT {COLS} FROM a{JOIN}"
        );
        let row = bind_key(sqlx::query(sqlx::AssertSqlSafe(sql)), name)
            .bind(patch.element.is_some())
            .bind(element.as_ref().map(|e| e.structure().to_string()))
            .bind(element.as_ref().map(|e| e.element().to_string()))
            .bind(patch.defect_type)
            .bind(patch.geometry.is_some())
            .bind(kind)
            .bind(frame)
            .bind(wkb)
            .bind(bmin)
            .bind(bmax)
            .bind(patch.area_m2)
            .bind(patch.length_m)
            .bind(patch.max_width_mm)
            .bind(patch.condition_state)
            .bind(patch.notes.as_deref())
            .bind(expected_version)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "annotation", name, fk_error(name.inspection_name(), element)))?;
        match row {
            Some(row) => decode(&row),
            None => Err(version_error(&self.pool, VERSION, name).await),
        }
    }

    /// Deletes an annotation.
    pub async fn delete_annotation(&self, name: &AnnotationName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM annotations WHERE site_id = $1 AND inspection_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            VERSION,
            name,
            expected_version,
        )
        .await
    }
}
