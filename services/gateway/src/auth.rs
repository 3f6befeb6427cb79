//! Bearer-token authentication. Tokens are stored hashed (SHA-256) in
//! PostgreSQL with a role and the sites they may touch; a bootstrap admin token
//! may come from config. Verified tokens are cached briefly, so a deleted token
//! stops working within [`CACHE_TTL`].

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use sim_kit::principal::{Principal, Role, hash_token};

use crate::error::Error;

/// How long a verified token is trusted without asking the database again.
pub const CACHE_TTL: Duration = Duration::from_secs(10);

/// Authenticates bearer tokens.
pub struct Authenticator {
    store: sim_store::Store,
    bootstrap_hash: Option<String>,
    secret: Vec<u8>,
    cache: Mutex<HashMap<String, (Principal, Instant)>>,
}

impl std::fmt::Debug for Authenticator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Authenticator").finish_non_exhaustive()
    }
}

impl Authenticator {
    pub fn new(store: sim_store::Store, bootstrap_token: &str, secret: Vec<u8>) -> Self {
        let bootstrap_hash = (!bootstrap_token.is_empty()).then(|| hash_token(bootstrap_token));
        Self { store, bootstrap_hash, secret, cache: Mutex::new(HashMap::new()) }
    }

    /// The secret principals are signed with.
    pub fn secret(&self) -> &[u8] {
        &self.secret
    }

    /// The token store.
    pub fn store(&self) -> &sim_store::Store {
        &self.store
    }

    /// Drops cached verifications (after a token is deleted).
    pub fn invalidate(&self) {
        if let Ok(mut c) = self.cache.lock() {
            c.clear();
        }
    }

    /// The principal of an `authorization` header value (`Bearer <token>`).
    pub async fn authenticate(&self, authorization: Option<&str>) -> Result<Principal, Error> {
        let value = authorization
            .ok_or(Error::Unauthenticated("missing authorization header: send `authorization: Bearer <token>`"))?;
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or(Error::Unauthenticated("authorization header must be `Bearer <token>`"))?;
        let hash = hash_token(token);
        if self.bootstrap_hash.as_deref() == Some(hash.as_str()) {
            return Ok(Principal {
                subject: "bootstrap".into(),
                role: Role::Admin,
                sites: vec!["*".into()],
                issued_at: 0,
            });
        }
        if let Ok(cache) = self.cache.lock()
            && let Some((p, at)) = cache.get(&hash)
            && at.elapsed() < CACHE_TTL
        {
            return Ok(p.clone());
        }
        let token = self.store.find_token_by_hash(&hash).await.map_err(Error::TokenStore)?;
        let Some(token) = token else {
            return Err(Error::Unauthenticated("unknown or revoked token"));
        };
        let p = Principal {
            subject: format!("tokens/{}", token.id),
            role: token.role,
            sites: token.sites.clone(),
            issued_at: 0,
        };
        if let Ok(mut cache) = self.cache.lock() {
            cache.insert(hash, (p.clone(), Instant::now()));
        }
        Ok(p)
    }
}
