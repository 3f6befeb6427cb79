//! Reading a whole inspection a page at a time, for exports that stream with
//! bounded memory (keyset pages on the primary key, no OFFSET).

use sim_kit::names::InspectionName;

use crate::Store;
use crate::annotations::{AnnotationRow, COLS, JOIN, decode};
use crate::error::Result;

impl Store {
    /// Up to `limit` annotations of inspection `name` whose id sorts after
    /// `after` (all from the first when `None`), by id.
    pub async fn annotations_after(
        &self,
        name: &InspectionName,
        after: Option<&str>,
        limit: i64,
    ) -> Result<Vec<AnnotationRow>> {
        let sql = format!(
            "SELECT {COLS} FROM annotations a{JOIN} WHERE a.site_id = $1 AND a.inspection_id = $2 \
             AND ($3::text IS NULL OR a.id > $3) ORDER BY a.id LIMIT $4"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.site())
            .bind(name.inspection())
            .bind(after)
            .bind(limit)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(decode).collect()
    }
}
