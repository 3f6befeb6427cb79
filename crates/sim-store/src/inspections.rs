//! Inspections `sites/{site}/inspections/{inspection}`.

use chrono::{DateTime, Utc};

use crate::Store;
use crate::db::{delete_versioned, push_after, push_order, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::structures::structure_name;

/// A stored inspection.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct InspectionRow {
    pub site_id: String,
    pub id: String,
    pub structure_id: String,
    /// Map (in the same site) whose frame the annotations use.
    pub map_id: Option<String>,
    pub display_name: String,
    pub description: String,
    /// `sim.v1.InspectionState` value.
    pub state: i32,
    pub start_time: Option<DateTime<Utc>>,
    pub end_time: Option<DateTime<Utc>>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new inspection.
#[derive(Debug, Clone, Default)]
pub struct NewInspection {
    pub structure_id: String,
    pub map_id: Option<String>,
    pub display_name: String,
    pub description: String,
    pub state: i32,
    pub start_time: Option<DateTime<Utc>>,
    pub end_time: Option<DateTime<Utc>>,
}

/// Changes to an inspection; `None` leaves a field unchanged, `Some(None)`
/// clears an optional one.
#[derive(Debug, Clone, Default)]
pub struct InspectionPatch {
    pub structure_id: Option<String>,
    pub map_id: Option<Option<String>>,
    pub display_name: Option<String>,
    pub description: Option<String>,
    pub state: Option<i32>,
    pub start_time: Option<Option<DateTime<Utc>>>,
    pub end_time: Option<Option<DateTime<Utc>>>,
}

/// Filters of [`Store::list_inspections`].
#[derive(Debug, Clone, Default)]
pub struct InspectionFilter {
    pub structure_id: Option<String>,
    /// `start_time >= start_from`.
    pub start_from: Option<DateTime<Utc>>,
    /// `start_time < start_until`.
    pub start_until: Option<DateTime<Utc>>,
}

const COLS: &str = "site_id, id, structure_id, map_id, display_name, description, state, start_time, end_time, \
                    version, create_time, update_time";

/// `sites/{site}/inspections/{inspection}`.
pub fn inspection_name(site: &str, id: &str) -> String {
    format!("sites/{site}/inspections/{id}")
}

fn fk_error(site: &str, structure: &str, map: Option<&str>) -> impl Fn(&str) -> Error {
    let (site, structure, map) = (site.to_string(), structure.to_string(), map.unwrap_or("").to_string());
    move |constraint: &str| match constraint {
        "inspections_structure_fkey" => Error::not_found("structure", structure_name(&site, &structure)),
        "inspections_map_fkey" => Error::not_found("map", format!("sites/{site}/maps/{map}")),
        _ => Error::not_found("site", format!("sites/{site}")),
    }
}

impl Store {
    /// Creates inspection `id` in `site`; idempotent on `request_id`.
    pub async fn create_inspection(
        &self,
        site: &str,
        id: &str,
        new: &NewInspection,
        request_id: Option<&str>,
    ) -> Result<InspectionRow> {
        let name = inspection_name(site, id);
        let row = sqlx::query_as::<_, InspectionRow>(
            "INSERT INTO inspections (site_id, id, structure_id, map_id, display_name, description, state, \
             start_time, end_time, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) \
             ON CONFLICT (site_id, request_id) DO NOTHING RETURNING site_id, id, structure_id, map_id, display_name, \
             description, state, start_time, end_time, version, create_time, update_time",
        )
        .bind(site)
        .bind(id)
        .bind(&new.structure_id)
        .bind(new.map_id.as_deref())
        .bind(&new.display_name)
        .bind(&new.description)
        .bind(new.state)
        .bind(new.start_time)
        .bind(new.end_time)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "inspection", &name, fk_error(site, &new.structure_id, new.map_id.as_deref())))?;
        match row {
            Some(r) => Ok(r),
            None => sqlx::query_as(
                "SELECT site_id, id, structure_id, map_id, display_name, description, state, start_time, end_time, \
                 version, create_time, update_time FROM inspections WHERE site_id = $1 AND request_id = $2",
            )
            .bind(site)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("inspection", name)),
        }
    }

    /// The inspection `site/id`.
    pub async fn get_inspection(&self, site: &str, id: &str) -> Result<InspectionRow> {
        sqlx::query_as(
            "SELECT site_id, id, structure_id, map_id, display_name, description, state, start_time, end_time, \
             version, create_time, update_time FROM inspections WHERE site_id = $1 AND id = $2",
        )
        .bind(site)
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("inspection", inspection_name(site, id)))
    }

    /// Lists the inspections of `site` matching `filter`.
    pub async fn list_inspections(
        &self,
        site: &str,
        filter: &InspectionFilter,
        page: &PageRequest,
    ) -> Result<Page<InspectionRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM inspections WHERE site_id = "));
        qb.push_bind(site.to_string());
        if let Some(s) = &filter.structure_id {
            qb.push(" AND structure_id = ").push_bind(s.clone());
        }
        if let Some(t) = filter.start_from {
            qb.push(" AND start_time >= ").push_bind(t);
        }
        if let Some(t) = filter.start_until {
            qb.push(" AND start_time < ").push_bind(t);
        }
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build_query_as::<InspectionRow>().fetch_all(&self.pool).await?;
        Ok(Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_inspection(
        &self,
        site: &str,
        id: &str,
        patch: &InspectionPatch,
        expected_version: i64,
    ) -> Result<InspectionRow> {
        let structure = patch.structure_id.clone().unwrap_or_default();
        let map = patch.map_id.clone().flatten();
        let row = sqlx::query_as::<_, InspectionRow>(
            "UPDATE inspections SET structure_id = COALESCE($3, structure_id), \
             map_id = CASE WHEN $4 THEN $5 ELSE map_id END, \
             display_name = COALESCE($6, display_name), description = COALESCE($7, description), \
             state = COALESCE($8, state), \
             start_time = CASE WHEN $9 THEN $10 ELSE start_time END, \
             end_time = CASE WHEN $11 THEN $12 ELSE end_time END, \
             version = version + 1, update_time = now() \
             WHERE site_id = $1 AND id = $2 AND ($13 = 0 OR version = $13) \
             RETURNING site_id, id, structure_id, map_id, display_name, description, state, start_time, end_time, \
             version, create_time, update_time",
        )
        .bind(site)
        .bind(id)
        .bind(patch.structure_id.as_deref())
        .bind(patch.map_id.is_some())
        .bind(map.as_deref())
        .bind(patch.display_name.as_deref())
        .bind(patch.description.as_deref())
        .bind(patch.state)
        .bind(patch.start_time.is_some())
        .bind(patch.start_time.flatten())
        .bind(patch.end_time.is_some())
        .bind(patch.end_time.flatten())
        .bind(expected_version)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| {
            insert_error(e, "inspection", &inspection_name(site, id), fk_error(site, &structure, map.as_deref()))
        })?;
        match row {
            Some(r) => Ok(r),
            None => Err(version_error(
                &self.pool,
                "SELECT version FROM inspections WHERE site_id = $1 AND id = $2",
                &[site, id],
                "inspection",
                inspection_name(site, id),
            )
            .await),
        }
    }

    /// Deletes an inspection and its annotations.
    pub async fn delete_inspection(&self, site: &str, id: &str, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM inspections WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)",
            "SELECT version FROM inspections WHERE site_id = $1 AND id = $2",
            &[site, id],
            expected_version,
            "inspection",
            inspection_name(site, id),
        )
        .await
    }
}
