//! `sim.v1.AdminService`: token management, served by the gateway itself.

use std::sync::Arc;

use sim_kit::names::{SiteName, TokenName};
use sim_kit::principal::{Principal, Role};
use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_server::AdminService;
use tonic::{Request, Response, Status};

use crate::auth::Authenticator;
use crate::error::Error;

/// The admin service.
#[derive(Debug)]
pub struct Admin {
    auth: Arc<Authenticator>,
}

impl Admin {
    pub fn new(auth: Arc<Authenticator>) -> Self {
        Self { auth }
    }

    async fn caller<T>(&self, req: &Request<T>) -> Result<Principal, Error> {
        let bearer = req.metadata().get("authorization").and_then(|v| v.to_str().ok());
        self.auth.authenticate(bearer).await
    }

    async fn admin<T>(&self, req: &Request<T>) -> Result<Principal, Error> {
        let p = self.caller(req).await?;
        if p.role != Role::Admin {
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
    }
}

/// A validated CreateToken request.
struct NewToken {
    display_name: String,
    role: Role,
    sites: Vec<String>,
}

fn validate_create(req: pb::CreateTokenRequest) -> Result<NewToken, Error> {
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
    Ok(NewToken { display_name: token.display_name, role, sites: token.sites })
}

#[tonic::async_trait]
impl AdminService for Admin {
    async fn create_token(
        &self,
        request: Request<pb::CreateTokenRequest>,
    ) -> Result<Response<pb::CreateTokenResponse>, Status> {
        self.admin(&request).await?;
        let t = validate_create(request.into_inner())?;
        let (row, secret) =
            self.auth.store().create_token(&t.display_name, t.role, &t.sites).await.map_err(Error::token_store)?;
        tracing::info!(token = %row.id, role = t.role.as_str(), "token created");
        Ok(Response::new(pb::CreateTokenResponse { token: Some(token_to_pb(&row)), secret }))
    }

    async fn list_tokens(
        &self,
        request: Request<pb::ListTokensRequest>,
    ) -> Result<Response<pb::ListTokensResponse>, Status> {
        self.admin(&request).await?;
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
        self.admin(&request).await?;
        let name = TokenName::parse("name", &request.into_inner().name).map_err(|e| Error::Invalid(e.into()))?;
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
