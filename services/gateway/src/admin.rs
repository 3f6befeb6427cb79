//! `sim.v1.AdminService`: token management, served by the gateway itself.

use std::sync::Arc;

use sim_kit::names::{SiteName, TokenName};
use sim_kit::principal::{Principal, Role};

use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_server::AdminService;
use tonic::{Request, Response, Status};

use crate::auth::Authenticator;
use crate::error::Error;

/// Token lifetimes: the default for a token that asks for none, the longest.
#[derive(Debug, Clone, Copy)]
pub struct Lifetimes {
    pub default: chrono::Duration,
    pub max: chrono::Duration,
}

impl Lifetimes {
    pub fn from_args(a: &sim_kit::ServerArgs) -> Self {
        let secs = |s: u64| chrono::Duration::seconds(i64::try_from(s).unwrap_or(i64::MAX / 1000).min(i64::MAX / 1000));
        let max = secs(a.token_max_ttl_secs.max(1));
        Self { default: secs(a.token_default_ttl_secs.max(1)).min(max), max }
    }
}

/// The admin service.
#[derive(Debug)]
pub struct Admin {
    auth: Arc<Authenticator>,
    lifetimes: Lifetimes,
}

impl Admin {
    pub fn new(auth: Arc<Authenticator>, lifetimes: Lifetimes) -> Self {
        Self { auth, lifetimes }
    }

    async fn caller<T>(&self, req: &Request<T>) -> Result<Principal, Error> {
        let bearer = req.metadata().get("authorization").and_then(|v| v.to_str().ok());
        let source = req.remote_addr().map(|a| a.ip());
        Ok(self.auth.authenticate_from(bearer, source).await?.principal)
    }

    /// The caller, if the policy lets its role call `method`.
    async fn allowed<T>(&self, req: &Request<T>, method: &'static str) -> Result<Principal, Error> {
        let p = self.caller(req).await?;
        if !sim_kit::policy::allows(p.role, sim_proto::service_names::ADMIN, method) {
            return Err(Error::NotAdmin { role: p.role.as_str() });
        }
        Ok(p)
    }
}

fn role_from_pb(v: i32) -> Result<Role, Error> {
    match pb::Role::try_from(v) {
        Ok(pb::Role::Inspector) => Ok(Role::Inspector),
        Ok(pb::Role::RemoteExpert) => Ok(Role::RemoteExpert),
        Ok(pb::Role::Robot) => Ok(Role::Robot),
        Ok(pb::Role::AssetManager) => Ok(Role::AssetManager),
        Ok(pb::Role::Admin) => Ok(Role::Admin),
        Ok(pb::Role::Unspecified) => Err(Error::invalid("token.role: required")),
        Err(_) => Err(Error::invalid(format!("token.role: unknown value {v}"))),
    }
}

fn role_to_pb(r: Role) -> pb::Role {
    match r {
        Role::Inspector => pb::Role::Inspector,
        Role::RemoteExpert => pb::Role::RemoteExpert,
        Role::Robot => pb::Role::Robot,
        Role::AssetManager => pb::Role::AssetManager,
        Role::Admin => pb::Role::Admin,
    }
}

fn token_to_pb(t: &sim_store::tokens::TokenRow) -> pb::Token {
    pb::Token {
        name: TokenName::new(t.id.clone()).map_or_else(|_| format!("tokens/{}", t.id), |n| n.to_string()),
        display_name: t.display_name.clone(),
        role: role_to_pb(t.role) as i32,
        sites: t.sites.clone(),
        create_time: Some(prost_types::Timestamp {
            seconds: t.create_time.timestamp(),
            nanos: t.create_time.timestamp_subsec_nanos() as i32,
        }),
        expire_time: t
            .expire_time
            .map(|e| prost_types::Timestamp { seconds: e.timestamp(), nanos: e.timestamp_subsec_nanos() as i32 }),
    }
}

/// A validated CreateToken request.
struct NewToken {
    display_name: String,
    role: Role,
    sites: Vec<String>,
    expire_time: chrono::DateTime<chrono::Utc>,
}

