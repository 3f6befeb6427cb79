//! The one authorization policy: which role may call which method, and which
//! role may do what on a session stream, declared once as data ([`POLICY`]).
//!
//! The gateway checks every call against it ([`allows`]) before forwarding;
//! the session service checks every operation on a `Join` stream against it
//! ([`allows_op`]) by the participant's *role* (from the signed principal),
//! never by the `kind` it declared. The README's policy table is generated
//! from it ([`markdown_table`]; a test compares the two).
//!
//! **Site rule.** Every call is also limited to the caller's sites: the
//! backend that parses a resource name checks that its site is one of the
//! token's ([`crate::Principal::require_site`]); lists return only the
//! token's sites. An admin is limited to its sites like anyone else (`*` =
//! every site).
//!
//! **Adding a method.** Reads (`Get*`, `List*`, `Download*`, `Compare*`,
//! `Export*`) are open to every role on its sites without a row. Anything
//! else needs a row in [`POLICY`]: a method without one is denied to every
//! role (deny by default).

use crate::principal::Role;
use sim_proto::service_names as s;

/// Who may call a method or run a stream operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Any of these roles.
    Roles(&'static [Role]),
    /// Only another SIM service, with an internal principal; never a token.
    Internal,
}

/// Which sites a call may touch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sites {
    /// Resources of the token's own sites (the backend checks the name).
    Own,
    /// Only a token of every site (`*`): creating a site, listing all tokens.
    All,
}

/// One row of the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rule {
    /// Fully qualified service (`sim.v1.MapStoreService`) or [`STREAM`].
    pub service: &'static str,
    /// Method (`CreateSite`) or stream operation (`annotation.create`).
    pub method: &'static str,
    pub access: Access,
    pub sites: Sites,
}

/// The pseudo service of the operations on a session `Join` stream.
pub const STREAM: &str = "sim.v1.SessionService/Join stream";

/// Every role, in the order of the policy table's columns.
pub const ROLES: [Role; 5] = [Role::Inspector, Role::RemoteExpert, Role::Robot, Role::AssetManager, Role::Admin];

/// Every role: reads, joining a session, who-am-i.
const ALL: &[Role] = &ROLES;
/// People inspecting (MR on site, VR remote): inspections and annotations.
const INSPECTORS: &[Role] = &[Role::Inspector, Role::RemoteExpert, Role::Admin];
/// Devices that localize, segment and move in a session.
const DEVICES: &[Role] = &[Role::Inspector, Role::RemoteExpert, Role::Robot, Role::Admin];
/// Data collection: maps, their assets and anchors.
const CAPTURE: &[Role] = &[Role::Robot, Role::Admin];
/// The site's structure and the tokens.
const ADMIN: &[Role] = &[Role::Admin];
/// What robots report.
const ROBOTS: &[Role] = &[Role::Robot, Role::Admin];

const fn rule(service: &'static str, method: &'static str, roles: &'static [Role]) -> Rule {
    Rule { service, method, access: Access::Roles(roles), sites: Sites::Own }
}

const fn every_site(r: Rule) -> Rule {
    Rule { sites: Sites::All, ..r }
}

