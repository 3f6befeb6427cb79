//! Maps `sites/{site}/maps/{map}` (with their assets, see [`crate::assets`]).

use chrono::{DateTime, Utc};
use sim_geometry::NamedTransform;
use sim_kit::names::{InSite, MapName, SiteName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::assets::{A_COLS, AssetRow};
use crate::db::{bind_key, push_page, version_error};
use crate::error::{Error, Result, insert_error};
use crate::georef::{self, GEO_COLS, Georeference};
use crate::page::{Cursor, Page, PageRequest};
use crate::wkb::P3;

/// A stored map with its assets.
#[derive(Debug, Clone, PartialEq)]
pub struct MapRow {
    pub name: MapName,
    pub display_name: String,
    /// `sim.v1.MapKind` value.
    pub kind: i32,
    /// Name of the map's coordinate frame.
    pub frame: String,
    /// `(min, max)` in `frame`.
    pub bounds: Option<(P3, P3)>,
    pub assets: Vec<AssetRow>,
    /// Where the map is on Earth, if known.
    pub georeference: Option<Georeference>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// New bounds of a map: `[min, max]` in `frame`, which must be the map's
/// frame (empty: unnamed, the map's frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bounds {
    pub frame: String,
    pub min: P3,
    pub max: P3,
}

/// Fields of a new map.
#[derive(Debug, Clone, Default)]
pub struct NewMap {
    pub display_name: String,
    pub kind: i32,
    pub frame: String,
    pub bounds: Option<Bounds>,
    pub georeference: Option<Georeference>,
}

/// Changes to a map; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct MapPatch {
    pub display_name: Option<String>,
    pub kind: Option<i32>,
    pub frame: Option<String>,
    pub bounds: Option<Option<Bounds>>,
    pub georeference: Option<Option<Georeference>>,
}

const COLS: &str = "site_id, id, display_name, kind, frame, bounds_min, bounds_max, version, create_time, update_time, \
    geo_latitude, geo_longitude, geo_height, geo_qw, geo_qx, geo_qy, geo_qz, geo_tx, geo_ty, geo_tz";
const VERSION: &str = "SELECT version FROM maps WHERE site_id = $1 AND id = $2";

/// `InvalidArgument` unless `bounds` are in the map frame `frame`.
fn check_bounds(bounds: Option<&Bounds>, frame: &str) -> Result<()> {
    match bounds {
        Some(b) if !b.frame.is_empty() && b.frame != frame => {
            Err(Error::invalid(format!("map.bounds.frame: {:?} differs from map.frame {frame:?}", b.frame)))
        }
        _ => Ok(()),
    }
}

