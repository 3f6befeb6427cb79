//! A throw-away database for tests: `CREATE DATABASE sim_test_<random>` on the
//! server of `SIM_TEST_ADMIN_URL` (default
//! `postgres://postgres@127.0.0.1:5432/postgres`), migrated, with a temporary
//! object-store directory. Call [`TestDb::drop_db`] at the end of a test.

use std::sync::Arc;

use sqlx::Connection;

use crate::{LocalObjects, Result, Store};

const DEFAULT_ADMIN_URL: &str = "postgres://postgres@127.0.0.1:5432/postgres";

/// A migrated, empty database and object store.
#[derive(Debug)]
pub struct TestDb {
    pub store: Store,
    /// URL of the test database.
    pub url: String,
    admin_url: String,
    name: String,
    objects_dir: std::path::PathBuf,
}

fn with_database(url: &str, db: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, format!("?{q}")),
        None => (url, String::new()),
    };
    let base = match base.rfind('/') {
        Some(i) if i > "postgres://".len() => &base[..i],
        _ => base,
    };
    format!("{base}/{db}{query}")
}

impl TestDb {
    /// Creates and migrates a fresh database.
    pub async fn create() -> Result<TestDb> {
        let admin_url = std::env::var(sim_kit::env::TEST_ADMIN_URL).unwrap_or_else(|_| DEFAULT_ADMIN_URL.to_string());
        let name = format!("sim_test_{}", uuid::Uuid::new_v4().simple());
        let mut conn = sqlx::PgConnection::connect(&admin_url).await?;
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await?;
        conn.close().await?;
        let url = with_database(&admin_url, &name);
        let objects_dir = std::env::temp_dir().join(&name);
        let objects = LocalObjects::open(&objects_dir).await?;
        let store = Store::connect_with(&url, 8, Arc::new(objects)).await?;
        store.migrate().await?;
        Ok(TestDb { store, url, admin_url, name, objects_dir })
    }

    /// Closes the pool and drops the database and object directory.
    pub async fn drop_db(self) -> Result<()> {
        self.store.pool.close().await;
        let mut conn = sqlx::PgConnection::connect(&self.admin_url).await?;
        sqlx::query(sqlx::AssertSqlSafe(format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name)))
            .execute(&mut conn)
            .await?;
        conn.close().await?;
        let _ = tokio::fs::remove_dir_all(&self.objects_dir).await;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn swaps_database_name() {
        assert_eq!(super::with_database("postgres://u@h:5432/postgres", "x"), "postgres://u@h:5432/x");
        assert_eq!(
            super::with_database("postgres://u@h/postgres?sslmode=disable", "x"),
            "postgres://u@h/x?sslmode=disable"
        );
    }
}
