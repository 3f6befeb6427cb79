//! Panoramas `sites/{site}/maps/{map}/panoramas/{panorama}`.

use chrono::{DateTime, Utc};
use sim_geometry::NamedTransform;
use sim_kit::names::{AssetName, MapName, PanoramaName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, delete_versioned, push_page};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::pose;

/// A stored panorama.
#[derive(Debug, Clone, PartialEq)]
pub struct PanoramaRow {
    pub name: PanoramaName,
    /// T_pano^mr.
    pub pose: NamedTransform,
    pub width: i32,
    pub height: i32,
    /// The equirectangular image (an asset of the same site), if stored.
    pub image_asset: Option<AssetName>,
    pub inlier_count: i32,
    pub capture_time: Option<DateTime<Utc>>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new panorama.
#[derive(Debug, Clone)]
pub struct NewPanorama {
    pub pose: NamedTransform,
    pub width: i32,
    pub height: i32,
    pub image_asset: Option<AssetName>,
    pub inlier_count: i32,
    pub capture_time: Option<DateTime<Utc>>,
}

const COLS: &str = "site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, pose_qz, \
    pose_tx, pose_ty, pose_tz, width, height, image_asset, inlier_count, capture_time, version, create_time, update_time";

fn decode(row: &PgRow) -> Result<PanoramaRow> {
    Ok(PanoramaRow {
        name: PanoramaName::new(
            row.try_get::<String, _>("site_id")?,
            row.try_get::<String, _>("map_id")?,
            row.try_get::<String, _>("id")?,
        )?,
        pose: pose::read(row, "pose_")?,
        width: row.try_get("width")?,
        height: row.try_get("height")?,
        image_asset: match row.try_get::<String, _>("image_asset")? {
            a if a.is_empty() => None,
            a => Some(AssetName::parse("image_asset", &a)?),
        },
        inlier_count: row.try_get("inlier_count")?,
        capture_time: row.try_get("capture_time")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    /// Creates panorama `name`, whose pose maps into its map's frame;
    /// idempotent on `request_id`.
    pub async fn create_panorama(
        &self,
        name: &PanoramaName,
        new: &NewPanorama,
        request_id: Option<&str>,
    ) -> Result<PanoramaRow> {
        self.check_into_map("panorama.pose", &new.pose, &name.map_name()).await?;
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO panoramas (site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, \
             pose_qz, pose_tx, pose_ty, pose_tz, position, width, height, image_asset, inlier_count, capture_time, \
             request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, ST_MakePoint($10, $11, $12), \
             $13, $14, $15, $16, $17, $18) ON CONFLICT (site_id, map_id, request_id) DO NOTHING RETURNING {COLS}"
        )));
        let row = pose::bind(bind_key(q, name), Some(&new.pose))
            .bind(new.width)
            .bind(new.height)
            .bind(new.image_asset.as_ref().map(ToString::to_string).unwrap_or_default())
            .bind(new.inlier_count)
            .bind(new.capture_time)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "panorama", name, |_| Error::not_found("map", name.map_name())))?;
        if let Some(row) = row {
            return decode(&row);
        }
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLS} FROM panoramas WHERE site_id = $1 AND map_id = $2 AND request_id = $3"
        )))
        .bind(name.site())
        .bind(name.map())
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("panorama", name))?;
        decode(&row)
    }

    /// The panorama `name`.
    pub async fn get_panorama(&self, name: &PanoramaName) -> Result<PanoramaRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLS} FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3"
        )));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("panorama", name))?;
        decode(&row)
    }

    /// Lists the panoramas of `map`.
    pub async fn list_panoramas(&self, map: &MapName, page: &PageRequest) -> Result<Page<PanoramaRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM panoramas WHERE site_id = "));
        qb.push_bind(map.site().to_string()).push(" AND map_id = ").push_bind(map.map().to_string());
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.panorama().to_string()],
        }))
    }

    /// Deletes a panorama.
    pub async fn delete_panorama(&self, name: &PanoramaName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            "SELECT version FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3",
            name,
            expected_version,
        )
        .await
    }
}
