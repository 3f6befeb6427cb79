//! AIP-122 resource names: `sites/{site}/maps/{map}/anchors/{anchor}`.

/// A malformed resource name or id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("{field}: expected a name like {pattern:?}, got {got:?}")]
    Pattern { field: &'static str, pattern: String, got: String },
    #[error("{field}: invalid id {id:?}: ids are 1-63 characters of [a-z0-9-] starting with a letter or digit")]
    Id { field: &'static str, id: String },
}

/// Whether `id` is a valid resource id.
pub fn valid_id(id: &str) -> bool {
    let b = id.as_bytes();
    !b.is_empty()
        && b.len() <= 63
        && b[0].is_ascii_alphanumeric()
        && b.iter().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'-')
}

/// `Ok(())` if `id` is valid, else a [`NameError::Id`] naming `field`.
pub fn check_id(field: &'static str, id: &str) -> Result<(), NameError> {
    if valid_id(id) { Ok(()) } else { Err(NameError::Id { field, id: id.to_string() }) }
}

/// Parses `name` against collection ids, returning the resource ids in order.
/// `parse("f", "sites/a/maps/b", &["sites", "maps"]) == Ok(vec!["a", "b"])`.
/// With `allow_wildcard_last`, the last id may be `-` (AIP-159).
pub fn parse<'a>(
    field: &'static str,
    name: &'a str,
    collections: &[&str],
    allow_wildcard_last: bool,
) -> Result<Vec<&'a str>, NameError> {
    let pattern =
        || collections.iter().map(|c| format!("{c}/{{{}}}", c.trim_end_matches('s'))).collect::<Vec<_>>().join("/");
    let parts: Vec<&str> = name.split('/').collect();
    if parts.len() != collections.len() * 2 {
        return Err(NameError::Pattern { field, pattern: pattern(), got: name.to_string() });
    }
    let mut ids = Vec::with_capacity(collections.len());
    for (i, c) in collections.iter().enumerate() {
        if parts[2 * i] != *c {
            return Err(NameError::Pattern { field, pattern: pattern(), got: name.to_string() });
        }
        let id = parts[2 * i + 1];
        let last = i + 1 == collections.len();
        if !(valid_id(id) || (last && allow_wildcard_last && id == "-")) {
            return Err(NameError::Id { field, id: id.to_string() });
        }
        ids.push(id);
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        assert_eq!(parse("name", "sites/a/maps/b-1", &["sites", "maps"], false), Ok(vec!["a", "b-1"]));
        assert!(parse("name", "sites/a/maps", &["sites", "maps"], false).is_err());
        assert!(parse("name", "sites/A/maps/b", &["sites", "maps"], false).is_err());
        assert!(parse("name", "site/a/maps/b", &["sites", "maps"], false).is_err());
        assert!(parse("name", "sites/a/inspections/-", &["sites", "inspections"], true).is_ok());
        assert!(parse("name", "sites/-/inspections/x", &["sites", "inspections"], true).is_err());
        assert!(!valid_id(&"a".repeat(64)));
    }
}
