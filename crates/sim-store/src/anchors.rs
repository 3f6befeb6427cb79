//! Anchors `sites/{site}/maps/{map}/anchors/{anchor}`. The camera centre (the
//! pose translation) is kept as a PointZ for "anchors near a point" queries.

use chrono::{DateTime, Utc};
use sim_geometry::NamedTransform;
use sim_kit::names::{AnchorName, MapName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, delete_versioned, push_page, version_error};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::pose;
use crate::wkb::P3;

/// Pinhole intrinsics as stored.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Pinhole {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: i32,
    pub height: i32,
    /// OpenCV (k1, k2, p1, p2, k3).
    pub distortion: Option<[f64; 5]>,
}

/// A stored anchor. `features` and `global_descriptor` are empty unless read
/// with `full = true`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorRow {
    pub name: AnchorName,
    /// T_cr^mr.
    pub pose: NamedTransform,
    pub camera: Pinhole,
    pub feature_type: i32,
    pub keypoint_count: i32,
    pub features: Vec<u8>,
    pub global_descriptor: Vec<f32>,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new anchor.
#[derive(Debug, Clone)]
pub struct NewAnchor {
    pub pose: NamedTransform,
    pub camera: Pinhole,
    pub feature_type: i32,
    pub keypoint_count: i32,
    pub features: Vec<u8>,
    pub global_descriptor: Vec<f32>,
}

/// Changes to an anchor; `None` leaves a field unchanged.
#[derive(Debug, Clone, Default)]
pub struct AnchorPatch {
    pub pose: Option<NamedTransform>,
    pub camera: Option<Pinhole>,
    pub feature_type: Option<i32>,
    pub keypoint_count: Option<i32>,
    pub features: Option<Vec<u8>>,
    pub global_descriptor: Option<Vec<f32>>,
}

const BASE: &str = "site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, pose_qz, \
    pose_tx, pose_ty, pose_tz, fx, fy, cx, cy, width, height, distortion, feature_type, keypoint_count, \
    version, create_time, update_time";

fn cols(full: bool) -> String {
    if full {
        format!("{BASE}, features, global_descriptor")
    } else {
        format!("{BASE}, '\\x'::bytea AS features, '{{}}'::real[] AS global_descriptor")
    }
}

const VERSION: &str = "SELECT version FROM anchors WHERE site_id = $1 AND map_id = $2 AND id = $3";

