//! Request validation, parse-don't-validate style: every RPC's request becomes
//! a typed value (resource names typed, fields checked, the caller's right to
//! the site checked) that its handler then uses as is.
//!
//! Order, for every RPC: the resource name (or parent) is parsed, the caller's
//! access to its site is checked, then the payload is validated, so a caller
//! learns nothing about a site it may not touch. Checks that need stored data
//! (the frame of the map a pose is placed in) are the store's.

pub(crate) mod compare;
pub(crate) mod inspections;
pub(crate) mod maps;
pub(crate) mod sites;

use std::collections::BTreeSet;

use chrono::{DateTime, Utc};
use sim_kit::Principal;
use sim_kit::convert::{self, NamedTransform};
use sim_kit::names::{self, InSite, NameError};
use sim_proto::v1 as pb;
use sim_store::PageRequest;
use sim_store::wkb::P3;

use crate::error::{Error, invalid};

/// Longest accepted display name / type / media type / device id, characters.
pub(crate) const MAX_SHORT_TEXT: usize = 256;
/// Longest accepted description or notes, characters.
pub(crate) const MAX_LONG_TEXT: usize = 16 * 1024;
/// Longest accepted frame name, characters.
pub(crate) const MAX_FRAME: usize = 128;
/// Longest accepted request id.
const MAX_REQUEST_ID: usize = 128;

/// A create: the new resource's name, its fields, the idempotency key.
#[derive(Debug)]
pub(crate) struct Create<N, T> {
    pub(crate) name: N,
    pub(crate) new: T,
    pub(crate) request_id: Option<String>,
}

/// An update: the resource, its changes and the version expected (0 = any).
#[derive(Debug)]
pub(crate) struct Update<N, T> {
    pub(crate) name: N,
    pub(crate) patch: T,
    pub(crate) version: i64,
}

/// A delete of the resource at `version` (0 = any).
#[derive(Debug)]
pub(crate) struct Delete<N> {
    pub(crate) name: N,
    pub(crate) version: i64,
}

/// A list: the parent, the filters and the page.
#[derive(Debug)]
pub(crate) struct List<P, F = ()> {
    pub(crate) parent: P,
    pub(crate) filter: F,
    pub(crate) page: PageRequest,
}

