//! Panoramas `sites/{site}/maps/{map}/panoramas/{panorama}`.

use chrono::{DateTime, Utc};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{delete_versioned, push_after, push_order};
use crate::error::{Error, Result, insert_error};
use crate::maps::map_name;
use crate::page::{Cursor, Page, PageRequest};
use crate::pose::Pose;

/// A stored panorama.
#[derive(Debug, Clone, PartialEq)]
pub struct PanoramaRow {
    pub site_id: String,
    pub map_id: String,
    pub id: String,
    /// T_pano^mr.
    pub pose: Pose,
    pub width: i32,
    pub height: i32,
    pub image_asset: String,
    pub inlier_count: i32,
    pub capture_time: Option<DateTime<Utc>>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new panorama.
#[derive(Debug, Clone)]
pub struct NewPanorama {
    pub pose: Pose,
    pub width: i32,
    pub height: i32,
    pub image_asset: String,
    pub inlier_count: i32,
    pub capture_time: Option<DateTime<Utc>>,
}

const COLS: &str = "site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, pose_qz, \
    pose_tx, pose_ty, pose_tz, width, height, image_asset, inlier_count, capture_time, version, create_time, update_time";

/// `sites/{site}/maps/{map}/panoramas/{panorama}`.
pub fn panorama_name(site: &str, map: &str, id: &str) -> String {
    format!("sites/{site}/maps/{map}/panoramas/{id}")
}

fn decode(row: &PgRow) -> Result<PanoramaRow> {
    Ok(PanoramaRow {
        site_id: row.try_get("site_id")?,
        map_id: row.try_get("map_id")?,
        id: row.try_get("id")?,
        pose: Pose::read(row, "pose_")?,
        width: row.try_get("width")?,
        height: row.try_get("height")?,
        image_asset: row.try_get("image_asset")?,
        inlier_count: row.try_get("inlier_count")?,
        capture_time: row.try_get("capture_time")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    /// Creates panorama `id` of `site/map`; idempotent on `request_id`.
    pub async fn create_panorama(
        &self,
        site: &str,
        map: &str,
        id: &str,
        new: &NewPanorama,
        request_id: Option<&str>,
    ) -> Result<PanoramaRow> {
        let name = panorama_name(site, map, id);
        let p = &new.pose;
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO panoramas (site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, \
             pose_qz, pose_tx, pose_ty, pose_tz, position, width, height, image_asset, inlier_count, capture_time, \
             request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, ST_MakePoint($10, $11, $12), \
             $13, $14, $15, $16, $17, $18) ON CONFLICT (site_id, map_id, request_id) DO NOTHING RETURNING {COLS}"
        )))
        .bind(site)
        .bind(map)
        .bind(id)
        .bind(&p.from_frame)
        .bind(&p.to_frame)
        .bind(p.rotation[0])
        .bind(p.rotation[1])
        .bind(p.rotation[2])
        .bind(p.rotation[3])
        .bind(p.translation[0])
        .bind(p.translation[1])
        .bind(p.translation[2])
        .bind(new.width)
        .bind(new.height)
        .bind(&new.image_asset)
        .bind(new.inlier_count)
        .bind(new.capture_time)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "panorama", &name, |_| Error::not_found("map", map_name(site, map))))?;
        if let Some(row) = row {
            return decode(&row);
        }
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLS} FROM panoramas WHERE site_id = $1 AND map_id = $2 AND request_id = $3"
        )))
        .bind(site)
        .bind(map)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("panorama", name))?;
        decode(&row)
    }

    /// The panorama `site/map/id`.
    pub async fn get_panorama(&self, site: &str, map: &str, id: &str) -> Result<PanoramaRow> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLS} FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3"
        )))
        .bind(site)
        .bind(map)
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("panorama", panorama_name(site, map, id)))?;
        decode(&row)
    }

    /// Lists the panoramas of `site/map`.
    pub async fn list_panoramas(&self, site: &str, map: &str, page: &PageRequest) -> Result<Page<PanoramaRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM panoramas WHERE site_id = "));
        qb.push_bind(site.to_string()).push(" AND map_id = ").push_bind(map.to_string());
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] }))
    }

    /// Deletes a panorama.
    pub async fn delete_panorama(&self, site: &str, map: &str, id: &str, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            "SELECT version FROM panoramas WHERE site_id = $1 AND map_id = $2 AND id = $3",
            &[site, map, id],
            expected_version,
            "panorama",
            panorama_name(site, map, id),
        )
        .await
    }
}