fn decode(row: &PgRow) -> Result<AnchorRow> {
    let d: Option<Vec<f64>> = row.try_get("distortion")?;
    let distortion = match d.as_deref() {
        None => None,
        Some([a, b, c, e, f]) => Some([*a, *b, *c, *e, *f]),
        Some(_) => return Err(Error::Corrupt("distortion must have 5 values".into())),
    };
    Ok(AnchorRow {
        name: AnchorName::new(
            row.try_get::<String, _>("site_id")?,
            row.try_get::<String, _>("map_id")?,
            row.try_get::<String, _>("id")?,
        )?,
        pose: pose::read(row, "pose_")?,
        camera: Pinhole {
            fx: row.try_get("fx")?,
            fy: row.try_get("fy")?,
            cx: row.try_get("cx")?,
            cy: row.try_get("cy")?,
            width: row.try_get("width")?,
            height: row.try_get("height")?,
            distortion,
        },
        feature_type: row.try_get("feature_type")?,
        keypoint_count: row.try_get("keypoint_count")?,
        features: row.try_get("features")?,
        global_descriptor: row.try_get("global_descriptor")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    /// Creates anchor `name`, whose pose maps into its map's frame; idempotent
    /// on `request_id`.
    pub async fn create_anchor(
        &self,
        name: &AnchorName,
        new: &NewAnchor,
        request_id: Option<&str>,
    ) -> Result<AnchorRow> {
        self.check_into_map("anchor.reference_pose", &new.pose, &name.map_name()).await?;
        let c = &new.camera;
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO anchors (site_id, map_id, id, pose_from_frame, pose_to_frame, pose_qw, pose_qx, pose_qy, \
             pose_qz, pose_tx, pose_ty, pose_tz, position, fx, fy, cx, cy, width, height, distortion, feature_type, \
             keypoint_count, features, global_descriptor, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, \
             $10, $11, $12, ST_MakePoint($10, $11, $12), $13, $14, $15, $16, $17, $18, $19, $20, $21, $22, $23, $24) \
             ON CONFLICT (site_id, map_id, request_id) DO NOTHING RETURNING {}",
            cols(true)
        )));
        let row = pose::bind(bind_key(q, name), Some(&new.pose))
            .bind(c.fx)
            .bind(c.fy)
            .bind(c.cx)
            .bind(c.cy)
            .bind(c.width)
            .bind(c.height)
            .bind(c.distortion.map(|d| d.to_vec()))
            .bind(new.feature_type)
            .bind(new.keypoint_count)
            .bind(&new.features)
            .bind(&new.global_descriptor)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "anchor", name, |_| Error::not_found("map", name.map_name())))?;
        if let Some(row) = row {
            return decode(&row);
        }
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM anchors WHERE site_id = $1 AND map_id = $2 AND request_id = $3",
            cols(true)
        )))
        .bind(name.site())
        .bind(name.map())
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("anchor", name))?;
        decode(&row)
    }

    /// The anchor `name`; features and descriptor only when `full`.
    pub async fn get_anchor(&self, name: &AnchorName, full: bool) -> Result<AnchorRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM anchors WHERE site_id = $1 AND map_id = $2 AND id = $3",
            cols(full)
        )));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("anchor", name))?;
        decode(&row)
    }

    /// Lists anchors of `map`, optionally only those whose camera centre lies
    /// within `radius` metres of `near`.
    pub async fn list_anchors(
        &self,
        map: &MapName,
        near: Option<(P3, f64)>,
        full: bool,
        page: &PageRequest,
    ) -> Result<Page<AnchorRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {} FROM anchors WHERE site_id = ", cols(full)));
        qb.push_bind(map.site().to_string()).push(" AND map_id = ").push_bind(map.map().to_string());
        if let Some(([x, y, z], r)) = near {
            qb.push(" AND ST_3DDWithin(position, ST_MakePoint(")
                .push_bind(x)
                .push(", ")
                .push_bind(y)
                .push(", ")
                .push_bind(z)
                .push("), ")
                .push_bind(r)
                .push(")");
        }
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.anchor().to_string()],
        }))
    }

    /// Applies `patch` if the version matches `expected_version` (0 = any).
    /// Returns the full anchor.
    pub async fn update_anchor(
        &self,
        name: &AnchorName,
        patch: &AnchorPatch,
        expected_version: i64,
    ) -> Result<AnchorRow> {
        if let Some(pose) = &patch.pose {
            self.check_into_map("anchor.reference_pose", pose, &name.map_name()).await?;
        }
        let c = patch.camera.clone().unwrap_or_default();
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE anchors SET \
             pose_from_frame = CASE WHEN $4 THEN $5 ELSE pose_from_frame END, \
             pose_to_frame = CASE WHEN $4 THEN $6 ELSE pose_to_frame END, \
             pose_qw = CASE WHEN $4 THEN $7 ELSE pose_qw END, pose_qx = CASE WHEN $4 THEN $8 ELSE pose_qx END, \
             pose_qy = CASE WHEN $4 THEN $9 ELSE pose_qy END, pose_qz = CASE WHEN $4 THEN $10 ELSE pose_qz END, \
             pose_tx = CASE WHEN $4 THEN $11 ELSE pose_tx END, pose_ty = CASE WHEN $4 THEN $12 ELSE pose_ty END, \
             pose_tz = CASE WHEN $4 THEN $13 ELSE pose_tz END, \
             position = CASE WHEN $4 THEN ST_MakePoint($11, $12, $13) ELSE position END, \
             fx = CASE WHEN $14 THEN $15 ELSE fx END, fy = CASE WHEN $14 THEN $16 ELSE fy END, \
             cx = CASE WHEN $14 THEN $17 ELSE cx END, cy = CASE WHEN $14 THEN $18 ELSE cy END, \
             width = CASE WHEN $14 THEN $19 ELSE width END, height = CASE WHEN $14 THEN $20 ELSE height END, \
             distortion = CASE WHEN $14 THEN $21 ELSE distortion END, \
             feature_type = COALESCE($22, feature_type), keypoint_count = COALESCE($23, keypoint_count), \
             features = COALESCE($24, features), global_descriptor = COALESCE($25, global_descriptor), \
             version = version + 1, update_time = now() \
             WHERE site_id = $1 AND map_id = $2 AND id = $3 AND ($26 = 0 OR version = $26) RETURNING {}",
            cols(true)
        )));
        let q = bind_key(q, name).bind(patch.pose.is_some());
        let row = pose::bind(q, patch.pose.as_ref())
            .bind(patch.camera.is_some())
            .bind(c.fx)
            .bind(c.fy)
            .bind(c.cx)
            .bind(c.cy)
            .bind(c.width)
            .bind(c.height)
            .bind(c.distortion.map(|d| d.to_vec()))
            .bind(patch.feature_type)
            .bind(patch.keypoint_count)
            .bind(patch.features.as_deref())
            .bind(patch.global_descriptor.as_deref())
            .bind(expected_version)
            .fetch_optional(&self.pool)
            .await?;
        match row {
            Some(row) => decode(&row),
            None => Err(version_error(&self.pool, VERSION, name).await),
        }
    }

    /// Deletes an anchor (and the alignment observations that used it).
    pub async fn delete_anchor(&self, name: &AnchorName, expected_version: i64) -> Result<()> {
        delete_versioned(
            &self.pool,
            "DELETE FROM anchors WHERE site_id = $1 AND map_id = $2 AND id = $3 AND ($4 = 0 OR version = $4)",
            VERSION,
            name,
            expected_version,
        )
        .await
    }
}
