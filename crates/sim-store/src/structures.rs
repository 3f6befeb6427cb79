//! Structures `sites/{site}/structures/{structure}` and their elements
//! `.../elements/{element}`.

use chrono::{DateTime, Utc};

use crate::Store;
use crate::db::{delete_versioned, push_after, push_order, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};

/// A stored structure.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct StructureRow {
    pub site_id: String,
    pub id: String,
    pub display_name: String,
    pub structure_type: String,
    pub description: String,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new structure; also the values of an update.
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
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ElementRow {
    pub site_id: String,
    pub structure_id: String,
    pub id: String,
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

/// `sites/{site}/structures/{structure}`.
pub fn structure_name(site: &str, id: &str) -> String {
    format!("sites/{site}/structures/{id}")
}

/// `sites/{site}/structures/{structure}/elements/{element}`.
pub fn element_name(site: &str, structure: &str, id: &str) -> String {
    format!("sites/{site}/structures/{structure}/elements/{id}")
}

impl Store {
    /// Creates structure `id` in `site`; idempotent on `request_id`.
    pub async fn create_structure(
        &self,
        site: &str,
        id: &str,
        new: &NewStructure,
        request_id: Option<&str>,
    ) -> Result<StructureRow> {
        let name = structure_name(site, id);
        let row = sqlx::query_as::<_, StructureRow>(
            "INSERT INTO structures (site_id, id, display_name, structure_type, description, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (site_id, request_id) DO NOTHING \
             RETURNING site_id, id, display_name, structure_type, description, version, create_time, update_time",
        )
        .bind(site)
        .bind(id)
        .bind(&new.display_name)
        .bind(&new.structure_type)
        .bind(&new.description)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "structure", &name, |_| Error::not_found("site", format!("sites/{site}"))))?;
        match row {
            Some(r) => Ok(r),
            None => sqlx::query_as(
                "SELECT site_id, id, display_name, structure_type, description, version, create_time, update_time \
                 FROM structures WHERE site_id = $1 AND request_id = $2",
            )
            .bind(site)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("structure", name)),
        }
    }

    /// The structure `site/id`.
    pub async fn get_structure(&self, site: &str, id: &str) -> Result<StructureRow> {
        sqlx::query_as(
            "SELECT site_id, id, display_name, structure_type, description, version, create_time, update_time \
             FROM structures WHERE site_id = $1 AND id = $2",
        )
        .bind(site)
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("structure", structure_name(site, id)))
    }

    /// Lists the structures of `site`.
    pub async fn list_structures(&self, site: &str, page: &PageRequest) -> Result<Page<StructureRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {S_COLS} FROM structures WHERE site_id = "));
        qb.push_bind(site.to_string());
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build_query_as::<StructureRow>().fetch_all(&self.pool).await?;
        Ok(Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_structure(
        &self,
        site: &str,
        id: &str,
        patch: &StructurePatch,
        expected_version: i64,
    ) -> Result<StructureRow> {
        let row = sqlx::query_as::<_, StructureRow>(
            "UPDATE structures SET display_name = COALESCE($3, display_name), \
             structure_type = COALESCE($4, structure_type), description = COALESCE($5, description), \
             version = version + 1, update_time = now() \
             WHERE site_id = $1 AND id = $2 AND ($6 = 0 OR version = $6) \
             RETURNING site_id, id, display_name, structure_type, description, version, create_time, update_time",
        )
        .bind(site)
        .bind(id)
        .bind(patch.display_name.as_deref())
        .bind(patch.structure_type.as_deref())
        .bind(patch.description.as_deref())
        .bind(expected_version)
        .fetch_optional(&self.pool)
        .await?;
        match row {
            Some(r) => Ok(r),
            None => Err(version_error(
                &self.pool,
                "SELECT version FROM structures WHERE site_id = $1 AND id = $2",
                &[site, id],
                "structure",
                structure_name(site, id),
            )
            .await),
        }
    }

    /// Deletes a structure with its elements, inspections and their annotations.
    pub async fn delete_structure(&self, site: &str, id: &str, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM structures WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)",
            "SELECT version FROM structures WHERE site_id = $1 AND id = $2",
            &[site, id],
            expected_version,
            "structure",
            structure_name(site, id),
        )
        .await
    }

    /// Creates element `id` of `site/structure`; idempotent on `request_id`.
    pub async fn create_element(
        &self,
        site: &str,
        structure: &str,
        id: &str,
        new: &NewElement,
        request_id: Option<&str>,
    ) -> Result<ElementRow> {
        let name = element_name(site, structure, id);
        let row = sqlx::query_as::<_, ElementRow>(
            "INSERT INTO elements (site_id, structure_id, id, display_name, element_type, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (site_id, structure_id, request_id) DO NOTHING \
             RETURNING site_id, structure_id, id, display_name, element_type, version, create_time, update_time",
        )
        .bind(site)
        .bind(structure)
        .bind(id)
        .bind(&new.display_name)
        .bind(&new.element_type)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| {
            insert_error(e, "element", &name, |_| Error::not_found("structure", structure_name(site, structure)))
        })?;
        match row {
            Some(r) => Ok(r),
            None => sqlx::query_as(
                "SELECT site_id, structure_id, id, display_name, element_type, version, create_time, update_time \
                 FROM elements WHERE site_id = $1 AND structure_id = $2 AND request_id = $3",
            )
            .bind(site)
            .bind(structure)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("element", name)),
        }
    }

    /// The element `site/structure/id`.
    pub async fn get_element(&self, site: &str, structure: &str, id: &str) -> Result<ElementRow> {
        sqlx::query_as(
            "SELECT site_id, structure_id, id, display_name, element_type, version, create_time, update_time \
             FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3",
        )
        .bind(site)
        .bind(structure)
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("element", element_name(site, structure, id)))
    }

    /// Lists the elements of `site/structure`.
    pub async fn list_elements(&self, site: &str, structure: &str, page: &PageRequest) -> Result<Page<ElementRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {E_COLS} FROM elements WHERE site_id = "));
        qb.push_bind(site.to_string()).push(" AND structure_id = ").push_bind(structure.to_string());
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build_query_as::<ElementRow>().fetch_all(&self.pool).await?;
        Ok(Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] }))
    }

    /// Deletes an element; annotations on it keep existing without an element.
    pub async fn delete_element(&self, site: &str, structure: &str, id: &str, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            "SELECT version FROM elements WHERE site_id = $1 AND structure_id = $2 AND id = $3",
            &[site, structure, id],
            expected_version,
            "element",
            element_name(site, structure, id),
        )
        .await
    }
}
