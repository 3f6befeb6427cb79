//! Inspections `sites/{site}/inspections/{inspection}`.

use chrono::{DateTime, Utc};
use sim_kit::names::{InSite, InspectionName, MapName, SiteName, StructureName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, delete_versioned, push_page, same_site, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};

/// A stored inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct InspectionRow {
    pub name: InspectionName,
    pub structure: StructureName,
    /// Map (in the same site) whose frame the annotations use.
    pub map: Option<MapName>,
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

/// Fields of a new inspection; its structure and map are in its site.
#[derive(Debug, Clone)]
pub struct NewInspection {
    pub structure: StructureName,
    pub map: Option<MapName>,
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
    pub structure: Option<StructureName>,
    pub map: Option<Option<MapName>>,
    pub display_name: Option<String>,
    pub description: Option<String>,
    pub state: Option<i32>,
    pub start_time: Option<Option<DateTime<Utc>>>,
    pub end_time: Option<Option<DateTime<Utc>>>,
}

/// Filters of [`Store::list_inspections`].
#[derive(Debug, Clone, Default)]
pub struct InspectionFilter {
    pub structure: Option<StructureName>,
    /// `start_time >= start_from`.
    pub start_from: Option<DateTime<Utc>>,
    /// `start_time < start_until`.
    pub start_until: Option<DateTime<Utc>>,
}

const COLS: &str = "site_id, id, structure_id, map_id, display_name, description, state, start_time, end_time, \
                    version, create_time, update_time";
const VERSION: &str = "SELECT version FROM inspections WHERE site_id = $1 AND id = $2";

fn decode(row: &PgRow) -> Result<InspectionRow> {
    let name = InspectionName::new(row.try_get::<String, _>("site_id")?, row.try_get::<String, _>("id")?)?;
    let site = name.site_name();
    Ok(InspectionRow {
        structure: site.structure(row.try_get::<String, _>("structure_id")?)?,
        map: row.try_get::<Option<String>, _>("map_id")?.map(|m| site.map(m)).transpose()?,
        name,
        display_name: row.try_get("display_name")?,
        description: row.try_get("description")?,
        state: row.try_get("state")?,
        start_time: row.try_get("start_time")?,
        end_time: row.try_get("end_time")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

/// What a foreign-key violation of an insert or update means.
fn fk_error(site: SiteName, structure: Option<StructureName>, map: Option<MapName>) -> impl Fn(&str) -> Error {
    move |constraint: &str| match (constraint, &structure, &map) {
        ("inspections_structure_fkey", Some(s), _) => Error::not_found("structure", s),
        ("inspections_map_fkey", _, Some(m)) => Error::not_found("map", m),
        _ => Error::not_found("site", &site),
    }
}

impl Store {
    /// Creates inspection `name`; idempotent on `request_id`.
    pub async fn create_inspection(
        &self,
        name: &InspectionName,
        new: &NewInspection,
        request_id: Option<&str>,
    ) -> Result<InspectionRow> {
        same_site(name, "structure", &new.structure)?;
        if let Some(m) = &new.map {
            same_site(name, "map", m)?;
        }
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO inspections (site_id, id, structure_id, map_id, display_name, description, state, \
             start_time, end_time, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) \
             ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {COLS}"
        )));
        let row = bind_key(q, name)
            .bind(new.structure.structure())
            .bind(new.map.as_ref().map(|m| m.map().to_string()))
            .bind(&new.display_name)
            .bind(&new.description)
            .bind(new.state)
            .bind(new.start_time)
            .bind(new.end_time)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| {
                insert_error(
                    e,
                    "inspection",
                    name,
                    fk_error(name.site_name(), Some(new.structure.clone()), new.map.clone()),
                )
            })?;
        let row = match row {
            Some(r) => r,
            None => sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLS} FROM inspections WHERE site_id = $1 AND request_id = $2"
            )))
            .bind(name.site())
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("inspection", name))?,
        };
        decode(&row)
    }

    /// The inspection `name`.
    pub async fn get_inspection(&self, name: &InspectionName) -> Result<InspectionRow> {
        let q =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM inspections WHERE site_id = $1 AND id = $2")));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("inspection", name))?;
        decode(&row)
    }

    /// The frame annotations of inspection `name` must use: its map's, if it
    /// has a map.
    pub(crate) async fn inspection_frame(&self, name: &InspectionName) -> Result<Option<String>> {
        match self.get_inspection(name).await?.map {
            Some(m) => Ok(Some(self.map_frame(&m).await?)),
            None => Ok(None),
        }
    }

    /// Lists the inspections of `site` matching `filter`.
    pub async fn list_inspections(
        &self,
        site: &SiteName,
        filter: &InspectionFilter,
        page: &PageRequest,
    ) -> Result<Page<InspectionRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM inspections WHERE site_id = "));
        qb.push_bind(site.site().to_string());
        if let Some(s) = &filter.structure {
            same_site(site, "structure", s)?;
            qb.push(" AND structure_id = ").push_bind(s.structure().to_string());
        }
        if let Some(t) = filter.start_from {
            qb.push(" AND start_time >= ").push_bind(t);
        }
        if let Some(t) = filter.start_until {
            qb.push(" AND start_time < ").push_bind(t);
        }
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.inspection().to_string()],
        }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_inspection(
        &self,
        name: &InspectionName,
        patch: &InspectionPatch,
        expected_version: i64,
    ) -> Result<InspectionRow> {
        if let Some(s) = &patch.structure {
            same_site(name, "structure", s)?;
        }
        if let Some(Some(m)) = &patch.map {
            same_site(name, "map", m)?;
        }
        let map = patch.map.clone().flatten();
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE inspections SET structure_id = COALESCE($3, structure_id), \
             map_id = CASE WHEN $4 THEN $5 ELSE map_id END, \
             display_name = COALESCE($6, display_name), description = COALESCE($7, description), \
             state = COALESCE($8, state), \
             start_time = CASE WHEN $9 THEN $10 ELSE start_time END, \
             end_time = CASE WHEN $11 THEN $12 ELSE end_time END, \
             version = version + 1, update_time = now() \
             WHERE site_id = $1 AND id = $2 AND ($13 = 0 OR version = $13) RETURNING {COLS}"
        )));
        let row = bind_key(q, name)
            .bind(patch.structure.as_ref().map(|s| s.structure().to_string()))
            .bind(patch.map.is_some())
            .bind(map.as_ref().map(|m| m.map().to_string()))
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
                insert_error(e, "inspection", name, fk_error(name.site_name(), patch.structure.clone(), map))
            })?;
        match row {
            Some(r) => decode(&r),
            None => Err(version_error(&self.pool, VERSION, name).await),
        }
    }

    /// Deletes an inspection and its annotations.
    pub async fn delete_inspection(&self, name: &InspectionName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM inspections WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)",
            VERSION,
            name,
            expected_version,
        )
        .await
    }
}
