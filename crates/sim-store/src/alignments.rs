//! Alignments `sites/{site}/alignments/{alignment}` and the anchors each used
//! (`alignment_observations`), so "alignments that used anchor X" is a query.

use chrono::{DateTime, Utc};
use sim_geometry::NamedTransform;
use sim_kit::names::{AlignmentName, AnchorName, InSite, MapName, SiteName};
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{bind_key, push_page, same_site};
use crate::error::{Error, Result, insert_error};
use crate::page::{Cursor, Page, PageRequest};
use crate::pose;

/// T_cq^cr for one anchor of an alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationRow {
    /// The anchor (in the alignment's site).
    pub anchor: AnchorName,
    pub query_in_anchor: NamedTransform,
    pub inlier_count: i32,
}

/// A stored alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignmentRow {
    pub name: AlignmentName,
    /// The reference map (in the alignment's site).
    pub map: MapName,
    pub device_id: String,
    /// T_mq^mr.
    pub transform: NamedTransform,
    /// T_cq^mq.
    pub query_local_pose: Option<NamedTransform>,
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
    pub map: MapName,
    pub device_id: String,
    pub transform: NamedTransform,
    pub query_local_pose: Option<NamedTransform>,
    pub observations: Vec<ObservationRow>,
    pub inlier_count: i32,
    pub reprojection_rms_px: f64,
}

/// Filters of [`Store::list_alignments`].
#[derive(Debug, Clone, Default)]
pub struct AlignmentFilter {
    /// An anchor (of the site listed) the alignment used.
    pub anchor: Option<AnchorName>,
    pub device_id: Option<String>,
}

const COLS: &str = "site_id, id, map_id, device_id, t_from_frame, t_to_frame, t_qw, t_qx, t_qy, t_qz, t_tx, t_ty, t_tz, \
    q_from_frame, q_to_frame, q_qw, q_qx, q_qy, q_qz, q_tx, q_ty, q_tz, inlier_count, reprojection_rms_px, \
    version, create_time, update_time";

