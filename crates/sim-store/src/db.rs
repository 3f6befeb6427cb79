//! Query-building helpers shared by the repositories.

use sqlx::{Postgres, QueryBuilder};

use crate::page::{Cursor, PageRequest};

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
/// binds `keys` then `expected_version` (0 = any version); when nothing was
/// deleted, `current` (binding `keys`) tells NOT_FOUND from ABORTED.
pub(crate) async fn delete_versioned(
    pool: &sqlx::PgPool,
    delete: &'static str,
    current: &'static str,
    keys: &[&str],
    expected_version: i64,
    kind: &'static str,
    name: String,
) -> crate::Result<()> {
    let mut q = sqlx::query(delete);
    for k in keys {
        q = q.bind(k.to_string());
    }
    let done = q.bind(expected_version).execute(pool).await?;
    if done.rows_affected() == 0 {
        return Err(version_error(pool, current, keys, kind, name).await);
    }
    Ok(())
}

/// After a conditional UPDATE/DELETE touched no row: NotFound or Conflict.
/// `sql` selects `version` by the text ids bound in order.
pub(crate) async fn version_error(
    pool: &sqlx::PgPool,
    sql: &'static str,
    ids: &[&str],
    kind: &'static str,
    name: String,
) -> crate::Error {
    let mut q = sqlx::query_scalar::<_, i64>(sql);
    for id in ids {
        q = q.bind(id.to_string());
    }
    match q.fetch_optional(pool).await {
        Ok(v) => crate::error::missing_or_conflict(v, kind, name),
        Err(e) => e.into(),
    }
}