fn validate_create(req: pb::CreateTokenRequest, lifetimes: Lifetimes) -> Result<NewToken, Error> {
    let token = req.token.ok_or_else(|| Error::invalid("token: required"))?;
    let role = role_from_pb(token.role)?;
    if token.sites.is_empty() {
        return Err(Error::invalid("token.sites: list at least one site id, or \"*\""));
    }
    for s in &token.sites {
        if s != "*" {
            SiteName::new(s.as_str()).map_err(|e| Error::invalid(format!("token.sites: {e}")))?;
        }
    }
    if token.display_name.chars().count() > 256 {
        return Err(Error::invalid("token.display_name: at most 256 characters"));
    }
    let now = chrono::Utc::now();
    let expire_time = match token.expire_time {
        None => now + lifetimes.default,
        Some(t) => {
            let nanos = u32::try_from(t.nanos).ok().filter(|n| *n < 1_000_000_000);
            let at = nanos
                .and_then(|n| chrono::DateTime::from_timestamp(t.seconds, n))
                .ok_or_else(|| Error::invalid("token.expire_time: not a valid timestamp"))?;
            if at <= now {
                return Err(Error::invalid("token.expire_time: must be in the future"));
            }
            if at > now + lifetimes.max {
                return Err(Error::invalid(format!(
                    "token.expire_time: at most {} s from now ({})",
                    lifetimes.max.num_seconds(),
                    sim_kit::env::TOKEN_MAX_TTL_SECS
                )));
            }
            at
        }
    };
    Ok(NewToken { display_name: token.display_name, role, sites: token.sites, expire_time })
}

#[tonic::async_trait]
impl AdminService for Admin {
    async fn create_token(
        &self,
        request: Request<pb::CreateTokenRequest>,
    ) -> Result<Response<pb::CreateTokenResponse>, Status> {
        let caller = self.allowed(&request, "CreateToken").await?;
        let t = validate_create(request.into_inner(), self.lifetimes)?;
        // Site rule: an admin mints tokens only for its own sites.
        for site in &t.sites {
            let ok = if site == "*" { caller.require_all_sites().is_ok() } else { caller.can_access_site(site) };
            if !ok {
                return Err(Error::SiteDenied { subject: caller.subject, site: site.clone() }.into());
            }
        }
        let (row, secret) = self
            .auth
            .store()
            .create_token_expiring(&t.display_name, t.role, &t.sites, Some(t.expire_time))
            .await
            .map_err(Error::token_store)?;
        tracing::info!(token = %row.id, role = t.role.as_str(), "token created");
        Ok(Response::new(pb::CreateTokenResponse { token: Some(token_to_pb(&row)), secret }))
    }

    async fn list_tokens(
        &self,
        request: Request<pb::ListTokensRequest>,
    ) -> Result<Response<pb::ListTokensResponse>, Status> {
        let caller = self.allowed(&request, "ListTokens").await?;
        // Site rule: tokens of every site are listed only to an admin of every site.
        caller.require_all_sites()?;
        let req = request.into_inner();
        if req.page_size < 0 {
            return Err(Error::invalid("page_size: must not be negative").into());
        }
        let page = sim_store::PageRequest::new(req.page_size, req.page_token);
        let page = self.auth.store().list_tokens(&page).await.map_err(Error::token_store)?;
        Ok(Response::new(pb::ListTokensResponse {
            tokens: page.items.iter().map(token_to_pb).collect(),
            next_page_token: page.next_page_token,
        }))
    }

    async fn delete_token(
        &self,
        request: Request<pb::DeleteTokenRequest>,
    ) -> Result<Response<pb::DeleteTokenResponse>, Status> {
        let caller = self.allowed(&request, "DeleteToken").await?;
        let name = TokenName::parse("name", &request.into_inner().name).map_err(|e| Error::Invalid(e.into()))?;
        // Site rule: an admin deletes only tokens of its own sites.
        if caller.require_all_sites().is_err() {
            let row = self.auth.store().get_token(name.token()).await.map_err(Error::token_store)?;
            if let Some(site) = row.sites.iter().find(|s| s.as_str() == "*" || !caller.can_access_site(s)) {
                return Err(Error::SiteDenied { subject: caller.subject, site: site.clone() }.into());
            }
        }
        let result = self.auth.store().delete_token(name.token()).await;
        self.auth.invalidate();
        result.map_err(Error::token_store)?;
        Ok(Response::new(pb::DeleteTokenResponse {}))
    }

    async fn who_am_i(&self, request: Request<pb::WhoAmIRequest>) -> Result<Response<pb::WhoAmIResponse>, Status> {
        let p = self.caller(&request).await?;
        Ok(Response::new(pb::WhoAmIResponse { subject: p.subject, role: role_to_pb(p.role) as i32, sites: p.sites }))
    }
}