fn decode(row: &PgRow) -> Result<MapRow> {
    let min: Option<Vec<f64>> = row.try_get("bounds_min")?;
    let max: Option<Vec<f64>> = row.try_get("bounds_max")?;
    let bounds = match (min.as_deref(), max.as_deref()) {
        (Some([a, b, c]), Some([d, e, f])) => Some(([*a, *b, *c], [*d, *e, *f])),
        (None, None) => None,
        _ => return Err(Error::Corrupt("map bounds must have 3 values".into())),
    };
    let frame: String = row.try_get("frame")?;
    Ok(MapRow {
        name: MapName::new(row.try_get::<String, _>("site_id")?, row.try_get::<String, _>("id")?)?,
        display_name: row.try_get("display_name")?,
        kind: row.try_get("kind")?,
        georeference: georef::decode(row, &frame)?,
        frame,
        bounds,
        assets: Vec::new(),
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    async fn with_assets(&self, mut maps: Vec<MapRow>) -> Result<Vec<MapRow>> {
        let Some(site) = maps.first().map(|m| m.name.site().to_string()) else { return Ok(maps) };
        let ids: Vec<String> = maps.iter().map(|m| m.name.map().to_string()).collect();
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {A_COLS} FROM map_assets WHERE site_id = $1 AND map_id = ANY($2) ORDER BY create_time, id"
        )))
        .bind(site)
        .bind(ids)
        .fetch_all(&self.pool)
        .await?;
        for row in &rows {
            let a = crate::assets::decode(row)?;
            if let Some(m) = maps.iter_mut().find(|m| m.name.map() == a.name.map()) {
                m.assets.push(a);
            }
        }
        Ok(maps)
    }

    async fn one_map(&self, row: PgRow) -> Result<MapRow> {
        let map = decode(&row)?;
        self.with_assets(vec![map]).await?.pop().ok_or_else(|| Error::Corrupt("map vanished".into()))
    }

    /// Creates map `name`; idempotent on `request_id`.
    pub async fn create_map(&self, name: &MapName, new: &NewMap, request_id: Option<&str>) -> Result<MapRow> {
        check_bounds(new.bounds.as_ref(), &new.frame)?;
        georef::check(new.georeference.as_ref(), &new.frame)?;
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO maps (site_id, id, display_name, kind, frame, bounds_min, bounds_max, request_id, {GEO_COLS}) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18) \
             ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {COLS}"
        )));
        let row = bind_key(row, name)
            .bind(&new.display_name)
            .bind(new.kind)
            .bind(&new.frame)
            .bind(new.bounds.as_ref().map(|b| b.min.to_vec()))
            .bind(new.bounds.as_ref().map(|b| b.max.to_vec()))
            .bind(request_id);
        let row = georef::bind(row, new.georeference.as_ref())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "map", name, |_| Error::not_found("site", name.site_name())))?;
        if let Some(row) = row {
            return self.one_map(row).await;
        }
        let row =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM maps WHERE site_id = $1 AND request_id = $2")))
                .bind(name.site())
                .bind(request_id)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| Error::not_found("map", name))?;
        self.one_map(row).await
    }

    /// The map `name` with its assets.
    pub async fn get_map(&self, name: &MapName) -> Result<MapRow> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM maps WHERE site_id = $1 AND id = $2")));
        let row = bind_key(row, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("map", name))?;
        self.one_map(row).await
    }

    /// The coordinate frame of map `name` (what anchors, panoramas,
    /// alignments and annotations placed in it must use).
    pub async fn map_frame(&self, name: &MapName) -> Result<String> {
        let q = sqlx::query("SELECT frame FROM maps WHERE site_id = $1 AND id = $2");
        let row = bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("map", name))?;
        Ok(row.try_get("frame")?)
    }

    /// `InvalidArgument` unless `pose` (the value of `field`) maps into the
    /// frame of `map`; NotFound without the map.
    pub(crate) async fn check_into_map(&self, field: &str, pose: &NamedTransform, map: &MapName) -> Result<()> {
        let frame = self.map_frame(map).await?;
        if pose.to_frame != frame {
            return Err(Error::invalid(format!(
                "{field}.to_frame: {:?} differs from the map frame {frame:?}",
                pose.to_frame
            )));
        }
        Ok(())
    }

    /// Lists the maps of `site` with their assets.
    pub async fn list_maps(&self, site: &SiteName, page: &PageRequest) -> Result<Page<MapRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM maps WHERE site_id = "));
        qb.push_bind(site.site().to_string());
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let maps = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        let mut page = Page::from_rows(maps, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.map().to_string()],
        });
        page.items = self.with_assets(page.items).await?;
        Ok(page)
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    pub async fn update_map(&self, name: &MapName, patch: &MapPatch, expected_version: i64) -> Result<MapRow> {
        let bounds = patch.bounds.clone().flatten();
        if let Some(b) = bounds.as_ref().filter(|b| !b.frame.is_empty()) {
            let frame = match &patch.frame {
                Some(f) => f.clone(),
                None => self.map_frame(name).await?,
            };
            check_bounds(Some(b), &frame)?;
        }
        let geo = patch.georeference.clone().flatten();
        if geo.is_some() || patch.frame.is_some() {
            let frame = match &patch.frame {
                Some(f) => f.clone(),
                None => self.map_frame(name).await?,
            };
            match &geo {
                Some(g) => georef::check(Some(g), &frame)?,
                None if patch.georeference.is_none() => {
                    if let Some(g) = self.get_map(name).await?.georeference {
                        georef::check(Some(&g), &frame).map_err(|_| {
                            Error::invalid("map.frame: the georeference maps the old frame; update both together")
                        })?;
                    }
                }
                None => {}
            }
        }
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE maps SET display_name = COALESCE($3, display_name), kind = COALESCE($4, kind), \
             frame = COALESCE($5, frame), bounds_min = CASE WHEN $6 THEN $7 ELSE bounds_min END, \
             bounds_max = CASE WHEN $6 THEN $8 ELSE bounds_max END, version = version + 1, update_time = now(), \
             geo_latitude = CASE WHEN $10 THEN $11 ELSE geo_latitude END, \
             geo_longitude = CASE WHEN $10 THEN $12 ELSE geo_longitude END, \
             geo_height = CASE WHEN $10 THEN $13 ELSE geo_height END, \
             geo_qw = CASE WHEN $10 THEN $14 ELSE geo_qw END, geo_qx = CASE WHEN $10 THEN $15 ELSE geo_qx END, \
             geo_qy = CASE WHEN $10 THEN $16 ELSE geo_qy END, geo_qz = CASE WHEN $10 THEN $17 ELSE geo_qz END, \
             geo_tx = CASE WHEN $10 THEN $18 ELSE geo_tx END, geo_ty = CASE WHEN $10 THEN $19 ELSE geo_ty END, \
             geo_tz = CASE WHEN $10 THEN $20 ELSE geo_tz END \
             WHERE site_id = $1 AND id = $2 AND ($9 = 0 OR version = $9) RETURNING {COLS}"
        )));
        let row = bind_key(row, name)
            .bind(patch.display_name.as_deref())
            .bind(patch.kind)
            .bind(patch.frame.as_deref())
            .bind(patch.bounds.is_some())
            .bind(bounds.as_ref().map(|b| b.min.to_vec()))
            .bind(bounds.as_ref().map(|b| b.max.to_vec()))
            .bind(expected_version)
            .bind(patch.georeference.is_some());
        let row = georef::bind(row, geo.as_ref()).fetch_optional(&self.pool).await?;
        match row {
            Some(row) => self.one_map(row).await,
            None => Err(version_error(&self.pool, VERSION, name).await),
        }
    }

    /// Deletes a map with its assets (rows and objects), anchors, panoramas and
    /// alignments.
    pub async fn delete_map(&self, name: &MapName, expected_version: i64) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        let keys: Vec<String> =
            sqlx::query_scalar("SELECT object_key FROM map_assets WHERE site_id = $1 AND map_id = $2")
                .bind(name.site())
                .bind(name.map())
                .fetch_all(&mut *tx)
                .await?;
        let done = sqlx::query("DELETE FROM maps WHERE site_id = $1 AND id = $2 AND ($3 = 0 OR version = $3)");
        let done = bind_key(done, name).bind(expected_version).execute(&mut *tx).await?;
        if done.rows_affected() == 0 {
            drop(tx);
            return Err(version_error(&self.pool, VERSION, name).await);
        }
        tx.commit().await?;
        crate::db::delete_objects(self.objects.as_ref(), keys).await;
        Ok(())
    }
}
