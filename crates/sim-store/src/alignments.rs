//! Alignments `sites/{site}/alignments/{alignment}` and the anchors each used
//! (`alignment_observations`), so "alignments that used anchor X" is a query.

use chrono::{DateTime, Utc};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::anchors::anchor_name;
use crate::db::{push_after, push_order};
use crate::error::{Error, Result, insert_error};
use crate::maps::map_name;
use crate::page::{Cursor, Page, PageRequest};
use crate::pose::Pose;

/// T_cq^cr for one anchor of an alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationRow {
    /// The anchor's map (in the alignment's site).
    pub anchor_map_id: String,
    pub anchor_id: String,
    pub query_in_anchor: Pose,
    pub inlier_count: i32,
}

/// A stored alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignmentRow {
    pub site_id: String,
    pub id: String,
    pub map_id: String,
    pub device_id: String,
    /// T_mq^mr.
    pub transform: Pose,
    /// T_cq^mq.
    pub query_local_pose: Option<Pose>,
    pub observations: Vec<ObservationRow>,
    pub inlier_count: i32,
    pub reprojection_rms_px: f64,
    pub version: i64,
    pub create_time: DateTime<Utc>,
    pub update_time: DateTime<Utc>,
}

/// Fields of a new alignment.
#[derive(Debug, Clone)]
pub struct NewAlignment {
    pub map_id: String,
    pub device_id: String,
    pub transform: Pose,
    pub query_local_pose: Option<Pose>,
    pub observations: Vec<ObservationRow>,
    pub inlier_count: i32,
    pub reprojection_rms_px: f64,
}

/// Filters of [`Store::list_alignments`].
#[derive(Debug, Clone, Default)]
pub struct AlignmentFilter {
    /// `(map_id, anchor_id)` of an anchor the alignment used.
    pub anchor: Option<(String, String)>,
    pub device_id: Option<String>,
}

const COLS: &str = "site_id, id, map_id, device_id, t_from_frame, t_to_frame, t_qw, t_qx, t_qy, t_qz, t_tx, t_ty, t_tz, \
    q_from_frame, q_to_frame, q_qw, q_qx, q_qy, q_qz, q_tx, q_ty, q_tz, inlier_count, reprojection_rms_px, \
    version, create_time, update_time";

/// `sites/{site}/alignments/{alignment}`.
pub fn alignment_name(site: &str, id: &str) -> String {
    format!("sites/{site}/alignments/{id}")
}

fn decode(row: &PgRow) -> Result<AlignmentRow> {
    Ok(AlignmentRow {
        site_id: row.try_get("site_id")?,
        id: row.try_get("id")?,
        map_id: row.try_get("map_id")?,
        device_id: row.try_get("device_id")?,
        transform: Pose::read(row, "t_")?,
        query_local_pose: Pose::read_opt(row, "q_")?,
        observations: Vec::new(),
        inlier_count: row.try_get("inlier_count")?,
        reprojection_rms_px: row.try_get("reprojection_rms_px")?,
        version: row.try_get("version")?,
        create_time: row.try_get("create_time")?,
        update_time: row.try_get("update_time")?,
    })
}

impl Store {
    async fn with_observations(&self, mut rows: Vec<AlignmentRow>) -> Result<Vec<AlignmentRow>> {
        let Some(site) = rows.first().map(|r| r.site_id.clone()) else { return Ok(rows) };
        let ids: Vec<String> = rows.iter().map(|r| r.id.clone()).collect();
        let obs = sqlx::query(
            "SELECT alignment_id, anchor_map_id, anchor_id, from_frame, to_frame, qw, qx, qy, qz, tx, ty, tz, \
             inlier_count FROM alignment_observations WHERE site_id = $1 AND alignment_id = ANY($2) \
             ORDER BY alignment_id, ordinal",
        )
        .bind(site)
        .bind(ids)
        .fetch_all(&self.pool)
        .await?;
        for o in &obs {
            let alignment: String = o.try_get("alignment_id")?;
            let ob = ObservationRow {
                anchor_map_id: o.try_get("anchor_map_id")?,
                anchor_id: o.try_get("anchor_id")?,
                query_in_anchor: Pose::read(o, "")?,
                inlier_count: o.try_get("inlier_count")?,
            };
            if let Some(r) = rows.iter_mut().find(|r| r.id == alignment) {
                r.observations.push(ob);
            }
        }
        Ok(rows)
    }

    async fn one_alignment(&self, row: &PgRow) -> Result<AlignmentRow> {
        let a = decode(row)?;
        self.with_observations(vec![a]).await?.pop().ok_or_else(|| Error::Corrupt("alignment vanished".into()))
    }

