//! `sim.v1.AdminService`: token management, served by the gateway itself.

use std::sync::Arc;

use sim_kit::principal::{Principal, Role};
use sim_proto::v1 as pb;
use sim_proto::v1::admin_service_server::AdminService;
use tonic::{Request, Response, Status};

use crate::auth::Authenticator;

/// The admin service.
#[derive(Debug)]
pub struct Admin {
    auth: Arc<Authenticator>,
}

impl Admin {
    pub fn new(auth: Arc<Authenticator>) -> Self {
        Self { auth }
    }

    async fn caller<T>(&self, req: &Request<T>) -> Result<Principal, Status> {
        let bearer = req.metadata().get("authorization").and_then(|v| v.to_str().ok());
        self.auth.authenticate(bearer).await
    }

    async fn admin<T>(&self, req: &Request<T>) -> Result<Principal, Status> {
        let p = self.caller(req).await?;
        if p.role != Role::Admin {
            return Err(Status::permission_denied(format!("role {} may not manage tokens", p.role.as_str())));
        }
        Ok(p)
    }
}

fn role_from_pb(v: i32) -> Result<Role, Status> {
    match pb::Role::try_from(v) {
        Ok(pb::Role::Inspector) => Ok(Role::Inspector),
        Ok(pb::Role::RemoteExpert) => Ok(Role::RemoteExpert),
        Ok(pb::Role::Robot) => Ok(Role::Robot),
        Ok(pb::Role::AssetManager) => Ok(Role::AssetManager),
        Ok(pb::Role::Admin) => Ok(Role::Admin),
        Ok(pb::Role::Unspecified) => Err(Status::invalid_argument("token.role: required")),
        Err(_) => Err(Status::invalid_argument(format!("token.role: unknown value {v}"))),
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
        name: format!("tokens/{}", t.id),
        display_name: t.display_name.clone(),
        role: role_to_pb(t.role) as i32,
        sites: t.sites.clone(),
        create_time: Some(prost_types::Timestamp {
            seconds: t.create_time.timestamp(),
            nanos: t.create_time.timestamp_subsec_nanos() as i32,
        }),
    }
}

/// The one mapping of token-store errors to status in the gateway.
fn store_status(err: sim_store::Error) -> Status {
    match err {
        sim_store::Error::NotFound { .. } => Status::not_found(err.to_string()),
        sim_store::Error::InvalidArgument(_) => Status::invalid_argument(err.to_string()),
        other => {
            tracing::error!(error = %other, "token store error");
            Status::unavailable(format!("token store: {other}"))
        }
    }
}

#[tonic::async_trait]
impl AdminService for Admin {
    async fn create_token(
        &self,
        request: Request<pb::CreateTokenRequest>,
    ) -> Result<Response<pb::CreateTokenResponse>, Status> {
        self.admin(&request).await?;
        let token = request.into_inner().token.ok_or_else(|| Status::invalid_argument("token: required"))?;
        let role = role_from_pb(token.role)?;
        if token.sites.is_empty() {
            return Err(Status::invalid_argument("token.sites: list at least one site id, or \"*\""));
        }
        for s in &token.sites {
            if s != "*" && !sim_kit::names::valid_id(s) {
                return Err(Status::invalid_argument(format!("token.sites: invalid site id {s:?}")));
            }
        }
        if token.display_name.len() > 256 {
            return Err(Status::invalid_argument("token.display_name: at most 256 characters"));
        }
        let (row, secret) =
            self.auth.store().create_token(&token.display_name, role, &token.sites).await.map_err(store_status)?;
        tracing::info!(token = %row.id, role = role.as_str(), "token created");
        Ok(Response::new(pb::CreateTokenResponse { token: Some(token_to_pb(&row)), secret }))
    }

    async fn list_tokens(
        &self,
        request: Request<pb::ListTokensRequest>,
    ) -> Result<Response<pb::ListTokensResponse>, Status> {
        self.admin(&request).await?;
        let req = request.into_inner();
        if req.page_size < 0 {
            return Err(Status::invalid_argument("page_size: must not be negative"));
        }
        let page = sim_store::PageRequest::new(req.page_size, req.page_token);
        let page = self.auth.store().list_tokens(&page).await.map_err(store_status)?;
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
        let name = request.into_inner().name;
        let id = sim_kit::names::parse("name", &name, &["tokens"], false)
            .map_err(|e| Status::invalid_argument(e.to_string()))?[0]
            .to_string();
        let result = self.auth.store().delete_token(&id).await;
        self.auth.invalidate();
        result.map_err(store_status)?;
        Ok(Response::new(pb::DeleteTokenResponse {}))
    }

    async fn who_am_i(&self, request: Request<pb::WhoAmIRequest>) -> Result<Response<pb::WhoAmIResponse>, Status> {
        let p = self.caller(&request).await?;
        Ok(Response::new(pb::WhoAmIResponse { subject: p.subject, role: role_to_pb(p.role) as i32, sites: p.sites }))
    }
}
