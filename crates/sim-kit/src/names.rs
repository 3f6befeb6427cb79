//! AIP-122 resource names as types: `sites/{site}/maps/{map}/anchors/{anchor}`.
//!
//! One type per resource ([`SiteName`], [`MapName`], [`AnchorName`], ...), each
//! parsed and displayed here and nowhere else. A parsed name holds validated
//! ids, so code that has a `MapName` never splits a string again:
//!
//! ```
//! use sim_kit::names::{AnchorName, MapName};
//! let a = AnchorName::parse("anchor", "sites/bridge-7/maps/lidar/anchors/a1").unwrap();
//! assert_eq!(a.map_name(), MapName::new("bridge-7", "lidar").unwrap());
//! assert_eq!(a.to_string(), "sites/bridge-7/maps/lidar/anchors/a1");
//! assert!(AnchorName::parse("anchor", "sites/bridge-7/maps/lidar").is_err());
//! ```
//!
//! [`InspectionsParent`] is the one name that admits the AIP-159 wildcard
//! (`sites/{site}/inspections/-`: every inspection of the site).

use std::fmt;

/// A malformed resource name or id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("{field}: expected a name like {pattern:?}, got {got:?}")]
    Pattern { field: &'static str, pattern: &'static str, got: String },
    #[error("{field}: invalid id {id:?}: ids are 1-63 characters of [a-z0-9-] starting with a letter or digit")]
    Id { field: &'static str, id: String },
}

/// Longest excerpt of a rejected input echoed back in an error message.
const ECHO_CHARS: usize = 80;

fn excerpt(s: &str) -> String {
    if s.chars().count() <= ECHO_CHARS {
        s.to_string()
    } else {
        let mut e: String = s.chars().take(ECHO_CHARS).collect();
        e.push('…');
        e
    }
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
    if valid_id(id) { Ok(()) } else { Err(NameError::Id { field, id: excerpt(id) }) }
}

/// Splits `name` against `collections`, returning the ids in order (the last
/// may be `-` when `wildcard_last`).
fn split<'a, const N: usize>(
    field: &'static str,
    name: &'a str,
    pattern: &'static str,
    collections: [&str; N],
    wildcard_last: bool,
) -> Result<[&'a str; N], NameError> {
    let bad = || NameError::Pattern { field, pattern, got: excerpt(name) };
    let mut parts = name.split('/');
    let mut ids = [""; N];
    for (i, c) in collections.iter().enumerate() {
        if parts.next() != Some(*c) {
            return Err(bad());
        }
        let id = parts.next().ok_or_else(bad)?;
        let wildcard = wildcard_last && i + 1 == N && id == "-";
        if !wildcard {
            check_id(field, id)?;
        }
        ids[i] = id;
    }
    if parts.next().is_some() {
        return Err(bad());
    }
    Ok(ids)
}

/// Declares a resource-name type: its fields (ids), collections and pattern.
macro_rules! resource_name {
    (
        $(#[$m:meta])*
        $name:ident = $pattern:literal { $($field:ident : $coll:literal),+ $(,)? }
    ) => {
        $(#[$m])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name {
            $(
                #[doc = concat!("The `", stringify!($field), "` id.")]
                $field: String,
            )+
        }

        impl $name {
            #[doc = concat!("The pattern `", $pattern, "`.")]
            pub const PATTERN: &'static str = $pattern;

            #[doc = concat!("Parses `", $pattern, "`; errors name `field`.")]
            pub fn parse(field: &'static str, name: &str) -> Result<Self, NameError> {
                let [$($field),+] = split(field, name, $pattern, [$($coll),+], false)?;
                Ok(Self { $($field: $field.to_string()),+ })
            }

            /// Builds a name from its ids, validating each.
            pub fn new($($field: impl Into<String>),+) -> Result<Self, NameError> {
                let n = Self { $($field: $field.into()),+ };
                $(check_id(stringify!($field), &n.$field)?;)+
                Ok(n)
            }

            $(
                #[doc = concat!("The `", stringify!($field), "` id.")]
                pub fn $field(&self) -> &str {
                    &self.$field
                }
            )+
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                let mut sep = "";
                $(
                    write!(f, "{sep}{}/{}", $coll, self.$field)?;
                    sep = "/";
                )+
                let _ = sep;
                Ok(())
            }
        }
    };
}

