//! Opaque page tokens: base64url of the last row's sort key
//! `(create_time, id...)`. Lists order by that key, so a token stays valid when
//! rows are inserted or deleted between calls.

use base64::Engine as _;
use chrono::{DateTime, Utc};

use crate::error::{Error, Result};

/// Default page size when the caller sends 0.
pub const DEFAULT_PAGE_SIZE: i64 = 50;
/// Largest page size; larger requests are clamped.
pub const MAX_PAGE_SIZE: i64 = 1000;

/// Decoded page position: the sort key of the last row already returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cursor {
    pub create_time: DateTime<Utc>,
    /// Id parts after the time (one id, or `inspection_id, id` for annotations).
    pub keys: Vec<String>,
}

impl Cursor {
    /// The token string of this cursor.
    pub fn encode(&self) -> String {
        let raw = format!("{}|{}", self.create_time.timestamp_micros(), self.keys.join("/"));
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(raw)
    }

    /// Parses a token; `expected_keys` is how many id parts the list sorts by.
    pub fn decode(token: &str, expected_keys: usize) -> Result<Cursor> {
        let bad = || Error::invalid("page_token: malformed page token");
        let raw = base64::engine::general_purpose::URL_SAFE_NO_PAD.decode(token).map_err(|_| bad())?;
        let raw = String::from_utf8(raw).map_err(|_| bad())?;
        let (micros, keys) = raw.split_once('|').ok_or_else(bad)?;
        let micros: i64 = micros.parse().map_err(|_| bad())?;
        let create_time = DateTime::from_timestamp_micros(micros).ok_or_else(bad)?;
        let keys: Vec<String> = keys.split('/').map(str::to_string).collect();
        if keys.len() != expected_keys || keys.iter().any(String::is_empty) {
            return Err(bad());
        }
        Ok(Cursor { create_time, keys })
    }
}

/// A page request: size (already defaulted and clamped) and position.
#[derive(Debug, Clone, Default)]
pub struct PageRequest {
    /// Rows per page, 1..=[`MAX_PAGE_SIZE`].
    pub size: i64,
    /// The raw token; empty = first page.
    pub token: String,
}

impl PageRequest {
    /// From API values: `size` 0 (or negative) means [`DEFAULT_PAGE_SIZE`];
    /// sizes above [`MAX_PAGE_SIZE`] are clamped.
    pub fn new(size: i32, token: impl Into<String>) -> PageRequest {
        let size = if size <= 0 { DEFAULT_PAGE_SIZE } else { i64::from(size).min(MAX_PAGE_SIZE) };
        PageRequest { size, token: token.into() }
    }

    /// The decoded cursor, if a token was given.
    pub fn cursor(&self, expected_keys: usize) -> Result<Option<Cursor>> {
        if self.token.is_empty() { Ok(None) } else { Cursor::decode(&self.token, expected_keys).map(Some) }
    }

    /// Rows to fetch: one more than the page, to know whether another follows.
    pub(crate) fn fetch_limit(&self) -> i64 {
        self.size.max(1) + 1
    }
}

/// One page of results.
#[derive(Debug, Clone)]
pub struct Page<T> {
    pub items: Vec<T>,
    /// Token of the next page; empty on the last page.
    pub next_page_token: String,
}

impl<T> Page<T> {
    /// Builds a page from `fetch_limit` rows: trims the extra row and, if there
    /// was one, makes the token from the last kept row's key.
    pub(crate) fn from_rows(mut rows: Vec<T>, req: &PageRequest, key: impl Fn(&T) -> Cursor) -> Page<T> {
        let size = usize::try_from(req.size.max(1)).unwrap_or(usize::MAX);
        let next_page_token = if rows.len() > size {
            rows.truncate(size);
            rows.last().map(|r| key(r).encode()).unwrap_or_default()
        } else {
            String::new()
        };
        Page { items: rows, next_page_token }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_round_trips_and_rejects_garbage() {
        let c = Cursor { create_time: DateTime::from_timestamp_micros(1_700_000_000_123_456).expect("t"), keys: vec!["a".into(), "b-1".into()] };
        assert_eq!(Cursor::decode(&c.encode(), 2).expect("decodes"), c);
        assert!(Cursor::decode(&c.encode(), 1).is_err());
        assert!(Cursor::decode("!!!", 1).is_err());
        assert_eq!(PageRequest::new(0, "").size, DEFAULT_PAGE_SIZE);
        assert_eq!(PageRequest::new(5000, "").size, MAX_PAGE_SIZE);
    }
}
