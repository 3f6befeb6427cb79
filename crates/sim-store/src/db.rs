//! Query-building helpers shared by the repositories.

use std::fmt::Display;

use sim_kit::names::{
    AlignmentName, AnchorName, AnnotationName, AssetName, ElementName, InSite, InspectionName, MapName, PanoramaName,
    SiteName, StructureName,
};
use sqlx::{Postgres, QueryBuilder};

use crate::page::{Cursor, PageRequest};
use crate::pose::PgQuery;

/// A resource name as a row key: its ids in key-column order
/// (`site_id`, parent id, `id`) and the resource kind errors name.
pub(crate) trait Key: Display {
    /// `"map"`, `"anchor"`, ...
    const KIND: &'static str;
    /// The ids, outermost first.
    fn key(&self) -> Vec<&str>;
}

macro_rules! key {
    ($($t:ty = $kind:literal: $($id:ident),+;)+) => {
        $(impl Key for $t {
            const KIND: &'static str = $kind;
            fn key(&self) -> Vec<&str> {
                vec![$(self.$id()),+]
            }
        })+
    };
}

key! {
    SiteName = "site": site;
    StructureName = "structure": site, structure;
    ElementName = "element": site, structure, element;
    MapName = "map": site, map;
    AssetName = "asset": site, map, asset;
    AnchorName = "anchor": site, map, anchor;
    PanoramaName = "panorama": site, map, panorama;
    InspectionName = "inspection": site, inspection;
    AnnotationName = "annotation": site, inspection, annotation;
    AlignmentName = "alignment": site, alignment;
}

/// `InvalidArgument` unless `other`, a reference stored by its ids within the
/// site of `name`, is in that site.
pub(crate) fn same_site(name: &impl InSite, field: &str, other: &impl InSite) -> crate::Result<()> {
    if name.site_id() == other.site_id() {
        Ok(())
    } else {
        Err(crate::Error::invalid(format!("{field}: must be in site {:?}", name.site_id())))
    }
}

/// Binds the ids of `name` in key order.
pub(crate) fn bind_key<'q>(mut q: PgQuery<'q>, name: &impl Key) -> PgQuery<'q> {
    for id in name.key() {
        q = q.bind(id.to_string());
    }
    q
}

/// Appends ` AND (time_col, key_cols...) > ($t, $k...)` for a cursor.
pub(crate) fn push_after(qb: &mut QueryBuilder<Postgres>, cursor: Option<&Cursor>, time_col: &str, key_cols: &[&str]) {
    let Some(c) = cursor else { return };
    qb.push(" AND (").push(time_col);
    for k in key_cols {
        qb.push(", ").push(k);
    }
    qb.push(") > (").push_bind(c.create_time);
    for k in &c.keys {
        qb.push(", ").push_bind(k.clone());
    }
    qb.push(")");
}

/// Appends ` ORDER BY time_col, key_cols... LIMIT n+1`.
pub(crate) fn push_order(qb: &mut QueryBuilder<Postgres>, page: &PageRequest, time_col: &str, key_cols: &[&str]) {
    qb.push(" ORDER BY ").push(time_col);
    for k in key_cols {
        qb.push(", ").push(k);
    }
    qb.push(" LIMIT ").push_bind(page.fetch_limit());
}

/// Appends the cursor condition and the order of a list sorted by
/// `(create_time, id)`.
pub(crate) fn push_page(qb: &mut QueryBuilder<Postgres>, cursor: Option<&Cursor>, page: &PageRequest) {
    push_after(qb, cursor, "create_time", &["id"]);
    push_order(qb, page, "create_time", &["id"]);
}

/// Deletes objects whose rows were removed; failures are logged (the rows are
/// gone, so the objects are unreachable garbage, not lost data).
pub(crate) async fn delete_objects(objects: &dyn crate::Objects, keys: Vec<String>) {
    for key in keys {
        if let Err(err) = objects.delete(&key).await {
            tracing::warn!(key = %key, error = %err, "failed to delete orphaned object");
        }
    }
}

/// Deletes one row by its key with an optimistic version check: `delete`
/// binds the key of `name` then `expected_version` (0 = any version); when
/// nothing was deleted, `current` (binding the key) tells NOT_FOUND from ABORTED.
pub(crate) async fn delete_versioned(
    pool: &sqlx::PgPool,
    delete: &'static str,
    current: &'static str,
    name: &impl Key,
    expected_version: i64,
) -> crate::Result<()> {
    let done = bind_key(sqlx::query(delete), name).bind(expected_version).execute(pool).await?;
    if done.rows_affected() == 0 {
        return Err(version_error(pool, current, name).await);
    }
    Ok(())
}

/// After a conditional UPDATE/DELETE touched no row: NotFound or Conflict.
/// `sql` selects `version` by the key of `name`.
pub(crate) async fn version_error<N: Key>(pool: &sqlx::PgPool, sql: &'static str, name: &N) -> crate::Error {
    let mut q = sqlx::query_scalar::<_, i64>(sql);
    for id in name.key() {
        q = q.bind(id.to_string());
    }
    match q.fetch_optional(pool).await {
        Ok(v) => crate::error::missing_or_conflict(v, N::KIND, name),
        Err(e) => e.into(),
    }
}