/// The policy: every method that is not a read, and every stream operation.
pub const POLICY: &[Rule] = &[
    // AdminService: tokens.
    rule(s::ADMIN, "CreateToken", ADMIN),
    rule(s::ADMIN, "DeleteToken", ADMIN),
    every_site(rule(s::ADMIN, "ListTokens", ADMIN)),
    rule(s::ADMIN, "WhoAmI", ALL),
    // MapStoreService: sites, structures and elements are the admin's.
    every_site(rule(s::MAP_STORE, "CreateSite", ADMIN)),
    rule(s::MAP_STORE, "UpdateSite", ADMIN),
    rule(s::MAP_STORE, "DeleteSite", ADMIN),
    rule(s::MAP_STORE, "CreateStructure", ADMIN),
    rule(s::MAP_STORE, "UpdateStructure", ADMIN),
    rule(s::MAP_STORE, "DeleteStructure", ADMIN),
    rule(s::MAP_STORE, "CreateElement", ADMIN),
    rule(s::MAP_STORE, "DeleteElement", ADMIN),
    // Maps and anchors: data collection.
    rule(s::MAP_STORE, "CreateMap", CAPTURE),
    rule(s::MAP_STORE, "UpdateMap", CAPTURE),
    rule(s::MAP_STORE, "DeleteMap", CAPTURE),
    rule(s::MAP_STORE, "UploadMapAsset", CAPTURE),
    rule(s::MAP_STORE, "CreateAnchorRecord", CAPTURE),
    rule(s::MAP_STORE, "UpdateAnchor", CAPTURE),
    rule(s::MAP_STORE, "DeleteAnchor", CAPTURE),
    // Panoramas (360° cameras, robots, inspectors) and device alignments.
    rule(s::MAP_STORE, "CreatePanorama", DEVICES),
    rule(s::MAP_STORE, "DeletePanorama", DEVICES),
    rule(s::MAP_STORE, "CreateAlignment", DEVICES),
    // Inspections and their annotations: the inspectors.
    rule(s::MAP_STORE, "CreateInspection", INSPECTORS),
    rule(s::MAP_STORE, "UpdateInspection", INSPECTORS),
    rule(s::MAP_STORE, "DeleteInspection", INSPECTORS),
    rule(s::MAP_STORE, "CreateAnnotation", INSPECTORS),
    rule(s::MAP_STORE, "UpdateAnnotation", INSPECTORS),
    rule(s::MAP_STORE, "DeleteAnnotation", INSPECTORS),
    // LocalizationService: anchors (and moving them) are data collection;
    // localizing a device is for every device.
    rule(s::LOCALIZATION, "CreateAnchor", CAPTURE),
    rule(s::LOCALIZATION, "BatchCreateAnchors", CAPTURE),
    rule(s::LOCALIZATION, "UpdateReferencePoses", CAPTURE),
    rule(s::LOCALIZATION, "Localize", DEVICES),
    rule(s::LOCALIZATION, "LocalizeRig", DEVICES),
    rule(s::LOCALIZATION, "LocalizePanorama", DEVICES),
    // SegmentationService.
    rule(s::SEGMENTATION, "Segment", DEVICES),
    rule(s::SEGMENTATION, "Measure", DEVICES),
    // SessionService: anyone may join (an asset manager watches); what a
    // participant may do on the stream is below. Site changes come only from
    // localization.
    rule(s::SESSION, "Join", ALL),
    Rule { service: s::SESSION, method: "NotifySiteChange", access: Access::Internal, sites: Sites::Own },
    // Operations on a Join stream, by the participant's role.
    rule(STREAM, StreamOp::Pose.as_str(), DEVICES),
    // Choosing one's own alignment only sets the frame one sees the session in.
    rule(STREAM, StreamOp::Alignment.as_str(), ALL),
    rule(STREAM, StreamOp::AnnotationCreate.as_str(), INSPECTORS),
    rule(STREAM, StreamOp::AnnotationUpdate.as_str(), INSPECTORS),
    rule(STREAM, StreamOp::AnnotationDelete.as_str(), INSPECTORS),
    rule(STREAM, StreamOp::RobotTarget.as_str(), INSPECTORS),
    rule(STREAM, StreamOp::RobotStatus.as_str(), ROBOTS),
];

/// Method prefixes that only read: open to every role on its sites.
pub const READ_PREFIXES: [&str; 5] = ["Get", "List", "Download", "Compare", "Export"];

/// An operation on a session `Join` stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamOp {
    Pose,
    Alignment,
    AnnotationCreate,
    AnnotationUpdate,
    AnnotationDelete,
    RobotTarget,
    RobotStatus,
}

impl StreamOp {
    pub const ALL: [StreamOp; 7] = [
        StreamOp::Pose,
        StreamOp::Alignment,
        StreamOp::AnnotationCreate,
        StreamOp::AnnotationUpdate,
        StreamOp::AnnotationDelete,
        StreamOp::RobotTarget,
        StreamOp::RobotStatus,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            StreamOp::Pose => "pose",
            StreamOp::Alignment => "alignment",
            StreamOp::AnnotationCreate => "annotation.create",
            StreamOp::AnnotationUpdate => "annotation.update",
            StreamOp::AnnotationDelete => "annotation.delete",
            StreamOp::RobotTarget => "robot_target",
            StreamOp::RobotStatus => "robot_status",
        }
    }
}

/// The rule of `/{service}/{method}`: its row, the read rule, or deny by default.
pub fn rule_of(service: &str, method: &str) -> Rule {
    if let Some(r) = POLICY.iter().find(|r| r.service == service && r.method == method) {
        return *r;
    }
    let roles = if READ_PREFIXES.iter().any(|p| method.starts_with(p)) { ALL } else { &[] };
    Rule { service: "", method: "", access: Access::Roles(roles), sites: Sites::Own }
}

/// Who may call `/{service}/{method}`.
pub fn access(service: &str, method: &str) -> Access {
    rule_of(service, method).access
}