resource_name!(
    /// `sites/{site}`.
    SiteName = "sites/{site}" { site: "sites" }
);
resource_name!(
    /// `sites/{site}/maps/{map}`.
    MapName = "sites/{site}/maps/{map}" { site: "sites", map: "maps" }
);
resource_name!(
    /// `sites/{site}/maps/{map}/anchors/{anchor}`.
    AnchorName = "sites/{site}/maps/{map}/anchors/{anchor}" { site: "sites", map: "maps", anchor: "anchors" }
);
resource_name!(
    /// `sites/{site}/maps/{map}/assets/{asset}`.
    AssetName = "sites/{site}/maps/{map}/assets/{asset}" { site: "sites", map: "maps", asset: "assets" }
);
resource_name!(
    /// `sites/{site}/maps/{map}/panoramas/{panorama}`.
    PanoramaName = "sites/{site}/maps/{map}/panoramas/{panorama}" { site: "sites", map: "maps", panorama: "panoramas" }
);
resource_name!(
    /// `sites/{site}/structures/{structure}`.
    StructureName = "sites/{site}/structures/{structure}" { site: "sites", structure: "structures" }
);
resource_name!(
    /// `sites/{site}/structures/{structure}/elements/{element}`.
    ElementName = "sites/{site}/structures/{structure}/elements/{element}" {
        site: "sites", structure: "structures", element: "elements"
    }
);
resource_name!(
    /// `sites/{site}/inspections/{inspection}`.
    InspectionName = "sites/{site}/inspections/{inspection}" { site: "sites", inspection: "inspections" }
);
resource_name!(
    /// `sites/{site}/inspections/{inspection}/annotations/{annotation}`.
    AnnotationName = "sites/{site}/inspections/{inspection}/annotations/{annotation}" {
        site: "sites", inspection: "inspections", annotation: "annotations"
    }
);
resource_name!(
    /// `sites/{site}/alignments/{alignment}`.
    AlignmentName = "sites/{site}/alignments/{alignment}" { site: "sites", alignment: "alignments" }
);
resource_name!(
    /// `tokens/{token}` (admin API).
    TokenName = "tokens/{token}" { token: "tokens" }
);

/// Names with a site: the site every check of a caller's rights starts from.
pub trait InSite {
    /// The `site` id.
    fn site_id(&self) -> &str;
    /// `sites/{site}`.
    fn site_name(&self) -> SiteName {
        SiteName { site: self.site_id().to_string() }
    }
}

macro_rules! in_site {
    ($($t:ty),+) => { $(impl InSite for $t { fn site_id(&self) -> &str { &self.site } })+ };
}
in_site!(
    SiteName,
    MapName,
    AnchorName,
    AssetName,
    PanoramaName,
    StructureName,
    ElementName,
    InspectionName,
    AnnotationName,
    AlignmentName
);

impl SiteName {
    /// `sites/{site}/maps/{map}`.
    pub fn map(&self, map: impl Into<String>) -> Result<MapName, NameError> {
        MapName::new(self.site.clone(), map)
    }
    /// `sites/{site}/inspections/{inspection}`.
    pub fn inspection(&self, inspection: impl Into<String>) -> Result<InspectionName, NameError> {
        InspectionName::new(self.site.clone(), inspection)
    }
    /// `sites/{site}/structures/{structure}`.
    pub fn structure(&self, structure: impl Into<String>) -> Result<StructureName, NameError> {
        StructureName::new(self.site.clone(), structure)
    }
    /// `sites/{site}/alignments/{alignment}`.
    pub fn alignment(&self, alignment: impl Into<String>) -> Result<AlignmentName, NameError> {
        AlignmentName::new(self.site.clone(), alignment)
    }
}

impl MapName {
    /// `sites/{site}/maps/{map}/anchors/{anchor}`.
    pub fn anchor(&self, anchor: impl Into<String>) -> Result<AnchorName, NameError> {
        AnchorName::new(self.site.clone(), self.map.clone(), anchor)
    }
    /// `sites/{site}/maps/{map}/assets/{asset}`.
    pub fn asset(&self, asset: impl Into<String>) -> Result<AssetName, NameError> {
        AssetName::new(self.site.clone(), self.map.clone(), asset)
    }
    /// `sites/{site}/maps/{map}/panoramas/{panorama}`.
    pub fn panorama(&self, panorama: impl Into<String>) -> Result<PanoramaName, NameError> {
        PanoramaName::new(self.site.clone(), self.map.clone(), panorama)
    }
}

macro_rules! map_child {
    ($($t:ty),+) => {
        $(impl $t {
            /// The map this resource belongs to.
            pub fn map_name(&self) -> MapName {
                MapName { site: self.site.clone(), map: self.map.clone() }
            }
        })+
    };
}
map_child!(AnchorName, AssetName, PanoramaName);

impl StructureName {
    /// `sites/{site}/structures/{structure}/elements/{element}`.
    pub fn element(&self, element: impl Into<String>) -> Result<ElementName, NameError> {
        ElementName::new(self.site.clone(), self.structure.clone(), element)
    }
}

