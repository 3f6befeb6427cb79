//! Bearer-token authentication. Tokens are stored hashed (SHA-256) in
//! PostgreSQL with a role, the sites they may touch and an expiry; a
//! bootstrap admin token may come from config. Verified tokens are cached for
//! `SIM_TOKEN_CACHE_MS` (1 s), so a token revoked on any replica stops working
//! everywhere within that; the replica that deletes it forgets it at once.
//! Failed authentications are counted per source address: past
//! `SIM_AUTH_FAILURES_PER_MINUTE`, calls from it are throttled.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use chrono::{DateTime, Utc};
use sim_kit::principal::{Principal, Role, hash_token};

use crate::error::Error;

/// Most source addresses whose failures are remembered (a flood of spoofed
/// sources cannot grow the table without bound; the oldest window is dropped).
const MAX_TRACKED_SOURCES: usize = 65_536;

/// A verified caller.
#[derive(Debug, Clone)]
pub struct Verified {
    pub principal: Principal,
    /// SHA-256 of the bearer secret: the key to check it again.
    pub hash: String,
    /// When the token expires (`None`: never, the bootstrap token).
    pub expire_time: Option<DateTime<Utc>>,
}

#[derive(Debug, Clone)]
struct Cached {
    verified: Verified,
    at: Instant,
}

/// Authentication settings.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub cache_ttl: Duration,
    pub failures_per_minute: u32,
}

impl Settings {
    pub fn from_args(a: &sim_kit::ServerArgs) -> Self {
        Self { cache_ttl: Duration::from_millis(a.token_cache_ms), failures_per_minute: a.auth_failures_per_minute }
    }
}

/// Authenticates bearer tokens.
pub struct Authenticator {
    store: sim_store::Store,
    bootstrap_hash: Option<String>,
    secret: Vec<u8>,
    settings: Settings,
    cache: Mutex<HashMap<String, Cached>>,
    /// Per source address: start of its one-minute window and failures in it.
    failures: Mutex<HashMap<IpAddr, (Instant, u32)>>,
}

impl std::fmt::Debug for Authenticator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Authenticator").finish_non_exhaustive()
    }
}

const WINDOW: Duration = Duration::from_secs(60);

impl Authenticator {
    pub fn new(store: sim_store::Store, bootstrap_token: &str, secret: Vec<u8>, settings: Settings) -> Self {
        let bootstrap_hash = (!bootstrap_token.is_empty()).then(|| hash_token(bootstrap_token));
        Self {
            store,
            bootstrap_hash,
            secret,
            settings,
            cache: Mutex::new(HashMap::new()),
            failures: Mutex::new(HashMap::new()),
        }
    }

    /// The secret principals are signed with.
    pub fn secret(&self) -> &[u8] {
        &self.secret
    }

    /// The token store.
    pub fn store(&self) -> &sim_store::Store {
        &self.store
    }

    /// How often open streams re-check their token.
    pub fn recheck_interval(&self) -> Duration {
        self.settings.cache_ttl.max(Duration::from_millis(50))
    }

    /// Drops cached verifications (after a token is deleted).
    pub fn invalidate(&self) {
        if let Ok(mut c) = self.cache.lock() {
            c.clear();
        }
    }

    /// The caller of an `authorization` header value (`Bearer <token>`) from
    /// `source`: refused with [`Error::Throttled`] while the source has failed
    /// too often.
    pub async fn authenticate_from(
        &self,
        authorization: Option<&str>,
        source: Option<IpAddr>,
    ) -> Result<Verified, Error> {
        if let Some(ip) = source
            && let Some(retry_after) = self.throttled(ip)
        {
            return Err(Error::Throttled { retry_after });
        }
        let res = self.verify(authorization).await;
        if let (Err(Error::Unauthenticated(_)), Some(ip)) = (&res, source) {
            self.record_failure(ip);
        }
        res
    }

    /// Whether the token with `hash` is still valid (not revoked, not
    /// expired): from the cache while fresh, else from the token table.
    pub async fn still_valid(&self, hash: &str) -> bool {
        match self.verify_hash(hash.to_string()).await {
            Ok(_) => true,
            // A token-store outage does not end open streams.
            Err(Error::TokenStore(_)) => true,
            Err(_) => false,
        }
    }

    async fn verify(&self, authorization: Option<&str>) -> Result<Verified, Error> {
        let value = authorization
            .ok_or(Error::Unauthenticated("missing authorization header: send `authorization: Bearer <token>`"))?;
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or(Error::Unauthenticated("authorization header must be `Bearer <token>`"))?;
        self.verify_hash(hash_token(token)).await
    }

    async fn verify_hash(&self, hash: String) -> Result<Verified, Error> {
        if self.bootstrap_hash.as_deref() == Some(hash.as_str()) {
            let principal =
                Principal { subject: "bootstrap".into(), role: Role::Admin, sites: vec!["*".into()], issued_at: 0 };
            return Ok(Verified { principal, hash, expire_time: None });
        }
        let now = Utc::now();
        if let Ok(cache) = self.cache.lock()
            && let Some(c) = cache.get(&hash)
            && c.at.elapsed() < self.settings.cache_ttl
        {
            if c.verified.expire_time.is_some_and(|t| t <= now) {
                return Err(Error::Unauthenticated("token expired"));
            }
            return Ok(c.verified.clone());
        }
        let token = self.store.find_token_by_hash(&hash).await.map_err(Error::TokenStore)?;
        let Some(token) = token else {
            if let Ok(mut cache) = self.cache.lock() {
                cache.remove(&hash);
            }
            return Err(Error::Unauthenticated("unknown or revoked token"));
        };
        if token.expire_time.is_some_and(|t| t <= now) {
            return Err(Error::Unauthenticated("token expired"));
        }
        let principal =
            Principal { subject: format!("tokens/{}", token.id), role: token.role, sites: token.sites, issued_at: 0 };
        let verified = Verified { principal, hash: hash.clone(), expire_time: token.expire_time };
        if let Ok(mut cache) = self.cache.lock() {
            if cache.len() > MAX_TRACKED_SOURCES {
                cache.retain(|_, c| c.at.elapsed() < self.settings.cache_ttl);
            }
            cache.insert(hash, Cached { verified: verified.clone(), at: Instant::now() });
        }
        Ok(verified)
    }

    /// How long `ip` must wait, if it failed too often in its window.
    fn throttled(&self, ip: IpAddr) -> Option<Duration> {
        let failures = self.failures.lock().ok()?;
        let (start, n) = failures.get(&ip)?;
        let elapsed = start.elapsed();
        (elapsed < WINDOW && *n >= self.settings.failures_per_minute).then(|| WINDOW - elapsed)
    }

    fn record_failure(&self, ip: IpAddr) {
        let Ok(mut failures) = self.failures.lock() else { return };
        if failures.len() >= MAX_TRACKED_SOURCES {
            failures.retain(|_, (start, _)| start.elapsed() < WINDOW);
        }
        let entry = failures.entry(ip).or_insert((Instant::now(), 0));
        if entry.0.elapsed() >= WINDOW {
            *entry = (Instant::now(), 0);
        }
        entry.1 += 1;
        if entry.1 == self.settings.failures_per_minute {
            tracing::warn!(source = %ip, failures = entry.1, "authentication failures throttled");
        }
    }
}