    /// Creates alignment `id` in `site` with its observations, in one
    /// transaction; idempotent on `request_id`.
    pub async fn create_alignment(
        &self,
        site: &str,
        id: &str,
        new: &NewAlignment,
        request_id: Option<&str>,
    ) -> Result<AlignmentRow> {
        let name = alignment_name(site, id);
        let (t, q) = (&new.transform, new.query_local_pose.as_ref());
        let mut tx = self.pool.begin().await?;
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO alignments (site_id, id, map_id, device_id, t_from_frame, t_to_frame, t_qw, t_qx, t_qy, \
             t_qz, t_tx, t_ty, t_tz, q_from_frame, q_to_frame, q_qw, q_qx, q_qy, q_qz, q_tx, q_ty, q_tz, \
             inlier_count, reprojection_rms_px, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, \
             $12, $13, $14, $15, $16, $17, $18, $19, $20, $21, $22, $23, $24, $25) \
             ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {COLS}"
        )))
        .bind(site)
        .bind(id)
        .bind(&new.map_id)
        .bind(&new.device_id)
        .bind(&t.from_frame)
        .bind(&t.to_frame)
        .bind(t.rotation[0])
        .bind(t.rotation[1])
        .bind(t.rotation[2])
        .bind(t.rotation[3])
        .bind(t.translation[0])
        .bind(t.translation[1])
        .bind(t.translation[2])
        .bind(q.map(|q| q.from_frame.clone()))
        .bind(q.map(|q| q.to_frame.clone()))
        .bind(q.map(|q| q.rotation[0]))
        .bind(q.map(|q| q.rotation[1]))
        .bind(q.map(|q| q.rotation[2]))
        .bind(q.map(|q| q.rotation[3]))
        .bind(q.map(|q| q.translation[0]))
        .bind(q.map(|q| q.translation[1]))
        .bind(q.map(|q| q.translation[2]))
        .bind(new.inlier_count)
        .bind(new.reprojection_rms_px)
        .bind(request_id)
        .fetch_optional(&mut *tx)
        .await
        .map_err(|e| insert_error(e, "alignment", &name, |_| Error::not_found("map", map_name(site, &new.map_id))))?;
        let Some(row) = row else {
            drop(tx);
            let row = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLS} FROM alignments WHERE site_id = $1 AND request_id = $2"
            )))
            .bind(site)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("alignment", name))?;
            return self.one_alignment(&row).await;
        };
        for (i, o) in new.observations.iter().enumerate() {
            let p = &o.query_in_anchor;
            sqlx::query(
                "INSERT INTO alignment_observations (site_id, alignment_id, ordinal, anchor_map_id, anchor_id, \
                 from_frame, to_frame, qw, qx, qy, qz, tx, ty, tz, inlier_count) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)",
            )
            .bind(site)
            .bind(id)
            .bind(i32::try_from(i).unwrap_or(i32::MAX))
            .bind(&o.anchor_map_id)
            .bind(&o.anchor_id)
            .bind(&p.from_frame)
            .bind(&p.to_frame)
            .bind(p.rotation[0])
            .bind(p.rotation[1])
            .bind(p.rotation[2])
            .bind(p.rotation[3])
            .bind(p.translation[0])
            .bind(p.translation[1])
            .bind(p.translation[2])
            .bind(o.inlier_count)
            .execute(&mut *tx)
            .await
            .map_err(|e| {
                insert_error(e, "observation", &name, |_| {
                    Error::not_found("anchor", anchor_name(site, &o.anchor_map_id, &o.anchor_id))
                })
            })?;
        }
        tx.commit().await?;
        self.one_alignment(&row).await
    }

    /// The alignment `site/id` with its observations.
    pub async fn get_alignment(&self, site: &str, id: &str) -> Result<AlignmentRow> {
        let row =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM alignments WHERE site_id = $1 AND id = $2")))
                .bind(site)
                .bind(id)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| Error::not_found("alignment", alignment_name(site, id)))?;
        self.one_alignment(&row).await
    }

    /// Lists the alignments of `site` matching `filter`.
    pub async fn list_alignments(
        &self,
        site: &str,
        filter: &AlignmentFilter,
        page: &PageRequest,
    ) -> Result<Page<AlignmentRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM alignments al WHERE site_id = "));
        qb.push_bind(site.to_string());
        if let Some(d) = &filter.device_id {
            qb.push(" AND device_id = ").push_bind(d.clone());
        }
        if let Some((m, a)) = &filter.anchor {
            qb.push(
                " AND EXISTS (SELECT 1 FROM alignment_observations o WHERE o.site_id = al.site_id \
                      AND o.alignment_id = al.id AND o.anchor_map_id = ",
            )
            .push_bind(m.clone())
            .push(" AND o.anchor_id = ")
            .push_bind(a.clone())
            .push(")");
        }
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        let mut page = Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] });
        page.items = self.with_observations(page.items).await?;
        Ok(page)
    }
}
