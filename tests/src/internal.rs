//! Calls as another SIM service makes them: straight to a backend, the
//! principal signed with the stack's internal secret and marked internal
//! (`sim_kit::principal::mark_internal`), as localization calls
//! `SessionService.NotifySiteChange`.

use sim_kit::principal::{Principal, Role};
use sim_proto::v1::session_service_client::SessionServiceClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::Sandbox;

/// Signs every call as `principal`, marked as sent by the service `service`.
#[derive(Clone)]
pub struct AsService {
    principal: Principal,
    secret: Vec<u8>,
    service: &'static str,
}

impl tonic::service::Interceptor for AsService {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        sim_client::sign(&self.principal, &self.secret, req.metadata_mut());
        sim_kit::principal::mark_internal(req.metadata_mut(), &self.secret, self.service);
        Ok(req)
    }
}

/// A principal of `role` on `sites`.
pub fn principal(role: Role, sites: &[&str]) -> Principal {
    Principal {
        subject: format!("tokens/test-{}", role.as_str()),
        role,
        sites: sites.iter().map(|s| s.to_string()).collect(),
        issued_at: 0,
    }
}

/// The session backend of `sb`, called as localization would call it.
pub async fn sessions_as_localization(
    sb: &Sandbox,
    principal: Principal,
) -> SessionServiceClient<InterceptedService<Channel, AsService>> {
    let ch = Channel::from_shared(format!("http://{}", sb.stack.session_addr)).unwrap().connect().await.unwrap();
    let secret = sb.stack.internal_secret.clone();
    SessionServiceClient::with_interceptor(ch, AsService { principal, secret, service: "localization" })
}
