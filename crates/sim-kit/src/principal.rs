//! The verified caller. The gateway authenticates the bearer token, then passes
//! the principal to backends in `x-sim-principal` (base64 JSON) signed with an
//! HMAC-SHA256 in `x-sim-principal-sig`. Backends trust the principal only when
//! the signature verifies with the shared internal secret, and the gateway
//! strips both headers from incoming calls, so a client cannot forge them.
//!
//! **Architecture Invariant:** authorization by *role* follows the one policy
//! ([`crate::policy`]): the gateway checks every call, the session service
//! every stream operation; authorization by *site* happens in the backend that
//! parses the resource name ([`Principal::require_site`]). An admin is limited
//! to its sites like any other role.
//!
//! Service-to-service calls (`NotifySiteChange`) carry, besides the caller's
//! principal, an *internal mark* ([`mark_internal`]): an HMAC over the
//! principal and the calling service's name. The gateway strips it from
//! incoming calls and never adds it, so no token can produce one.

use base64::Engine as _;
use hmac::{Hmac, Mac};
use serde::{Deserialize, Serialize};
use sha2::Sha256;
use tonic::metadata::MetadataMap;

/// Metadata key of the encoded principal.
pub const PRINCIPAL_HEADER: &str = "x-sim-principal";
/// Metadata key of its signature.
pub const SIGNATURE_HEADER: &str = "x-sim-principal-sig";
/// Signed principals older than this are rejected (replay window), seconds.
const MAX_AGE_SECS: i64 = 300;

/// What a caller may do (mirrors `sim.v1.Role`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    Inspector,
    RemoteExpert,
    Robot,
    AssetManager,
    Admin,
}

impl Role {
    /// Parses `inspector`, `remote-expert`, `robot`, `asset-manager`, `admin`.
    pub fn parse(s: &str) -> Option<Role> {
        Some(match s {
            "inspector" => Role::Inspector,
            "remote-expert" => Role::RemoteExpert,
            "robot" => Role::Robot,
            "asset-manager" => Role::AssetManager,
            "admin" => Role::Admin,
            _ => return None,
        })
    }

    /// The stored spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Inspector => "inspector",
            Role::RemoteExpert => "remote-expert",
            Role::Robot => "robot",
            Role::AssetManager => "asset-manager",
            Role::Admin => "admin",
        }
    }

    /// Whether this role may call `/{service}/{method}`: the one policy,
    /// [`crate::policy`].
    pub fn may_call(self, service: &str, method: &str) -> bool {
        crate::policy::allows(self, service, method)
    }
}

/// The caller may not touch what it asked for: `PERMISSION_DENIED`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AccessDenied {
    #[error("principal {subject} may not access site {site:?}")]
    Site { subject: String, site: String },
    #[error("principal {subject} is limited to sites {sites:?}")]
    AllSites { subject: String, sites: Vec<String> },
}

impl crate::service_error::ServiceError for AccessDenied {
    fn code(&self) -> tonic::Code {
        tonic::Code::PermissionDenied
    }
}

crate::impl_status_from!(AccessDenied);

/// A verified caller identity.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Principal {
    /// Token name (`tokens/{id}`) or `bootstrap`.
    pub subject: String,
    pub role: Role,
    /// Site ids this caller may touch; `*` = all.
    pub sites: Vec<String>,
    /// Unix seconds when the gateway signed it.
    #[serde(default)]
    pub issued_at: i64,
}

impl Principal {
    /// Whether the caller may touch `site`.
    pub fn can_access_site(&self, site: &str) -> bool {
        self.sites.iter().any(|s| s == "*" || s == site)
    }

    /// [`AccessDenied`] (`PERMISSION_DENIED`) unless the caller may touch `site`.
    pub fn require_site(&self, site: &str) -> Result<(), AccessDenied> {
        if self.can_access_site(site) {
            Ok(())
        } else {
            Err(AccessDenied::Site { subject: self.subject.clone(), site: site.to_string() })
        }
    }

    /// [`AccessDenied`] unless the caller may touch every site (`*`).
    pub fn require_all_sites(&self) -> Result<(), AccessDenied> {
        if self.sites.iter().any(|s| s == "*") {
            Ok(())
        } else {
            Err(AccessDenied::AllSites { subject: self.subject.clone(), sites: self.sites.clone() })
        }
    }