impl ElementName {
    /// The structure this element belongs to.
    pub fn structure_name(&self) -> StructureName {
        StructureName { site: self.site.clone(), structure: self.structure.clone() }
    }
}

impl InspectionName {
    /// `sites/{site}/inspections/{inspection}/annotations/{annotation}`.
    pub fn annotation(&self, annotation: impl Into<String>) -> Result<AnnotationName, NameError> {
        AnnotationName::new(self.site.clone(), self.inspection.clone(), annotation)
    }
}

impl AnnotationName {
    /// The inspection this annotation belongs to.
    pub fn inspection_name(&self) -> InspectionName {
        InspectionName { site: self.site.clone(), inspection: self.inspection.clone() }
    }
}

/// The parent of a List of annotations: one inspection, or every inspection of
/// a site (`sites/{site}/inspections/-`, AIP-159).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum InspectionsParent {
    /// `sites/{site}/inspections/{inspection}`.
    One(InspectionName),
    /// `sites/{site}/inspections/-`.
    All(SiteName),
}

impl InspectionsParent {
    /// The pattern, with its wildcard.
    pub const PATTERN: &'static str = "sites/{site}/inspections/{inspection or -}";

    /// Parses an inspection name or the site's wildcard; errors name `field`.
    pub fn parse(field: &'static str, name: &str) -> Result<Self, NameError> {
        let [site, inspection] = split(field, name, Self::PATTERN, ["sites", "inspections"], true)?;
        let site = SiteName { site: site.to_string() };
        Ok(if inspection == "-" {
            InspectionsParent::All(site)
        } else {
            InspectionsParent::One(InspectionName { site: site.site, inspection: inspection.to_string() })
        })
    }

    /// The one inspection, or `None` for the wildcard.
    pub fn inspection(&self) -> Option<&InspectionName> {
        match self {
            InspectionsParent::One(i) => Some(i),
            InspectionsParent::All(_) => None,
        }
    }
}

impl InSite for InspectionsParent {
    fn site_id(&self) -> &str {
        match self {
            InspectionsParent::One(i) => i.site_id(),
            InspectionsParent::All(s) => s.site_id(),
        }
    }
}

impl fmt::Display for InspectionsParent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InspectionsParent::One(i) => i.fmt(f),
            InspectionsParent::All(s) => write!(f, "{s}/inspections/-"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_displays_and_rejects() {
        let m = MapName::parse("name", "sites/a/maps/b-1").expect("valid");
        assert_eq!((m.site(), m.map()), ("a", "b-1"));
        assert_eq!(m.to_string(), "sites/a/maps/b-1");
        assert_eq!(m.site_name().to_string(), "sites/a");
        assert!(MapName::parse("name", "sites/a/maps").is_err());
        assert!(MapName::parse("name", "sites/a/maps/b/").is_err());
        assert!(MapName::parse("name", "sites/a/maps/b/anchors/c").is_err());
        assert!(MapName::parse("name", "sites/A/maps/b").is_err());
        assert!(MapName::parse("name", "site/a/maps/b").is_err());
        assert!(MapName::parse("name", "sites/a/maps/-").is_err());
        assert!(MapName::new("a", "B").is_err());
        assert!(!valid_id(&"a".repeat(64)));
        let a = m.anchor("x").expect("valid");
        assert_eq!(AnchorName::parse("anchor", &a.to_string()), Ok(a.clone()));
        assert_eq!(a.map_name(), m);
    }

    #[test]
    fn wildcard_only_where_allowed() {
        let all = InspectionsParent::parse("parent", "sites/b/inspections/-").expect("valid");
        assert_eq!(all, InspectionsParent::All(SiteName::new("b").expect("valid")));
        assert_eq!(all.to_string(), "sites/b/inspections/-");
        assert_eq!(all.site_id(), "b");
        let one = InspectionsParent::parse("parent", "sites/b/inspections/i1").expect("valid");
        assert_eq!(one.inspection().map(|i| i.inspection()), Some("i1"));
        assert!(InspectionsParent::parse("parent", "sites/-/inspections/i1").is_err());
        assert!(InspectionName::parse("parent", "sites/b/inspections/-").is_err());
    }

    #[test]
    fn errors_name_the_field_and_echo_an_excerpt_only() {
        let long = format!("sites/{}", "x".repeat(10_000));
        let e = SiteName::parse("site", &long).expect_err("too long").to_string();
        assert!(e.starts_with("site: "), "{e}");
        assert!(e.len() < 300, "{} chars", e.len());
    }
}
