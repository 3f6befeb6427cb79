//! Gateway access tokens (`tokens/{token}`). Only the SHA-256 of the secret
//! ([`sim_kit::principal::hash_token`]) is stored.

use chrono::{DateTime, Utc};
use sim_kit::Role;
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::Store;
use crate::db::{push_after, push_order};
use crate::error::{Error, Result};
use crate::page::{Cursor, Page, PageRequest};

/// A stored token (without its secret).
#[derive(Debug, Clone, PartialEq)]
pub struct TokenRow {
    pub id: String,
    pub display_name: String,
    pub role: Role,
    /// Site ids; `*` = all.
    pub sites: Vec<String>,
    pub create_time: DateTime<Utc>,
    /// When the token stops working; `None` = never.
    pub expire_time: Option<DateTime<Utc>>,
}

const COLS: &str = "id, display_name, role, sites, create_time, expire_time";

fn decode(row: &PgRow) -> Result<TokenRow> {
    let role: String = row.try_get("role")?;
    Ok(TokenRow {
        id: row.try_get("id")?,
        display_name: row.try_get("display_name")?,
        role: Role::parse(&role).ok_or_else(|| Error::Corrupt(format!("unknown role {role:?}")))?,
        sites: row.try_get("sites")?,
        create_time: row.try_get("create_time")?,
        expire_time: row.try_get("expire_time")?,
    })
}

impl Store {
    /// Mints a token; returns its row and the bearer secret (shown only once).
    pub async fn create_token(&self, display_name: &str, role: Role, sites: &[String]) -> Result<(TokenRow, String)> {
        self.create_token_expiring(display_name, role, sites, None).await
    }

    /// Like [`Store::create_token`], valid until `expire_time` (`None` = never).
    pub async fn create_token_expiring(
        &self,
        display_name: &str,
        role: Role,
        sites: &[String],
        expire_time: Option<DateTime<Utc>>,
    ) -> Result<(TokenRow, String)> {
        let id = uuid::Uuid::now_v7().to_string();
        let secret = format!(
            "simt_{}",
            String::from_utf8(sim_kit::principal::random_secret()).map_err(|e| Error::Corrupt(e.to_string()))?
        );
        let hash = sim_kit::principal::hash_token(&secret);
        let row = sqlx::query(
            "INSERT INTO api_tokens (id, display_name, role, sites, token_hash, expire_time) \
             VALUES ($1, $2, $3, $4, $5, $6) RETURNING id, display_name, role, sites, create_time, expire_time",
        )
        .bind(&id)
        .bind(display_name)
        .bind(role.as_str())
        .bind(sites.to_vec())
        .bind(hash)
        .bind(expire_time)
        .fetch_one(&self.pool)
        .await?;
        Ok((decode(&row)?, secret))
    }

    /// The token whose secret hashes to `token_hash`, if any.
    pub async fn find_token_by_hash(&self, token_hash: &str) -> Result<Option<TokenRow>> {
        let row = sqlx::query(
            "SELECT id, display_name, role, sites, create_time, expire_time FROM api_tokens WHERE token_hash = $1",
        )
        .bind(token_hash)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(decode).transpose()
    }

    /// Token `id`; NotFound if absent.
    pub async fn get_token(&self, id: &str) -> Result<TokenRow> {
        let row =
            sqlx::query("SELECT id, display_name, role, sites, create_time, expire_time FROM api_tokens WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
        row.as_ref().map(decode).transpose()?.ok_or_else(|| Error::not_found("token", format!("tokens/{id}")))
    }

    /// Lists tokens, oldest first.
    pub async fn list_tokens(&self, page: &PageRequest) -> Result<Page<TokenRow>> {
        let cursor = page.cursor(1)?;
        let mut qb = sqlx::QueryBuilder::new(format!("SELECT {COLS} FROM api_tokens WHERE true"));
        push_after(&mut qb, cursor.as_ref(), "create_time", &["id"]);
        push_order(&mut qb, page, "create_time", &["id"]);
        let rows = qb.build().fetch_all(&self.pool).await?;
        let rows = rows.iter().map(decode).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(rows, page, |r| Cursor { create_time: r.create_time, keys: vec![r.id.clone()] }))
    }

    /// Deletes token `id`; NotFound if absent.
    pub async fn delete_token(&self, id: &str) -> Result<()> {
        let done = sqlx::query("DELETE FROM api_tokens WHERE id = $1").bind(id).execute(&self.pool).await?;
        if done.rows_affected() == 0 {
            return Err(Error::not_found("token", format!("tokens/{id}")));
        }
        Ok(())
    }
}