    /// Writes the signed principal into `metadata` (gateway side).
    pub fn sign_into(&self, secret: &[u8], metadata: &mut http::HeaderMap) {
        let mut p = self.clone();
        p.issued_at = chrono::Utc::now().timestamp();
        let json = serde_json::to_vec(&p).unwrap_or_default();
        let value = base64::engine::general_purpose::STANDARD.encode(json);
        let sig = sign(secret, value.as_bytes());
        if let (Ok(v), Ok(s)) = (value.parse(), sig.parse()) {
            metadata.insert(PRINCIPAL_HEADER, v);
            metadata.insert(SIGNATURE_HEADER, s);
        }
    }

    /// Reads and verifies the principal from request metadata (backend side).
    /// [`Unauthenticated`] when missing, unsigned, forged or expired.
    pub fn from_metadata(metadata: &MetadataMap, secret: &[u8]) -> Result<Principal, Unauthenticated> {
        let value = metadata
            .get(PRINCIPAL_HEADER)
            .and_then(|v| v.to_str().ok())
            .ok_or(Unauthenticated("missing caller identity: call through the gateway"))?;
        let sig = metadata
            .get(SIGNATURE_HEADER)
            .and_then(|v| v.to_str().ok())
            .ok_or(Unauthenticated("unsigned caller identity"))?;
        if !verify(secret, value.as_bytes(), sig) {
            return Err(Unauthenticated("caller identity signature does not verify"));
        }
        let json = base64::engine::general_purpose::STANDARD
            .decode(value)
            .map_err(|_| Unauthenticated("caller identity is not base64"))?;
        let p: Principal =
            serde_json::from_slice(&json).map_err(|_| Unauthenticated("caller identity is malformed"))?;
        let age = chrono::Utc::now().timestamp() - p.issued_at;
        if !(-MAX_AGE_SECS..=MAX_AGE_SECS).contains(&age) {
            return Err(Unauthenticated("caller identity expired"));
        }
        Ok(p)
    }
}

/// Metadata key of the internal mark: `{service}.{hmac}`.
pub const INTERNAL_HEADER: &str = "x-sim-internal";

fn internal_mac(secret: &[u8], service: &str, principal_value: &[u8]) -> String {
    let mut data = Vec::with_capacity(service.len() + principal_value.len() + 10);
    data.extend_from_slice(b"internal\0");
    data.extend_from_slice(service.as_bytes());
    data.push(0);
    data.extend_from_slice(principal_value);
    sign(secret, &data)
}

/// Marks the principal already signed into `metadata` as sent by the SIM
/// service `service` (letters, digits, '-'): only services holding the
/// internal secret can, and only internal methods need it.
pub fn mark_internal(metadata: &mut MetadataMap, secret: &[u8], service: &str) {
    let Some(value) = metadata.get(PRINCIPAL_HEADER).map(|v| v.as_encoded_bytes().to_vec()) else { return };
    let mark = format!("{service}.{}", internal_mac(secret, service, &value));
    if let Ok(v) = mark.parse() {
        metadata.insert(INTERNAL_HEADER, v);
    }
}

/// The SIM service that made this call, when it carries a valid internal mark.
pub fn internal_caller(metadata: &MetadataMap, secret: &[u8]) -> Option<String> {
    let value = metadata.get(PRINCIPAL_HEADER)?.as_encoded_bytes();
    let mark = metadata.get(INTERNAL_HEADER)?.to_str().ok()?;
    let (service, mac) = mark.split_once('.')?;
    let expected = internal_mac(secret, service, value);
    // Constant-time compare of the two hex strings.
    let ok =
        expected.len() == mac.len() && expected.bytes().zip(mac.bytes()).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0;
    ok.then(|| service.to_string())
}

/// The caller is not a SIM service but the method is internal: `PERMISSION_DENIED`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{method} may be called only by SIM services, not by {subject}")]
pub struct InternalOnly {
    pub method: &'static str,
    pub subject: String,
}

impl crate::service_error::ServiceError for InternalOnly {
    fn code(&self) -> tonic::Code {
        tonic::Code::PermissionDenied
    }
}

crate::impl_status_from!(InternalOnly);

/// The caller's identity is missing or does not verify: `UNAUTHENTICATED`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Unauthenticated(pub &'static str);

impl crate::service_error::ServiceError for Unauthenticated {
    fn code(&self) -> tonic::Code {
        tonic::Code::Unauthenticated
    }
}

crate::impl_status_from!(Unauthenticated);

/// Verifies signed principals on a backend.
#[derive(Clone)]
pub struct Verifier {
    secret: std::sync::Arc<Vec<u8>>,
}

impl std::fmt::Debug for Verifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Verifier(..)")
    }
}

impl Verifier {
    pub fn new(secret: Vec<u8>) -> Self {
        Self { secret: std::sync::Arc::new(secret) }
    }

