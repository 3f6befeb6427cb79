//! gRPC surface of the session service.

use std::sync::Arc;

use sim_kit::principal::Verifier;
use sim_proto::v1 as pb;
use sim_proto::v1::session_service_server::SessionService;
use tonic::{Request, Response, Status, Streaming};

use crate::connection::Connection;
use crate::hub::Hub;
use crate::outbox::{Outbox, ResponseStream};

/// The session service.
#[derive(Debug, Clone)]
pub(crate) struct Sessions {
    verifier: Verifier,
    hub: Arc<Hub>,
}

impl Sessions {
    pub(crate) fn new(verifier: Verifier, hub: Arc<Hub>) -> Self {
        Self { verifier, hub }
    }
}

#[tonic::async_trait]
impl SessionService for Sessions {
    type JoinStream = ResponseStream;

    #[tracing::instrument(name = "session.service.join", skip_all)]
    async fn join(&self, req: Request<Streaming<pb::JoinRequest>>) -> Result<Response<Self::JoinStream>, Status> {
        let principal = self.verifier.principal(&req)?;
        let outbox = Outbox::new(self.hub.limits.outbox_events, self.hub.limits.pose_interval, self.hub.stats.clone());
        let conn = Connection::new(self.hub.clone(), principal, outbox.clone());
        tokio::spawn(conn.run(req.into_inner()));
        Ok(Response::new(outbox.stream()))
    }

    #[tracing::instrument(name = "session.service.notify_site_change", skip_all)]
    async fn notify_site_change(
        &self,
        req: Request<pb::NotifySiteChangeRequest>,
    ) -> Result<Response<pb::NotifySiteChangeResponse>, Status> {
        // Only another SIM service (localization) may announce site changes.
        let principal = self.verifier.internal_principal(&req, "NotifySiteChange")?;
        let sessions_notified = crate::notify::site_change(&self.hub, &principal, req.get_ref()).await?;
        Ok(Response::new(pb::NotifySiteChangeResponse { sessions_notified }))
    }
}
