//! Maps `sites/{site}/maps/{map}` and their assets `.../assets/{asset}`.
//! Asset bytes live in the object store; a row is written only after the
//! object is committed.

use chrono::{DateTime, Utc};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{push_after, push_order, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::wkb::P3;

/// A stored map with its assets.
#[derive(Debug, Clone, PartialEq)]
pub struct MapRow {
    pub site_id: String,
    pub id: String,
    pub display_name: String,
    /// `sim.v1.MapKind` value.
    pub kind: i32,
    /// Name of the map's coordinate frame.
    pub frame: String,
    /// `(min, max)` in `frame`.
    pub bounds: Option<(P3, P3)>,
    pub assets: Vec<AssetRow>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// A stored asset's metadata.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct AssetRow {
    pub site_id: String,
    pub map_id: String,
    pub id: String,
    pub media_type: String,
    pub size_bytes: i64,
    pub sha256: String,
    pub object_key: String,
    pub create_time: DateTime<Utc>,
}

/// Fields of a new map.
#[derive(Debug, Clone, Default)]
pub struct NewMap {
    pub display_name: String,
    pub kind: i32,
    pub frame: String,
    pub bounds: Option<(P3, P3)>,
}

/// Changes to a map; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct MapPatch {
    pub display_name: Option<String>,
    pub kind: Option<i32>,
    pub frame: Option<String>,
    pub bounds: Option<Option<(P3, P3)>>,
}

/// Metadata of an uploaded asset whose bytes are committed under `object_key`.
#[derive(Debug, Clone, Default)]
pub struct NewAsset {
    pub media_type: String,
    pub size_bytes: i64,
    pub sha256: String,
    pub object_key: String,
}

const COLS: &str = "site_id, id, display_name, kind, frame, bounds_min, bounds_max, version, create_time, update_time";
const A_COLS: &str = "site_id, map_id, id, media_type, size_bytes, sha256, object_key, create_time";

/// `sites/{site}/maps/{map}`.
pub fn map_name(site: &str, id: &str) -> String {
    format!("sites/{site}/maps/{id}")
}

/// `sites/{site}/maps/{map}/assets/{asset}`.
pub fn asset_name(site: &str, map: &str, id: &str) -> String {
    format!("sites/{site}/maps/{map}/assets/{id}")
}