/// The resource-name types requests carry.
pub(crate) trait Name: InSite + Sized {
    fn parse(field: &'static str, name: &str) -> Result<Self, NameError>;
}

macro_rules! name {
    ($($t:ident),+) => {
        $(impl Name for names::$t {
            fn parse(field: &'static str, name: &str) -> Result<Self, NameError> {
                names::$t::parse(field, name)
            }
        })+
    };
}

#[rustfmt::skip]
name! { SiteName, StructureName, ElementName, MapName, AssetName, AnchorName, PanoramaName, InspectionName,
    InspectionsParent, AnnotationName, AlignmentName }

/// `PERMISSION_DENIED` unless the caller may touch the site of `name`.
pub(crate) fn site_access<N: InSite>(p: &Principal, name: N) -> Result<N, Error> {
    p.require_site(name.site_id())?;
    Ok(name)
}

/// `name` parsed, if the caller may touch its site.
pub(crate) fn authorized<N: Name>(p: &Principal, field: &'static str, name: &str) -> Result<N, Error> {
    site_access(p, N::parse(field, name)?)
}

/// A Delete request.
pub(crate) fn delete<N: Name>(p: &Principal, name: &str, version: i64) -> Result<Delete<N>, Error> {
    Ok(Delete { name: authorized(p, "name", name)?, version })
}

/// A required name of a resource in the site of `owner`.
pub(crate) fn in_site<N: Name>(field: &'static str, owner: &impl InSite, name: &str) -> Result<N, Error> {
    if name.is_empty() {
        return invalid(format!("{field}: required"));
    }
    let n = N::parse(field, name)?;
    if n.site_id() != owner.site_id() {
        return invalid(format!("{field}: must be in site {:?}", owner.site_id()));
    }
    Ok(n)
}

/// An optional name (empty: none) of a resource in the site of `owner`.
pub(crate) fn opt_in_site<N: Name>(field: &'static str, owner: &impl InSite, name: &str) -> Result<Option<N>, Error> {
    if name.is_empty() { Ok(None) } else { in_site(field, owner, name).map(Some) }
}

/// A string of at most `max` characters.
pub(crate) fn text(field: &str, value: &str, max: usize) -> Result<String, Error> {
    if value.chars().count() > max {
        return invalid(format!("{field}: longer than {max} characters"));
    }
    Ok(value.to_string())
}

/// A non-empty string of at most `max` characters.
pub(crate) fn required_text(field: &str, value: &str, max: usize) -> Result<String, Error> {
    if value.is_empty() {
        return invalid(format!("{field}: required"));
    }
    text(field, value, max)
}

/// A frame name: at most [`MAX_FRAME`] bytes.
pub(crate) fn frame(field: &str, f: &str) -> Result<(), Error> {
    if f.len() > MAX_FRAME {
        return invalid(format!("{field}: frame name longer than {MAX_FRAME} characters"));
    }
    Ok(())
}

/// A validated rigid transform with named frames of at most [`MAX_FRAME`].
pub(crate) fn pose(field: &str, t: Option<&pb::RigidTransform>) -> Result<NamedTransform, Error> {
    let t = convert::rigid(field, t)?;
    frame(field, &t.from_frame)?;
    frame(field, &t.to_frame)?;
    Ok(t)
}

/// A finite point.
pub(crate) fn p3(field: &str, v: Option<&pb::Vector3>) -> Result<P3, Error> {
    let p = convert::point3(field, v)?;
    Ok([p.x, p.y, p.z])
}

/// A box with finite corners and `min <= max`: `(frame, min, max)`.
pub(crate) fn box3(field: &str, b: &pb::Box3) -> Result<(String, P3, P3), Error> {
    frame(field, &b.frame)?;
    let min = p3(&format!("{field}.min"), b.min.as_ref())?;
    let max = p3(&format!("{field}.max"), b.max.as_ref())?;
    if (0..3).any(|i| min[i] > max[i]) {
        return invalid(format!("{field}: min must not exceed max"));
    }
    Ok((b.frame.clone(), min, max))
}

/// The request id, if given.
pub(crate) fn request_id(value: &str) -> Result<Option<String>, Error> {
    if value.len() > MAX_REQUEST_ID {
        return invalid(format!("request_id: longer than {MAX_REQUEST_ID} characters"));
    }
    Ok((!value.is_empty()).then(|| value.to_string()))
}

/// The given id (validated) or a fresh one.
pub(crate) fn new_id(field: &'static str, given: &str) -> Result<String, Error> {
    if given.is_empty() {
        return Ok(uuid::Uuid::now_v7().to_string());
    }
    names::check_id(field, given)?;
    Ok(given.to_string())
}

/// A List request: its page fields, and the rest (the query a token belongs to).
pub(crate) trait Paged: prost::Message + Clone {
    fn page_fields(&mut self) -> (&mut i32, &mut String);
}

macro_rules! paged {
    ($($t:ident),* $(,)?) => {
        $(impl Paged for pb::$t {
            fn page_fields(&mut self) -> (&mut i32, &mut String) {
                (&mut self.page_size, &mut self.page_token)
            }
        })*
    };
}

#[rustfmt::skip]
paged! { ListSitesRequest, ListStructuresRequest, ListElementsRequest, ListMapsRequest, ListAnchorsRequest,
    ListPanoramasRequest, ListInspectionsRequest, ListAnnotationsRequest, ListAlignmentsRequest }

/// The page of a List request (default 50, at most 1000: [`PageRequest::new`]),
/// its tokens bound to every other field of the request: a token sent with
/// another parent or filter is INVALID_ARGUMENT.
pub(crate) fn page_of<R: Paged>(r: &R) -> Result<PageRequest, Error> {
    let mut query = r.clone();
    let (size, token) = query.page_fields();
    let (size, token) = (std::mem::take(size), std::mem::take(token));
    if size < 0 {
        return invalid("page_size: must not be negative");
    }
    Ok(PageRequest::new(size, token).scoped(&query.encode_to_vec()))
}

/// A List request whose only parameter is its parent.
pub(crate) fn list<P: Name, R: Paged>(p: &Principal, parent: &str, r: &R) -> Result<List<P>, Error> {
    Ok(List { parent: authorized(p, "parent", parent)?, filter: (), page: page_of(r)? })
}

/// An enum value prost accepted as i32, checked against the enum.
pub(crate) fn enum_value<E: TryFrom<i32>>(field: &str, v: i32) -> Result<i32, Error> {
    if E::try_from(v).is_err() {
        return invalid(format!("{field}: unknown value {v}"));
    }
    Ok(v)
}

/// A finite, non-negative number.
pub(crate) fn non_negative(field: &str, v: f64) -> Result<f64, Error> {
    if !(v.is_finite() && v >= 0.0) {
        return invalid(format!("{field}: must be a finite non-negative number"));
    }
    Ok(v)
}

/// A non-negative count.
pub(crate) fn count(field: &str, v: i32) -> Result<i32, Error> {
    if v < 0 {
        return invalid(format!("{field}: must not be negative"));
    }
    Ok(v)
}

/// The fields an update mask selects: an empty mask selects all updatable
/// fields; unknown paths are rejected.
pub(crate) struct Mask(BTreeSet<String>);

impl Mask {
    pub(crate) fn new(mask: Option<&prost_types::FieldMask>, allowed: &[&str]) -> Result<Mask, Error> {
        let paths: Vec<String> = mask.map(|m| m.paths.clone()).unwrap_or_default();
        if paths.is_empty() {
            return Ok(Mask(allowed.iter().map(|s| s.to_string()).collect()));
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
        Ok(Mask(out))
    }

    pub(crate) fn has(&self, path: &str) -> bool {
        self.0.contains(path)
    }

    /// `value()` if `path` is selected.
    pub(crate) fn get<T>(&self, path: &str, value: impl FnOnce() -> Result<T, Error>) -> Result<Option<T>, Error> {
        if self.has(path) { value().map(Some) } else { Ok(None) }
    }
}

/// A protobuf timestamp as UTC time.
pub(crate) fn time(field: &str, t: Option<&prost_types::Timestamp>) -> Result<Option<DateTime<Utc>>, Error> {
    let Some(t) = t else { return Ok(None) };
    let nanos = u32::try_from(t.nanos).ok().filter(|n| *n < 1_000_000_000);
    match nanos.and_then(|n| DateTime::from_timestamp(t.seconds, n)) {
        Some(dt) => Ok(Some(dt)),
        None => invalid(format!("{field}: invalid timestamp")),
    }
}

/// Optional start and end of a time range.
pub(crate) type Range = (Option<DateTime<Utc>>, Option<DateTime<Utc>>);

/// A half-open time range `[start, end)`.
pub(crate) fn time_range(field: &str, r: Option<&pb::TimeRange>) -> Result<Range, Error> {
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