fn decode(row: &PgRow) -> Result<AlignmentRow> {
    let name = AlignmentName::new(row.try_get::<String, _>("site_id")?, row.try_get::<String, _>("id")?)?;
    Ok(AlignmentRow {
        map: name.site_name().map(row.try_get::<String, _>("map_id")?)?,
        name,
        device_id: row.try_get("device_id")?,
        transform: pose::read(row, "t_")?,
        query_local_pose: pose::read_opt(row, "q_")?,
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
        let Some(site) = rows.first().map(|r| r.name.site_name()) else { return Ok(rows) };
        let ids: Vec<String> = rows.iter().map(|r| r.name.alignment().to_string()).collect();
        let obs = sqlx::query(
            "SELECT alignment_id, anchor_map_id, anchor_id, from_frame, to_frame, qw, qx, qy, qz, tx, ty, tz, \
             inlier_count FROM alignment_observations WHERE site_id = $1 AND alignment_id = ANY($2) \
             ORDER BY alignment_id, ordinal",
        )
        .bind(site.site())
        .bind(ids)
        .fetch_all(&self.pool)
        .await?;
        for o in &obs {
            let alignment: String = o.try_get("alignment_id")?;
            let ob = ObservationRow {
                anchor: site
                    .map(o.try_get::<String, _>("anchor_map_id")?)?
                    .anchor(o.try_get::<String, _>("anchor_id")?)?,
                query_in_anchor: pose::read(o, "")?,
                inlier_count: o.try_get("inlier_count")?,
            };
            if let Some(r) = rows.iter_mut().find(|r| r.name.alignment() == alignment) {
                r.observations.push(ob);
            }
        }
        Ok(rows)
    }

    async fn one_alignment(&self, row: &PgRow) -> Result<AlignmentRow> {
        let a = decode(row)?;
        self.with_observations(vec![a]).await?.pop().ok_or_else(|| Error::Corrupt("alignment vanished".into()))
    }

    /// Creates alignment `name` with its observations, in one transaction; its
    /// transform maps into the frame of its map. Idempotent on `request_id`.
    pub async fn create_alignment(
        &self,
        name: &AlignmentName,
        new: &NewAlignment,
        request_id: Option<&str>,
    ) -> Result<AlignmentRow> {
        same_site(name, "map", &new.map)?;
        for o in &new.observations {
            same_site(name, "anchor", &o.anchor)?;
        }
        self.check_into_map("alignment.transform", &new.transform, &new.map).await?;
        let mut tx = self.pool.begin().await?;
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO alignments (site_id, id, map_id, device_id, t_from_frame, t_to_frame, t_qw, t_qx, t_qy, \
             t_qz, t_tx, t_ty, t_tz, q_from_frame, q_to_frame, q_qw, q_qx, q_qy, q_qz, q_tx, q_ty, q_tz, \
             inlier_count, reprojection_rms_px, request_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, \
             $12, $13, $14, $15, $16, $17, $18, $19, $20, $21, $22, $23, $24, $25) \
             ON CONFLICT (site_id, request_id) DO NOTHING RETURNING {COLS}"
        )));
        let q = bind_key(q, name).bind(new.map.map()).bind(&new.device_id);
        let row = pose::bind(pose::bind(q, Some(&new.transform)), new.query_local_pose.as_ref())
            .bind(new.inlier_count)
            .bind(new.reprojection_rms_px)
            .bind(request_id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(|e| insert_error(e, "alignment", name, |_| Error::not_found("map", &new.map)))?;
        let Some(row) = row else {
            drop(tx);
            let row = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLS} FROM alignments WHERE site_id = $1 AND request_id = $2"
            )))
            .bind(name.site())
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::not_found("alignment", name))?;
            return self.one_alignment(&row).await;
        };
        for (i, o) in new.observations.iter().enumerate() {
            let q = sqlx::query(
                "INSERT INTO alignment_observations (site_id, alignment_id, ordinal, anchor_map_id, anchor_id, \
                 from_frame, to_frame, qw, qx, qy, qz, tx, ty, tz, inlier_count) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)",
            );
            let q = bind_key(q, name)
                .bind(i32::try_from(i).unwrap_or(i32::MAX))
                .bind(o.anchor.map())
                .bind(o.anchor.anchor());
            pose::bind(q, Some(&o.query_in_anchor))
                .bind(o.inlier_count)
                .execute(&mut *tx)
                .await
                .map_err(|e| insert_error(e, "observation", name, |_| Error::not_found("anchor", &o.anchor)))?;
        }
        tx.commit().await?;
        self.one_alignment(&row).await
    }

    /// The alignment `name` with its observations.
    pub async fn get_alignment(&self, name: &AlignmentName) -> Result<AlignmentRow> {
        let q =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {COLS} FROM alignments WHERE site_id = $1 AND id = $2")));
        let row =
            bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("alignment", name))?;
        self.one_alignment(&row).await
    }

    /// Lists the alignments of `site` matching `filter`.
    pub async fn list_alignments(
        &self,
        site: &SiteName,
        filter: &AlignmentFilter,
        page: &PageRequest,
    ) -> Result<Page<AlignmentRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM alignments al WHERE site_id = "));
        qb.push_bind(site.site().to_string());
        if let Some(d) = &filter.device_id {
            qb.push(" AND device_id = ").push_bind(d.clone());
        }
        if let Some(a) = &filter.anchor {
            same_site(site, "anchor", a)?;
            qb.push(
                " AND EXISTS (SELECT 1 FROM alignment_observations o WHERE o.site_id = al.site_id \
                      AND o.alignment_id = al.id AND o.anchor_map_id = ",
            )
            .push_bind(a.map().to_string())
            .push(" AND o.anchor_id = ")
            .push_bind(a.anchor().to_string())
            .push(")");
        }
        push_page(&mut qb, cursor.as_ref(), page);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        let mut page = Page::from_rows(rows, page, |r| Cursor {
            create_time: r.create_time,
            keys: vec![r.name.alignment().to_string()],
        });
        page.items = self.with_observations(page.items).await?;
        Ok(page)
    }
}
