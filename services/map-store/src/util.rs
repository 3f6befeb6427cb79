//! Request validation shared by every RPC.

use std::collections::BTreeSet;

use chrono::{DateTime, Utc};
use sim_kit::names;
use sim_proto::v1 as pb;
use sim_store::PageRequest;

use crate::error::{Error, invalid};

/// Longest accepted display name / type / media type, characters.
pub const MAX_SHORT_TEXT: usize = 256;
/// Longest accepted description or notes, characters.
pub const MAX_LONG_TEXT: usize = 16 * 1024;
/// Longest accepted request id.
pub const MAX_REQUEST_ID: usize = 128;
/// Largest accepted page size.
pub const MAX_PAGE_SIZE: i32 = 1000;

/// Parses a resource name into its ids.
pub fn parse<'a>(field: &'static str, name: &'a str, collections: &[&str]) -> Result<Vec<&'a str>, Error> {
    Ok(names::parse(field, name, collections, false)?)
}

/// A string of at most `max` characters.
pub fn text(field: &str, value: &str, max: usize) -> Result<String, Error> {
    if value.chars().count() > max {
        return invalid(format!("{field}: longer than {max} characters"));
    }
    Ok(value.to_string())
}

/// A non-empty string of at most `max` characters.
pub fn required_text(field: &str, value: &str, max: usize) -> Result<String, Error> {
    if value.is_empty() {
        return invalid(format!("{field}: required"));
    }
    text(field, value, max)
}

/// The request id, if given.
pub fn request_id(value: &str) -> Result<Option<&str>, Error> {
    if value.len() > MAX_REQUEST_ID {
        return invalid(format!("request_id: longer than {MAX_REQUEST_ID} characters"));
    }
    Ok((!value.is_empty()).then_some(value))
}

/// The given id (validated) or a fresh one.
pub fn new_id(field: &'static str, given: &str) -> Result<String, Error> {
    if given.is_empty() {
        return Ok(uuid::Uuid::now_v7().to_string());
    }
    names::check_id(field, given)?;
    Ok(given.to_string())
}

/// A page request: default 50, at most 1000.
pub fn page(size: i32, token: &str) -> Result<PageRequest, Error> {
    if size < 0 {
        return invalid("page_size: must not be negative");
    }
    Ok(PageRequest::new(size.min(MAX_PAGE_SIZE), token))
}

/// A List request: its page fields, and the rest (the query a token belongs to).
pub trait Paged: prost::Message + Clone {
    fn page_fields(&mut self) -> (&mut i32, &mut String);
}

macro_rules! paged {
    ($($t:ty),* $(,)?) => {
        $(impl Paged for $t {
            fn page_fields(&mut self) -> (&mut i32, &mut String) {
                (&mut self.page_size, &mut self.page_token)
            }
        })*
    };
}

paged!(
    pb::ListSitesRequest,
    pb::ListStructuresRequest,
    pb::ListElementsRequest,
    pb::ListMapsRequest,
    pb::ListAnchorsRequest,
    pb::ListPanoramasRequest,
    pb::ListInspectionsRequest,
    pb::ListAnnotationsRequest,
    pb::ListAlignmentsRequest,
);

/// The page of a List request, its tokens bound to every other field of the
/// request: a token sent with another parent or filter is INVALID_ARGUMENT.
pub fn page_of<R: Paged>(r: &R) -> Result<PageRequest, Error> {
    let mut query = r.clone();
    let (size, token) = query.page_fields();
    let (size, token) = (std::mem::take(size), std::mem::take(token));
    Ok(page(size, &token)?.scoped(&query.encode_to_vec()))
}

/// An enum value prost accepted as i32, checked against the enum.
pub fn enum_value<E: TryFrom<i32>>(field: &str, v: i32) -> Result<i32, Error> {
    if E::try_from(v).is_err() {
        return invalid(format!("{field}: unknown value {v}"));
    }
    Ok(v)
}

/// A finite, non-negative number.
pub fn non_negative(field: &str, v: f64) -> Result<f64, Error> {
    if !(v.is_finite() && v >= 0.0) {
        return invalid(format!("{field}: must be a finite non-negative number"));
    }
    Ok(v)
}

/// The update mask paths: empty mask = all of `allowed`; unknown paths are rejected.
pub fn mask(mask: Option<&prost_types::FieldMask>, allowed: &[&str]) -> Result<BTreeSet<String>, Error> {
    let paths: Vec<String> = mask.map(|m| m.paths.clone()).unwrap_or_default();
    if paths.is_empty() {
        return Ok(allowed.iter().map(|s| s.to_string()).collect());
    }
    let mut out = BTreeSet::new();
    for p in paths {
        if !allowed.contains(&p.as_str()) {
            return invalid(format!(
                "update_mask: unknown or immutable field {p:?} (updatable: {})",
                allowed.join(", ")
            ));
        }
        out.insert(p);
    }
    Ok(out)
}

/// A protobuf timestamp as UTC time.
pub fn time(field: &str, t: Option<&prost_types::Timestamp>) -> Result<Option<DateTime<Utc>>, Error> {
    let Some(t) = t else { return Ok(None) };
    let nanos = u32::try_from(t.nanos).ok().filter(|n| *n < 1_000_000_000);
    match nanos.and_then(|n| DateTime::from_timestamp(t.seconds, n)) {
        Some(dt) => Ok(Some(dt)),
        None => invalid(format!("{field}: invalid timestamp")),
    }
}

/// Optional start and end of a time range.
pub type Range = (Option<DateTime<Utc>>, Option<DateTime<Utc>>);

/// A half-open time range `[start, end)`.
pub fn time_range(field: &str, r: Option<&sim_proto::v1::TimeRange>) -> Result<Range, Error> {
    let Some(r) = r else { return Ok((None, None)) };
    let start = time(&format!("{field}.start_time"), r.start_time.as_ref())?;
    let end = time(&format!("{field}.end_time"), r.end_time.as_ref())?;
    if let (Some(s), Some(e)) = (start, end)
        && e < s
    {
        return invalid(format!("{field}: end_time is before start_time"));
    }
    Ok((start, end))
}

/// UTC time as a protobuf timestamp.
pub fn ts(t: DateTime<Utc>) -> prost_types::Timestamp {
    prost_types::Timestamp { seconds: t.timestamp(), nanos: i32::try_from(t.timestamp_subsec_nanos()).unwrap_or(0) }
}