fn decode(row: &PgRow) -> Result<MapRow> {
    let min: Option<Vec<f64>> = row.try_get("bounds_min")?;
    let max: Option<Vec<f64>> = row.try_get("bounds_max")?;
    let bounds = match (min.as_deref(), max.as_deref()) {
        (Some([a, b, c]), Some([d, e, f])) => Some(([*a, *b, *c], [*d, *e, *f])),
        (None, None) => None,
        _ => return Err(Error::Corrupt("map bounds must have 3 values".into())),
    };
    Ok(MapRow {
        site_id: row.try_get("site_id")?,
        id: row.try_get("id")?,
        display_name: row.try_get("display_name")?,
        kind: row.try_get("kind")?,
        frame: row.try_get("frame")?,
        bounds,
        assets: Vec::new(),
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    async fn with_assets(&self, mut maps: Vec<MapRow>) -> Result<Vec<MapRow>> {
        let Some(site) = maps.first().map(|m| m.site_id.clone()) else { return Ok(maps) };
        let ids: Vec<String> = maps.iter().map(|m| m.id.clone()).collect();
        let assets: Vec<AssetRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "SELECT {A_COLS} FROM map_assets WHERE site_id = $1 AND map_id = ANY($2) ORDER BY create_time, id"
        )))
        .bind(site)
        .bind(ids)
        .fetch_all(&self.pool)
        .await?;
        for a in assets {
            if let Some(m) = maps.iter_mut().find(|m| m.id == a.map_id) {
                m.assets.push(a);
            }
        }
        Ok(maps)
    }

    async fn one_map(&self, row: PgRow) -> Result<MapRow> {
        let map = decode(&row)?;
        self.with_assets(vec![map]).await?.pop().ok_or_else(|| Error::Corrupt("map vanished".into()))
    }

    /// Creates map `id` in `site`; idempotent on `request_id`.
    pub async fn create_map(&self, site: &str, id: &str, new: &NewMap, request_id: Option<&str>) -> Result<MapRow> {
        let name = map_name(site, id);
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO maps (site_id, id, display_name, kind, frame, bounds_min, bounds_max, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {COLS}"
        )))
        .bind(site)
        .bind(id)
        .bind(&new.display_name)
        .bind(new.kind)
        .bind(&new.frame)
        .bind(new.bounds.map(|b| b.0.to_vec()))
        .bind(new.bounds.map(|b| b.1.to_vec()))
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "map", &name, |_| Error::not_found("site", format!("sites/{site}"))))?;
        if let Some(row) = row {
            return self.one_map(row).await;
        }
        let row =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM maps WHERE site_id = $1 AND request_id = $2")))
                .bind(site)
                .bind(request_id)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| Error::not_found("map", name))?;
        self.one_map(row).await
    }

    /// The map `site/id` with its assets.
    pub async fn get_map(&self, site: &str, id: &str) -> Result<MapRow> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM maps WHERE site_id = $1 AND id = $2")))
            .bind(site)
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("map", map_name(site, id)))?;
        self.one_map(row).await
    }

    /// Lists the maps of `site` with their assets.
    pub async fn list_maps(&self, site: &str, page: &PageRequest) -> Result<Page<MapRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM maps WHERE site_id = "));
        qb.push_bind(site.to_string());
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let maps = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        let mut page = Page::from_rows(maps, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] });
        page.items = self.with_assets(page.items).await?;
        Ok(page)
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_map(&self, site: &str, id: &str, patch: &MapPatch, expected_version: i64) -> Result<MapRow> {
        let bounds = patch.bounds.flatten();
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE maps SET display_name = COALESCE($3, display_name), kind = COALESCE($4, kind), \
             frame = COALESCE($5, frame), bounds_min = CASE WHEN $6 THEN $7 ELSE bounds_min END, \
             bounds_max = CASE WHEN $6 THEN $8 ELSE bounds_max END, version = version + 1, update_time = now() \
             WHERE site_id = $1 AND id = $2 AND ($9 = 0 OR version = $9) RETURNING {COLS}"
        )))
        .bind(site)
        .bind(id)
        .bind(patch.display_name.as_deref())
        .bind(patch.kind)
        .bind(patch.frame.as_deref())
        .bind(patch.bounds.is_some())
        .bind(bounds.map(|b| b.0.to_vec()))
        .bind(bounds.map(|b| b.1.to_vec()))
        .bind(expected_version)
        .fetch_optional(&self.pool)
        .await?;
        match row {
            Some(row) => self.one_map(row).await,
            None => Err(version_error(
                &self.pool,
                "SELECT version FROM maps WHERE site_id = $1 AND id = $2",
                &[site, id],
                "map",
                map_name(site, id),
            )
            .await),
        }
    }

    /// Deletes a map with its assets (rows and objects), anchors, panoramas and
    /// alignments.
    pub async fn delete_map(&self, site: &str, id: &str, expected_version: i64) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        let keys: Vec<String> =
            sqlx::query_scalar("SELECT object_key FROM map_assets WHERE site_id = $1 AND map_id = $2")
                .bind(site)
                .bind(id)
                .fetch_all(&mut *tx)
                .await?;
        let done = sqlx::query("DELETE FROM maps WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)")
            .bind(site)
            .bind(id)
            .bind(expected_version)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            drop(tx);
            return Err(version_error(
                &self.pool,
                "SELECT version FROM maps WHERE site_id = $1 AND id = $2",
                &[site, id],
                "map",
                map_name(site, id),
            )
            .await);
        }
        tx.commit().await?;
        crate::db::delete_objects(self.objects.as_ref(), keys).await;
        Ok(())
    }

    /// Records asset `id` of `site/map` whose bytes are already committed.
    /// Returns the row and whether it was created now (`false`: an earlier
    /// upload with the same `request_id` won, and `new.object_key` is unused).
    pub async fn create_asset(
        &self,
        site: &str,
        map: &str,
        id: &str,
        new: &NewAsset,
        request_id: Option<&str>,
    ) -> Result<(AssetRow, bool)> {
        let name = asset_name(site, map, id);
        let row = sqlx::query_as::<_, AssetRow>(
            "INSERT INTO map_assets (site_id, map_id, id, media_type, size_bytes, sha256, object_key, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT (site_id, map_id, request_id) DO NOTHING \
             RETURNING site_id, map_id, id, media_type, size_bytes, sha256, object_key, create_time",
        )
        .bind(site)
        .bind(map)
        .bind(id)
        .bind(&new.media_type)
        .bind(new.size_bytes)
        .bind(&new.sha256)
        .bind(&new.object_key)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| insert_error(e, "asset", &name, |_| Error::not_found("map", map_name(site, map))))?;
        if let Some(r) = row {
            return Ok((r, true));
        }
        let r = sqlx::query_as(
            "SELECT site_id, map_id, id, media_type, size_bytes, sha256, object_key, create_time \
             FROM map_assets WHERE site_id = $1 AND map_id = $2 AND request_id = $3",
        )
        .bind(site)
        .bind(map)
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("asset", name))?;
        Ok((r, false))
    }

    /// The asset `site/map/id`.
    pub async fn get_asset(&self, site: &str, map: &str, id: &str) -> Result<AssetRow> {
        sqlx::query_as(
            "SELECT site_id, map_id, id, media_type, size_bytes, sha256, object_key, create_time \
             FROM map_assets WHERE site_id = $1 AND map_id = $2 AND id = $3",
        )
        .bind(site)
        .bind(map)
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("asset", asset_name(site, map, id)))
    }
}
