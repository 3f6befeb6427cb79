//! Condition summaries in the style of AASHTO / OSIM element inspection: per
//! element and defect type, the quantity in each condition state 1-4 — area
//! (m²) for area defects, length (m) for cracks, a count for "other" —, and
//! an element's history over every inspection of its structure.

use chrono::{DateTime, Utc};
use sim_kit::names::{ElementName, InSite, InspectionName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::error::Result;

/// `sim.v1.DefectType` values with their own quantity unit.
const CRACK: i32 = 1;
const OTHER: i32 = 8;

/// The unit condition quantities of `defect_type` are in.
pub fn quantity_unit(defect_type: i32) -> &'static str {
    match defect_type {
        CRACK => "m",
        OTHER => "each",
        _ => "m2",
    }
}

/// One defect type on one element (or on no element) in one inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct DefectSummary {
    pub defect_type: i32,
    pub count: i64,
    /// 0 when none is rated.
    pub worst_condition_state: i32,
    /// Quantity in condition states 1..4 ([`quantity_unit`]).
    pub quantity_by_condition_state: [f64; 4],
    /// Quantity of defects not rated (condition state 0).
    pub unrated_quantity: f64,
    pub total_area_m2: f64,
    pub total_length_m: f64,
    pub max_width_mm: f64,
}

/// The summaries of one element in one inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct ElementInspection {
    pub inspection: InspectionName,
    pub display_name: String,
    pub start_time: Option<DateTime<Utc>>,
    pub defects: Vec<DefectSummary>,
}

/// One row of an inspection's condition table.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionRow {
    pub element: Option<ElementName>,
    pub summary: DefectSummary,
}

/// The aggregate columns of a summary over annotations `a`.
const AGG: &str = "count(a.id) AS n, COALESCE(max(a.condition_state), 0) AS worst, \
    COALESCE(sum(a.area_m2), 0) AS area, COALESCE(sum(a.length_m), 0) AS length, \
    COALESCE(max(a.max_width_mm), 0) AS width, \
    COALESCE(sum(q.q) FILTER (WHERE a.condition_state = 1), 0) AS cs1, \
    COALESCE(sum(q.q) FILTER (WHERE a.condition_state = 2), 0) AS cs2, \
    COALESCE(sum(q.q) FILTER (WHERE a.condition_state = 3), 0) AS cs3, \
    COALESCE(sum(q.q) FILTER (WHERE a.condition_state = 4), 0) AS cs4, \
    COALESCE(sum(q.q) FILTER (WHERE a.condition_state = 0), 0) AS cs0";
/// The quantity of annotation `a` ([`quantity_unit`]).
const QUANTITY: &str = "CROSS JOIN LATERAL (SELECT CASE a.defect_type WHEN 1 THEN a.length_m WHEN 8 THEN 1.0 \
    ELSE a.area_m2 END AS q) q";

fn summary(row: &PgRow) -> Result<DefectSummary> {
    Ok(DefectSummary {
        defect_type: row.try_get("defect_type")?,
        count: row.try_get("n")?,
        worst_condition_state: row.try_get("worst")?,
        quantity_by_condition_state: [
            row.try_get("cs1")?,
            row.try_get("cs2")?,
            row.try_get("cs3")?,
            row.try_get("cs4")?,
        ],
        unrated_quantity: row.try_get("cs0")?,
        total_area_m2: row.try_get("area")?,
        total_length_m: row.try_get("length")?,
        max_width_mm: row.try_get("width")?,
    })
}

impl Store {
    /// The history of element `name`: every inspection of its structure,
    /// oldest first (start time, else create time; then create time, id),
    /// with the element's defects summarized per type.
    pub async fn element_history(&self, name: &ElementName) -> Result<Vec<ElementInspection>> {
        self.get_element(name).await?;
        let inspections = sqlx::query(
            "SELECT id, display_name, start_time FROM inspections WHERE site_id = $1 AND structure_id = $2 \
             ORDER BY COALESCE(start_time, create_time), create_time, id",
        )
        .bind(name.site())
        .bind(name.structure())
        .fetch_all(&self.pool)
        .await?;
        let sql = format!(
            "SELECT a.inspection_id, a.defect_type, {AGG} FROM annotations a {QUANTITY} \
             WHERE a.site_id = $1 AND a.element_structure_id = $2 AND a.element_id = $3 \
             GROUP BY a.inspection_id, a.defect_type ORDER BY a.inspection_id, a.defect_type"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.site())
            .bind(name.structure())
            .bind(name.element())
            .fetch_all(&self.pool)
            .await?;
        let mut out = Vec::with_capacity(inspections.len());
        for i in &inspections {
            let id: String = i.try_get("id")?;
            let mut defects = Vec::new();
            for r in rows.iter().filter(|r| r.try_get::<String, _>("inspection_id").is_ok_and(|x| x == id)) {
                defects.push(summary(r)?);
            }
            out.push(ElementInspection {
                inspection: name.site_name().inspection(id)?,
                display_name: i.try_get("display_name")?,
                start_time: i.try_get("start_time")?,
                defects,
            });
        }
        Ok(out)
    }

    /// The condition table of inspection `name`: one row per (element,
    /// defect type), elements by id, defects without an element last.
    pub async fn condition_table(&self, name: &InspectionName) -> Result<Vec<ConditionRow>> {
        self.get_inspection(name).await?;
        let sql = format!(
            "SELECT a.element_structure_id, a.element_id, a.defect_type, {AGG} FROM annotations a {QUANTITY} \
             WHERE a.site_id = $1 AND a.inspection_id = $2 \
             GROUP BY a.element_structure_id, a.element_id, a.defect_type \
             ORDER BY a.element_structure_id NULLS LAST, a.element_id NULLS LAST, a.defect_type"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.site())
            .bind(name.inspection())
            .fetch_all(&self.pool)
            .await?;
        let site = name.site_name();
        rows.iter()
            .map(|r| {
                let s: Option<String> = r.try_get("element_structure_id")?;
                let e: Option<String> = r.try_get("element_id")?;
                let element = s.zip(e).map(|(s, e)| site.structure(s)?.element(e)).transpose()?;
                Ok(ConditionRow { element, summary: summary(r)? })
            })
            .collect()
    }
}
