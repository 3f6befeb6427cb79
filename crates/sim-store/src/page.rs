//! Opaque page tokens: base64url of the query's scope and the last row's sort
//! key `(create_time, id...)`. Lists order by that key, so a token stays valid
//! when rows are inserted or deleted between calls. The scope is a hash of
//! the rest of the request (parent, filters, view): a token used with other
//! parameters is rejected (AIP-158) instead of silently paging another query.

use base64::Engine as _;
use chrono::{DateTime, Utc};

use crate::error::{Error, Result};

/// Default page size when the caller sends 0.
pub const DEFAULT_PAGE_SIZE: i64 = 50;
/// Largest page size; larger requests are clamped.
pub const MAX_PAGE_SIZE: i64 = 1000;

/// Decoded page position: the sort key of the last row already returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Cursor {
    pub(crate) create_time: DateTime<Utc>,
    /// Id parts after the time (one id, or `inspection_id, id` for annotations).
    pub(crate) keys: Vec<String>,
}

impl Cursor {
    /// The token string of this cursor for a query of `scope`.
    pub(crate) fn encode(&self, scope: u64) -> String {
        let raw = format!("{scope:016x}|{}|{}", self.create_time.timestamp_micros(), self.keys.join("/"));
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(raw)
    }

    /// Parses a token of a query of `scope`; `expected_keys` is how many id
    /// parts the list sorts by.
    pub(crate) fn decode(token: &str, expected_keys: usize, scope: u64) -> Result<Cursor> {
        let bad = || Error::invalid("page_token: malformed page token");
        let raw = base64::engine::general_purpose::URL_SAFE_NO_PAD.decode(token).map_err(|_| bad())?;
        let raw = String::from_utf8(raw).map_err(|_| bad())?;
        let (issued_for, rest) = raw.split_once('|').ok_or_else(bad)?;
        if u64::from_str_radix(issued_for, 16).map_err(|_| bad())? != scope {
            return Err(Error::invalid(
                "page_token: issued for a different query (the parent, a filter or the view changed); list again without a token",
            ));
        }
        let (micros, keys) = rest.split_once('|').ok_or_else(bad)?;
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
    /// Hash of the query's other parameters, bound into every token (0 when
    /// the list has no parameters besides the page).
    pub scope: u64,
}

impl PageRequest {
    /// From API values: `size` 0 (or negative) means [`DEFAULT_PAGE_SIZE`];
    /// sizes above [`MAX_PAGE_SIZE`] are clamped.
    pub fn new(size: i32, token: impl Into<String>) -> PageRequest {
        let size = if size <= 0 { DEFAULT_PAGE_SIZE } else { i64::from(size).min(MAX_PAGE_SIZE) };
        PageRequest { size, token: token.into(), scope: 0 }
    }

    /// Binds tokens to the query whose other parameters encode to `query`
    /// (e.g. the request message with its page fields cleared).
    pub fn scoped(mut self, query: &[u8]) -> PageRequest {
        use sha2::Digest as _;
        let d = sha2::Sha256::digest(query);
        let mut b = [0u8; 8];
        b.copy_from_slice(&d[..8]);
        self.scope = u64::from_le_bytes(b);
        self
    }

    /// The decoded cursor, if a token was given.
    pub(crate) fn cursor(&self, expected_keys: usize) -> Result<Option<Cursor>> {
        if self.token.is_empty() { Ok(None) } else { Cursor::decode(&self.token, expected_keys, self.scope).map(Some) }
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
            rows.last().map(|r| key(r).encode(req.scope)).unwrap_or_default()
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
        let c = Cursor {
            create_time: DateTime::from_timestamp_micros(1_700_000_000_123_456).expect("t"),
            keys: vec!["a".into(), "b-1".into()],
        };
        assert_eq!(Cursor::decode(&c.encode(7), 2, 7).expect("decodes"), c);
        assert!(Cursor::decode(&c.encode(7), 1, 7).is_err());
        assert!(Cursor::decode("!!!", 1, 0).is_err());
        let other = Cursor::decode(&c.encode(7), 2, 8).expect_err("another query's token");
        assert!(other.to_string().contains("different query"), "{other}");
        let (a, b) = (PageRequest::new(5, "").scoped(b"parent=a"), PageRequest::new(5, "").scoped(b"parent=b"));
        assert_ne!(a.scope, b.scope);
        assert_eq!(a.scope, PageRequest::new(9, "x").scoped(b"parent=a").scope);
        assert_eq!(PageRequest::new(0, "").size, DEFAULT_PAGE_SIZE);
        assert_eq!(PageRequest::new(5000, "").size, MAX_PAGE_SIZE);
    }
}
