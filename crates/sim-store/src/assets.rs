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

/// What an uploaded asset must turn out to be.
#[derive(Debug, Clone, Default)]
pub struct NewAsset {
    pub media_type: String,
    /// Exactly this many bytes.
    pub size_bytes: i64,
    /// Lower-case hex SHA-256 the bytes must have, if known.
    pub sha256: Option<String>,
}

/// An upload in progress: bytes go to the object store as they arrive,
/// counted and hashed. Nothing is visible until [`AssetUpload::finish`];
/// [`AssetUpload::abort`] (or dropping it) discards the bytes.
pub struct AssetUpload {
    store: Store,
    name: AssetName,
    new: NewAsset,
    key: String,
    writer: Box<dyn ObjectWriter>,
    hasher: Sha256,
    received: i64,
}

impl std::fmt::Debug for AssetUpload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AssetUpload").field("name", &self.name).field("received", &self.received).finish()
    }
}

impl AssetUpload {
    /// Appends `chunk`; `InvalidArgument` past the declared size.
    pub async fn write(&mut self, chunk: &[u8]) -> Result<()> {
        self.received = self.received.saturating_add(i64::try_from(chunk.len()).unwrap_or(i64::MAX));
        if self.received > self.new.size_bytes {
            return Err(Error::invalid(format!(
                "upload: more bytes than metadata.size_bytes ({})",
                self.new.size_bytes
            )));
        }
        self.hasher.update(chunk);
        self.writer.write(chunk).await
    }

    /// Discards the bytes.
    pub async fn abort(self) {
        self.writer.abort().await;
    }

    /// Checks the size and checksum, makes the bytes durable (fsynced), then
    /// records the asset row. A retry with the `request_id` of an earlier
    /// upload returns that upload's row and discards these bytes; so does any
    /// failure.
    pub async fn finish(self, request_id: Option<&str>) -> Result<AssetRow> {
        let AssetUpload { store, name, new, key, writer, hasher, received } = self;
        let sha256 = hex::encode(hasher.finalize());
        let mismatch = if received != new.size_bytes {
            Some(format!("upload: received {received} bytes, metadata.size_bytes says {}", new.size_bytes))
        } else {
            new.sha256
                .as_ref()
                .filter(|want| **want != sha256)
                .map(|_| format!("metadata.sha256: checksum mismatch (received bytes hash to {sha256})"))
        };
        if let Some(m) = mismatch {
            writer.abort().await;
            return Err(Error::invalid(m));
        }
        writer.commit().await?;
        let asset = NewAsset { sha256: Some(sha256), size_bytes: received, ..new };
        let recorded = store.create_asset(&name, &asset, &key, request_id).await;
        if !matches!(&recorded, Ok(row) if row.object_key == key) {
            db::delete_objects(store.objects.as_ref(), vec![key]).await;
        }
        recorded
    }
}

impl Store {
    /// Starts uploading asset `name`, which must turn out as `new` says;
    /// NotFound unless its map exists.
    pub async fn upload_asset(&self, name: &AssetName, new: NewAsset) -> Result<AssetUpload> {
        self.map_frame(&name.map_name()).await?;
        let key = format!("{name}/{}", uuid::Uuid::new_v4().simple());
        let writer = self.objects.writer(&key).await?;
        Ok(AssetUpload {
            store: self.clone(),
            name: name.clone(),
            new,
            key,
            writer,
            hasher: Sha256::new(),
            received: 0,
        })
    }

    /// Records asset `name` (`new` with its checksum) whose bytes are
    /// committed under `object_key`; an earlier row with the same
    /// `request_id` wins.
    async fn create_asset(
        &self,
        name: &AssetName,
        new: &NewAsset,
        object_key: &str,
        request_id: Option<&str>,
    ) -> Result<AssetRow> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO map_assets (site_id, map_id, id, media_type, size_bytes, sha256, object_key, request_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT (site_id, map_id, request_id) DO NOTHING \
             RETURNING {A_COLS}"
        )));
        let row = bind_key(row, name)
            .bind(&new.media_type)
            .bind(new.size_bytes)
            .bind(new.sha256.as_deref().unwrap_or_default())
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
    pub(crate) async fn get_asset(&self, name: &AssetName) -> Result<AssetRow> {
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
