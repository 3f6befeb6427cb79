//! Map assets `sites/{site}/maps/{map}/assets/{asset}`. Asset bytes live in the
//! object store; a row is written only after the object is committed, so a
//! row always names complete, durable bytes.

use chrono::{DateTime, Utc};
use sha2::{Digest, Sha256};
use sim_kit::names::AssetName;
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::db::bind_key;
use crate::error::{Error, Result, insert_error};
use crate::objects::{ObjectReader, ObjectWriter};
use crate::{Store, db};

/// A stored asset's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct AssetRow {
    pub name: AssetName,
    pub media_type: String,
    pub size_bytes: i64,
    /// Lower-case hex SHA-256 of the bytes.
    pub sha256: String,
    pub object_key: String,
    pub create_time: DateTime<Utc>,
}

pub(crate) const A_COLS: &str = "site_id, map_id, id, media_type, size_bytes, sha256, object_key, create_time";

pub(crate) fn decode(row: &PgRow) -> Result<AssetRow> {
    Ok(AssetRow {
        name: AssetName::new(
            row.try_get::<String, _>("site_id")?,
            row.try_get::<String, _>("map_id")?,
            row.try_get::<String, _>("id")?,
        )?,
        media_type: row.try_get("media_type")?,
        size_bytes: row.try_get("size_bytes")?,
        sha256: row.try_get("sha256")?,
        object_key: row.try_get("object_key")?,
        create_time: row.try_get("create_time")?,
    })
}

/// An upload in progress: bytes go to the object store as they arrive,
/// counted and hashed. Nothing is visible until [`AssetUpload::finish`];
/// [`AssetUpload::abort`] (or dropping it) discards the bytes.
pub struct AssetUpload {
    store: Store,
    name: AssetName,
    key: String,
    writer: Box<dyn ObjectWriter>,
    hasher: Sha256,
    size_bytes: i64,
}

impl std::fmt::Debug for AssetUpload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AssetUpload").field("name", &self.name).field("size_bytes", &self.size_bytes).finish()
    }
}

impl AssetUpload {
    /// Bytes received so far.
    pub fn size_bytes(&self) -> i64 {
        self.size_bytes
    }

    /// Lower-case hex SHA-256 of the bytes received so far.
    pub fn sha256(&self) -> String {
        hex::encode(self.hasher.clone().finalize())
    }

    /// Appends `chunk`.
    pub async fn write(&mut self, chunk: &[u8]) -> Result<()> {
        self.size_bytes = self.size_bytes.saturating_add(i64::try_from(chunk.len()).unwrap_or(i64::MAX));
        self.hasher.update(chunk);
        self.writer.write(chunk).await
    }

    /// Discards the bytes.
    pub async fn abort(self) {
        self.writer.abort().await;
    }

    /// Makes the bytes durable (fsynced), then records the asset row. A retry
    /// with the `request_id` of an earlier upload returns that upload's row
    /// and discards these bytes; so does any failure to record the row.
    pub async fn finish(self, media_type: &str, request_id: Option<&str>) -> Result<AssetRow> {
        let AssetUpload { store, name, key, writer, hasher, size_bytes } = self;
        writer.commit().await?;
        let sha256 = hex::encode(hasher.finalize());
        let recorded = store.create_asset(&name, media_type, size_bytes, &sha256, &key, request_id).await;
        if !matches!(&recorded, Ok(row) if row.object_key == key) {
            db::delete_objects(store.objects.as_ref(), vec![key]).await;
        }
        recorded
    }
}

impl Store {
    /// Starts uploading asset `name`; NotFound unless its map exists.
    pub async fn upload_asset(&self, name: &AssetName) -> Result<AssetUpload> {
        self.map_frame(&name.map_name()).await?;
        let key = format!("{name}/{}", uuid::Uuid::new_v4().simple());
        let writer = self.objects.writer(&key).await?;
        Ok(AssetUpload {
            store: self.clone(),
            name: name.clone(),
            key,
            writer,
            hasher: Sha256::new(),
            size_bytes: 0,
        })
    }

    /// Records asset `name` whose bytes are committed under `object_key`; an
    /// earlier row with the same `request_id` wins.
    async fn create_asset(
        &self,
        name: &AssetName,
        media_type: &str,
        size_bytes: i64,
        sha256: &str,
        object_key: &str,
        request_id: Option<&str>,
    ) -> Result<AssetRow> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO map_assets (site_id, map_id, id, media_type, size_bytes, sha256, object_key, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT (site_id, map_id, request_id) DO NOTHING \
             RETURNING {A_COLS}"
        )));
        let row = bind_key(row, name)
            .bind(media_type)
            .bind(size_bytes)
            .bind(sha256)
            .bind(object_key)
            .bind(request_id)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| insert_error(e, "asset", name, |_| Error::not_found("map", name.map_name())))?;
        if let Some(r) = row {
            return decode(&r);
        }
        let r = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {A_COLS} FROM map_assets WHERE site_id = $1 AND map_id = $2 AND request_id = $3"
        )))
        .bind(name.site())
        .bind(name.map())
        .bind(request_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::not_found("asset", name))?;
        decode(&r)
    }

    /// The asset `name`.
    pub async fn get_asset(&self, name: &AssetName) -> Result<AssetRow> {
        let q = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {A_COLS} FROM map_assets WHERE site_id = $1 AND map_id = $2 AND id = $3"
        )));
        let row = bind_key(q, name).fetch_optional(&self.pool).await?.ok_or_else(|| Error::not_found("asset", name))?;
        decode(&row)
    }

    /// The bytes of asset `name`.
    pub async fn read_asset(&self, name: &AssetName) -> Result<ObjectReader> {
        let asset = self.get_asset(name).await?;
        self.objects.reader(&asset.object_key).await
    }
}
