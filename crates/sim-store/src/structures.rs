//! Structures `sites/{site}/structures/{structure}` and their elements
//! `.../elements/{element}`.

use chrono::{DateTime, Utc};
use sim_kit::names::{ElementName, InSite, SiteName, StructureName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, delete_versioned, push_page, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};

/// A stored structure.
#[derive(Debug, Clone, PartialEq)]
pub struct StructureRow {
    pub name: StructureName,
    pub display_name: String,
    pub structure_type: String,
    pub description: String,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new structure.
#[derive(Debug, Clone, Default)]
pub struct NewStructure {
    pub display_name: String,
    pub structure_type: String,
    pub description: String,
}

/// Changes to a structure; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct StructurePatch {
    pub display_name: Option<String>,
    pub structure_type: Option<String>,
    pub description: Option<String>,
}

/// A stored element.
#[derive(Debug, Clone, PartialEq)]
pub struct ElementRow {
    pub name: ElementName,
    pub display_name: String,
    pub element_type: String,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new element.
#[derive(Debug, Clone, Default)]
pub struct NewElement {
    pub display_name: String,
    pub element_type: String,
}

const S_COLS: &str = "site_id, id, display_name, structure_type, description, version, create_time, update_time";
const E_COLS: &str = "site_id, structure_id, id, display_name, element_type, version, create_time, update_time";
const S_VERSION: &str = "SELECT version FROM structures WHERE site_id = $1 AND id = $2";

fn structure(row: &PgRow) -> Result<StructureRow> {
    Ok(StructureRow {
        name: StructureName::new(row.try_get::<String, _>("site_id")?, row.try_get::<String, _>("id")?)?,
        display_name: row.try_get("display_name")?,
        structure_type: row.try_get("structure_type")?,
        description: row.try_get("description")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

fn element(row: &PgRow) -> Result<ElementRow> {
    Ok(ElementRow {
        name: ElementName::new(
            row.try_get::<String, _>("site_id")?,
            row.try_get::<String, _>("structure_id")?,
            row.try_get::<String, _>("id")?,
        )?,
        display_name: row.try_get("display_name")?,
        element_type: row.try_get("element_type")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    /// Creates structure `name`; idempotent on `request_id`.
    pub async fn create_structure(
        &self,
        name: &StructureName,
        new: &NewStructure,
        request_id: Option<&str>,
    ) -> Result<StructureRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO structures (site_id, id, display_name, structure_type, description, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {S_COLS}"
        )));
        let row = bind_key(q, name)
            .bind(&new.display_name)
            .bind(&new.structure_type)
            .bind(&new.description)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "structure", name, |_| Error::not_found("site", name.site_name())))?;
        let row = match row {
            Some(r) => r,
            None => sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {S_COLS} FROM structures WHERE site_id = $1 AND request_id = $2"
            )))
            .bind(name.site())
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("structure", name))?,
        };
        structure(&row)
    }

    /// The structure `name`.
    pub async fn get_structure(&self, name: &StructureName) -> Result<StructureRow> {
        let q =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {S_COLS} FROM structures WHERE site_id = $1 AND id = $2")));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("structure", name))?;
        structure(&row)
    }

    /// Lists the structures of `site`.
    pub async fn list_structures(&self, site: &SiteName, page: &PageRequest) -> Result<Page<StructureRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {S_COLS} FROM structures WHERE site_id = "));
        qb.push_bind(site.site().to_string());
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(structure).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.structure().to_string()],
        }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_structure(
        &self,
        name: &StructureName,
        patch: &StructurePatch,
        expected_version: i64,
    ) -> Result<StructureRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE structures SET display_name = COALESCE($3, display_name), \
             structure_type = COALESCE($4, structure_type), description = COALESCE($5, description), \
             version = version + 1, update_time = now() \
             WHERE site_id = $1 AND id = $2 AND ($6 = 0 OR version = $6) RETURNING {S_COLS}"
        )));
        let row = bind_key(q, name)
            .bind(patch.display_name.as_deref())
            .bind(patch.structure_type.as_deref())
            .bind(patch.description.as_deref())
            .bind(expected_version)
            .fetch_optional(&self.pool)
            .await?;
        match row {
            Some(r) => structure(&r),
            None => Err(version_error(&self.pool, S_VERSION, name).await),
        }
    }

    /// Deletes a structure with its elements, inspections and their annotations.
    pub async fn delete_structure(&self, name: &StructureName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM structures WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)",
            S_VERSION,
            name,
            expected_version,
        )
        .await
    }

    /// Creates element `name`; idempotent on `request_id`.
    pub async fn create_element(
        &self,
        name: &ElementName,
        new: &NewElement,
        request_id: Option<&str>,
    ) -> Result<ElementRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO elements (site_id, structure_id, id, display_name, element_type, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (site_id, structure_id, request_id) DO NOTHING \
             RETURNING {E_COLS}"
        )));
        let row = bind_key(q, name)
            .bind(&new.display_name)
            .bind(&new.element_type)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "element", name, |_| Error::not_found("structure", name.structure_name())))?;
        let row = match row {
            Some(r) => r,
            None => sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {E_COLS} FROM elements WHERE site_id = $1 AND structure_id = $2 AND request_id = $3"
            )))
            .bind(name.site())
            .bind(name.structure())
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("element", name))?,
        };
        element(&row)
    }

    /// The element `name`.
    pub async fn get_element(&self, name: &ElementName) -> Result<ElementRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {E_COLS} FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3"
        )));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("element", name))?;
        element(&row)
    }

    /// Lists the elements of `structure`.
    pub async fn list_elements(&self, structure: &StructureName, page: &PageRequest) -> Result<Page<ElementRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {E_COLS} FROM elements WHERE site_id = "));
        qb.push_bind(structure.site().to_string())
            .push(" AND structure_id = ")
            .push_bind(structure.structure().to_string());
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(element).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.element().to_string()],
        }))
    }

    /// Deletes an element; annotations on it keep existing without an element.
    pub async fn delete_element(&self, name: &ElementName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            "SELECT version FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3",
            name,
            expected_version,
        )
        .await
    }
}
