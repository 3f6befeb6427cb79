//! Map store on PostgreSQL + PostGIS and the object store for large assets.
//!
//! [`Store`] holds a connection pool and an [`Objects`] backend. Repository
//! functions are grouped per resource (`impl Store` blocks in [`sites`],
//! [`structures`], [`maps`], ...), take the resource's typed name
//! ([`sim_kit::names`]: `get_map(&MapName)`), return plain row types that carry
//! typed names (no protobuf; poses are [`NamedTransform`]s), and report
//! failures as a typed [`Error`].
//!
//! Conventions shared by every repository:
//! - creates take an optional `request_id`; a retry with the same one (under the
//!   same parent) returns the row created first instead of a duplicate;
//! - updates and deletes take `expected_version` (0 = unconditional); a mismatch
//!   is [`Error::Conflict`] carrying the stored version;
//! - lists are ordered by `(create_time, id)` and paged with opaque tokens
//!   ([`page`]).
//!
//! Queries are built at run time (`sqlx::query`/`QueryBuilder`) with bind
//! parameters only; no database is needed to compile.

pub mod alignments;
pub mod anchors;
pub mod annotations;
pub mod assets;
pub mod compare;
mod db;
pub mod error;
pub mod export;
pub mod georef;
pub mod history;
pub mod inspections;
pub mod maps;
pub mod objects;
pub mod page;
pub mod panoramas;
mod pose;
pub mod sites;
pub mod structures;
pub mod testing;
pub mod tokens;
pub mod wkb;

use std::sync::Arc;

use sqlx::postgres::{PgPool, PgPoolOptions};

pub use error::{Error, Result};
pub use objects::{LocalObjects, ObjectWriter, Objects};
pub use page::{Page, PageRequest};
pub use sim_geometry::NamedTransform;

/// The embedded migrations of `migrations/`.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations");

/// Handle on the map store database and object store. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Store {
    /// The PostgreSQL pool.
    pub pool: PgPool,
    /// Where large assets live.
    pub objects: Arc<dyn Objects>,
}

impl Store {
    /// Connects to `url` with at most `max_conns` pooled connections, with a
    /// local-filesystem object store under `./target/sim-objects`. Use
    /// [`Store::connect_with`] to choose another object store.
    pub async fn connect(url: &str, max_conns: u32) -> Result<Store> {
        let objects = LocalObjects::open("./target/sim-objects").await?;
        Self::connect_with(url, max_conns, Arc::new(objects)).await
    }

    /// Connects to `url` using `objects` for assets.
    pub async fn connect_with(url: &str, max_conns: u32, objects: Arc<dyn Objects>) -> Result<Store> {
        let pool = PgPoolOptions::new()
            .max_connections(max_conns.max(1))
            .acquire_timeout(std::time::Duration::from_secs(10))
            .connect(url)
            .await?;
        Ok(Store { pool, objects })
    }

    /// Applies pending migrations (idempotent; safe with concurrent servers,
    /// sqlx takes an advisory lock).
    pub async fn migrate(&self) -> Result<()> {
        MIGRATOR.run(&self.pool).await?;
        Ok(())
    }
}