/// Whether a token of `role` may call `/{service}/{method}`.
pub fn allows(role: Role, service: &str, method: &str) -> bool {
    matches!(access(service, method), Access::Roles(roles) if roles.contains(&role))
}

/// Whether a participant of `role` may run `op` on its session stream.
pub fn allows_op(role: Role, op: StreamOp) -> bool {
    allows(role, STREAM, op.as_str())
}

/// Whether `/{service}/{method}` accepts only internal principals.
pub fn internal_only(service: &str, method: &str) -> bool {
    access(service, method) == Access::Internal
}

/// The README's policy table: every row of [`POLICY`], then the read rule
/// and the default. (Stable when a read RPC is added: it needs no row.)
pub fn markdown_table() -> String {
    let mut out = String::from("| method | inspector | remote-expert | robot | asset-manager | admin | sites |\n");
    out.push_str("|---|---|---|---|---|---|---|\n");
    let mut line = |label: String, rule: Rule| {
        out.push_str(&format!("| {label} |"));
        for role in ROLES {
            let cell = match rule.access {
                Access::Internal => "internal only",
                Access::Roles(r) if r.contains(&role) => "yes",
                Access::Roles(_) => "—",
            };
            out.push_str(&format!(" {cell} |"));
        }
        out.push_str(match rule.sites {
            Sites::Own => " own |\n",
            Sites::All => " `*` only |\n",
        });
    };
    for r in POLICY {
        let label = if r.service == STREAM {
            format!("`Join` stream: `{}`", r.method)
        } else {
            format!("`{}.{}`", r.service.rsplit('.').next().unwrap_or(r.service), r.method)
        };
        line(label, *r);
    }
    let reads = READ_PREFIXES.iter().map(|p| format!("`{p}*`")).collect::<Vec<_>>().join(", ");
    line(format!("any other {reads}"), rule_of("", "Get"));
    line("any other method".into(), rule_of("", ""));
    out
}

/// Every `(service, method)` of the `sim.v1` API, from the descriptor set.
pub fn api_methods() -> Vec<(String, String)> {
    use prost::Message as _;
    let Ok(set) = prost_types::FileDescriptorSet::decode(sim_proto::FILE_DESCRIPTOR_SET) else { return Vec::new() };
    let mut out = Vec::new();
    for file in set.file {
        let package = file.package().to_string();
        for svc in &file.service {
            for m in &svc.method {
                out.push((format!("{package}.{}", svc.name()), m.name().to_string()));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_roles() {
        // Finding 6 of issue 13: the roles as admin.proto documents them.
        assert!(!allows(Role::Inspector, s::LOCALIZATION, "UpdateReferencePoses"));
        assert!(!allows(Role::Inspector, s::LOCALIZATION, "CreateAnchor"));
        assert!(!allows(Role::Inspector, s::MAP_STORE, "CreateAnchorRecord"));
        assert!(!allows(Role::Inspector, s::MAP_STORE, "UpdateAnchor"));
        for m in ["CreateInspection", "UpdateInspection", "DeleteInspection", "CreateAnnotation", "CreateElement"] {
            assert!(!allows(Role::Robot, s::MAP_STORE, m), "{m}");
        }
        assert!(allows(Role::Robot, s::MAP_STORE, "CreateAnchorRecord"));
        assert!(allows(Role::Inspector, s::MAP_STORE, "CreateAnnotation"));
        assert!(!allows(Role::AssetManager, s::MAP_STORE, "CreateAnnotation"));
        assert!(allows(Role::AssetManager, s::MAP_STORE, "ListAnnotations"));
        assert!(!allows_op(Role::AssetManager, StreamOp::AnnotationCreate));
        assert!(!allows_op(Role::AssetManager, StreamOp::RobotTarget));
        for role in ROLES {
            assert!(!allows(role, s::SESSION, "NotifySiteChange"));
        }
    }

    #[test]
    fn unknown_writes_are_denied_and_reads_open() {
        for role in ROLES {
            assert!(!allows(role, s::MAP_STORE, "PurgeEverything"), "{role:?}");
            assert!(allows(role, s::MAP_STORE, "CompareInspections"), "{role:?}");
            assert!(allows(role, s::MAP_STORE, "ExportInspection"), "{role:?}");
        }
    }

    #[test]
    fn every_row_names_a_method_of_the_api() {
        let api = api_methods();
        assert!(api.len() > 40, "descriptor set read: {} methods", api.len());
        for r in POLICY.iter().filter(|r| r.service != STREAM) {
            assert!(
                api.iter().any(|(s, m)| s == r.service && m == r.method),
                "stale policy row {}/{}",
                r.service,
                r.method
            );
        }
    }
}