    /// The verified principal of `req`.
    pub fn principal<T>(&self, req: &tonic::Request<T>) -> Result<Principal, Unauthenticated> {
        Principal::from_metadata(req.metadata(), &self.secret)
    }

    pub fn secret(&self) -> &[u8] {
        &self.secret
    }

    /// The verified principal of `req`, which must carry an internal mark
    /// (a call from another SIM service for internal `method`).
    pub fn internal_principal<T>(
        &self,
        req: &tonic::Request<T>,
        method: &'static str,
    ) -> Result<Principal, tonic::Status> {
        let p = self.principal(req)?;
        match internal_caller(req.metadata(), &self.secret) {
            Some(_) => Ok(p),
            None => Err(InternalOnly { method, subject: p.subject }.into()),
        }
    }
}

fn sign(secret: &[u8], data: &[u8]) -> String {
    let mut mac = match Hmac::<Sha256>::new_from_slice(secret) {
        Ok(m) => m,
        Err(_) => return String::new(),
    };
    mac.update(data);
    hex::encode(mac.finalize().into_bytes())
}

fn verify(secret: &[u8], data: &[u8], sig_hex: &str) -> bool {
    let Ok(sig) = hex::decode(sig_hex) else { return false };
    let Ok(mut mac) = Hmac::<Sha256>::new_from_slice(secret) else { return false };
    mac.update(data);
    mac.verify_slice(&sig).is_ok()
}

/// 32 random bytes, hex-encoded, for a per-process internal secret.
pub fn random_secret() -> Vec<u8> {
    let bytes: [u8; 32] = rand::random();
    hex::encode(bytes).into_bytes()
}

/// SHA-256 hex of a bearer secret, as stored in the token table.
pub fn hash_token(secret: &str) -> String {
    use sha2::Digest;
    hex::encode(Sha256::digest(secret.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_principal_round_trips_and_forgery_fails() {
        let p = Principal { subject: "tokens/a".into(), role: Role::Inspector, sites: vec!["s1".into()], issued_at: 0 };
        let mut h = http::HeaderMap::new();
        p.sign_into(b"secret", &mut h);
        let md = MetadataMap::from_headers(h.clone());
        let back = Principal::from_metadata(&md, b"secret").expect("verifies");
        assert_eq!(back.subject, p.subject);
        assert!(Principal::from_metadata(&md, b"other").is_err());
        assert!(back.require_site("s1").is_ok());
        assert!(back.require_site("s2").is_err());
    }

    #[test]
    fn internal_mark_verifies_only_with_the_secret_and_the_principal() {
        let p = Principal { subject: "tokens/a".into(), role: Role::Admin, sites: vec!["*".into()], issued_at: 0 };
        let mut h = http::HeaderMap::new();
        p.sign_into(b"secret", &mut h);
        let mut md = MetadataMap::from_headers(h);
        assert_eq!(internal_caller(&md, b"secret"), None);
        mark_internal(&mut md, b"secret", "localization");
        assert_eq!(internal_caller(&md, b"secret").as_deref(), Some("localization"));
        assert_eq!(internal_caller(&md, b"other"), None);
        // The mark is bound to the principal it was made for.
        let mut h2 = http::HeaderMap::new();
        Principal { subject: "tokens/b".into(), ..p }.sign_into(b"secret", &mut h2);
        let mut md2 = MetadataMap::from_headers(h2);
        md2.insert(INTERNAL_HEADER, md.get(INTERNAL_HEADER).unwrap().clone());
        assert_eq!(internal_caller(&md2, b"secret"), None);
    }

    #[test]
    fn an_admin_is_limited_to_its_sites() {
        let p = Principal { subject: "tokens/a".into(), role: Role::Admin, sites: vec!["s1".into()], issued_at: 0 };
        assert!(p.require_site("s1").is_ok());
        assert!(p.require_site("s2").is_err());
        assert!(p.require_all_sites().is_err());
    }

    #[test]
    fn roles_gate_writes() {
        use sim_proto::service_names as s;
        assert!(Role::AssetManager.may_call(s::MAP_STORE, "ListAnnotations"));
        assert!(!Role::AssetManager.may_call(s::MAP_STORE, "CreateAnnotation"));
        assert!(Role::Inspector.may_call(s::MAP_STORE, "CreateAnnotation"));
        assert!(!Role::Inspector.may_call(s::MAP_STORE, "CreateSite"));
        assert!(!Role::Inspector.may_call(s::ADMIN, "CreateToken"));
        assert!(Role::Admin.may_call(s::ADMIN, "CreateToken"));
        assert!(Role::Robot.may_call(s::MAP_STORE, "CreateAnchorRecord"));
    }
}
