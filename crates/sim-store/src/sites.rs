//! Sites: `sites/{site}`.

use chrono::{DateTime, Utc};
use sim_kit::names::SiteName;
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{push_page, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};

/// A WGS 84 position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLng {
    pub latitude: f64,
    pub longitude: f64,
}

/// A stored site.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteRow {
    pub name: SiteName,
    pub display_name: String,
    pub description: String,
    pub location: Option<LatLng>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new site.
#[derive(Debug, Clone, Default)]
pub struct NewSite {
    pub display_name: String,
    pub description: String,
    pub location: Option<LatLng>,
}

/// Changes to a site; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct SitePatch {
    pub display_name: Option<String>,
    pub description: Option<String>,
    /// `Some(None)` clears the location.
    pub location: Option<Option<LatLng>>,
}

macro_rules! cols {
    () => {
        "id, display_name, description, ST_Y(location::geometry) AS lat, ST_X(location::geometry) AS lng, \
         version, create_time, update_time"
    };
}

fn decode(row: &PgRow) -> Result<SiteRow> {
    let lat: Option<f64> = row.try_get("lat")?;
    let lng: Option<f64> = row.try_get("lng")?;
    Ok(SiteRow {
        name: SiteName::new(row.try_get::<String, _>("id")?)?,
        display_name: row.try_get("display_name")?,
        description: row.try_get("description")?,
        location: lat.zip(lng).map(|(latitude, longitude)| LatLng { latitude, longitude }),
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    /// Creates site `name`; idempotent on `request_id`.
    pub async fn create_site(&self, name: &SiteName, new: &NewSite, request_id: Option<&str>) -> Result<SiteRow> {
        let row = sqlx::query(concat!(
            "INSERT INTO sites (id, display_name, description, location, request_id) VALUES ($1, $2, $3, \
             CASE WHEN $4::float8 IS NULL THEN NULL ELSE ST_SetSRID(ST_MakePoint($5::float8, $4::float8), 4326)::geography END, $6) \
             ON CONFLICT (request_id) DO NOTHING RETURNING ",
            cols!()
        ))
        .bind(name.site())
        .bind(&new.display_name)
        .bind(&new.description)
        .bind(new.location.map(|l| l.latitude))
        .bind(new.location.map(|l| l.longitude))
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "site", name, |_| Error::invalid("site: invalid reference")))?;
        if let Some(row) = row {
            return decode(&row);
        }
        let row = sqlx::query(concat!("SELECT ", cols!(), " FROM sites WHERE request_id = $1"))
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("site", name))?;
        decode(&row)
    }

    /// The site `name`.
    pub async fn get_site(&self, name: &SiteName) -> Result<SiteRow> {
        let row = sqlx::query(concat!("SELECT ", cols!(), " FROM sites WHERE id = $1"))
            .bind(name.site())
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("site", name))?;
        decode(&row)
    }

    /// Lists sites, all of them (`only = None`) or those with the given ids.
    pub async fn list_sites(&self, only: Option<&[String]>, page: &PageRequest) -> Result<Page<SiteRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(concat!("SELECT ", cols!(), " FROM sites WHERE true"));
        if let Some(ids) = only {
            qb.push(" AND id = ANY(").push_bind(ids.to_vec()).push(")");
        }
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.site().to_string()],
        }))
    }

    /// Applies `patch` to site `name` if its version is `expected_version` (0 = any).
    pub async fn update_site(&self, name: &SiteName, patch: &SitePatch, expected_version: i64) -> Result<SiteRow> {
        let loc = patch.location.flatten();
        let row = sqlx::query(concat!(
            "UPDATE sites SET display_name = COALESCE($2, display_name), description = COALESCE($3, description), \
             location = CASE WHEN NOT $4 THEN location WHEN $5::float8 IS NULL THEN NULL \
             ELSE ST_SetSRID(ST_MakePoint($6::float8, $5::float8), 4326)::geography END, \
             version = version + 1, update_time = now() \
             WHERE id = $1 AND ($7 = 0 OR version = $7) RETURNING ",
            cols!()
        ))
        .bind(name.site())
        .bind(patch.display_name.as_deref())
        .bind(patch.description.as_deref())
        .bind(patch.location.is_some())
        .bind(loc.map(|l| l.latitude))
        .bind(loc.map(|l| l.longitude))
        .bind(expected_version)
        .fetch_optional(&self.pool)
        .await?;
        match row {
            Some(row) => decode(&row),
            None => Err(self.site_version_error(name).await),
        }
    }

    async fn site_version_error(&self, name: &SiteName) -> Error {
        version_error(&self.pool, "SELECT version FROM sites WHERE id = $1", name).await
    }

    /// Deletes site `name` and everything in it (structures, maps, assets, ...).
    pub async fn delete_site(&self, name: &SiteName, expected_version: i64) -> Result<()> {
        let id = name.site();
        let mut tx = self.pool.begin().await?;
        let keys: Vec<String> = sqlx::query_scalar("SELECT object_key FROM map_assets WHERE site_id = $1")
            .bind(id)
            .fetch_all(&mut *tx)
            .await?;
        let done = sqlx::query("DELETE FROM sites WHERE id = $1 AND ($2 = 0 OR version = $2)")
            .bind(id)
            .bind(expected_version)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            drop(tx);
            return Err(self.site_version_error(name).await);
        }
        tx.commit().await?;
        crate::db::delete_objects(self.objects.as_ref(), keys).await;
        Ok(())
    }
}
