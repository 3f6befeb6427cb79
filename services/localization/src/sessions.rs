//! Telling live sessions what localization changed (thesis §4.3, §5.3.1):
//! a panorama placed in the map, or alignments recomputed after a loop
//! closure. The session service reads the named resources back from the map
//! store and moves every affected participant's view.
//!
//! Best effort by design: the change is already stored when this runs, and a
//! session that misses a notification still shows it to anyone who (re)joins;
//! a failure is logged, never a failed localization.

use sim_client::{Secret, sign};
use sim_kit::Principal;
use sim_kit::names::{AlignmentName, InSite, SiteName};
use sim_proto::v1 as pb;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tonic::transport::{Channel, Endpoint};

use crate::update::revision;

/// A lazily connected session service client; `None` = not configured.
#[derive(Debug, Clone)]
pub(crate) struct Sessions {
    client: Option<SessionServiceClient<Channel>>,
    /// Re-signs the caller for the session service, as for the map store.
    secret: Secret,
}

impl Sessions {
    /// A notifier for the session service at `url`; empty = disabled.
    pub fn new(url: &str, secret: Secret) -> Self {
        if url.is_empty() {
            return Self { client: None, secret };
        }
        match Endpoint::from_shared(url.to_string()) {
            Ok(ep) => Self { client: Some(SessionServiceClient::new(ep.connect_lazy())), secret },
            Err(e) => {
                tracing::warn!(url, error = %e, "invalid session service url; live sessions will not be notified");
                Self { client: None, secret }
            }
        }
    }

    /// Publishes the change to the site's live sessions (for `caller`).
    pub async fn notify(
        &self,
        caller: &Principal,
        site: &SiteName,
        panoramas: Vec<String>,
        superseded: Vec<pb::AlignmentSuperseded>,
    ) {
        let Some(mut client) = self.client.clone() else { return };
        if panoramas.is_empty() && superseded.is_empty() {
            return;
        }
        let msg = pb::NotifySiteChangeRequest { site: site.to_string(), panoramas, superseded_alignments: superseded };
        let mut req = tonic::Request::new(msg);
        sign(caller, self.secret.bytes(), req.metadata_mut());
        // NotifySiteChange accepts only calls marked as from a SIM service.
        sim_kit::principal::mark_internal(req.metadata_mut(), self.secret.bytes(), "localization");
        match client.notify_site_change(req).await {
            Ok(r) => {
                tracing::info!(site = %site, sessions = r.into_inner().sessions_notified, "live sessions notified")
            }
            Err(e) => tracing::warn!(site = %site, error = %e, "could not notify live sessions"),
        }
    }
}

/// For each recomputed alignment `{base}-lc{n}`, every earlier revision
/// (`{base}`, `{base}-lc1` .. `{base}-lc{n-1}`) it supersedes: a participant
/// may still be on any of them.
pub(crate) fn superseded_by(recomputed: &[pb::Alignment]) -> Vec<pb::AlignmentSuperseded> {
    let mut out = Vec::new();
    for a in recomputed {
        let Ok(name) = AlignmentName::parse("alignment.name", &a.name) else { continue };
        let (base, rev) = revision(name.alignment());
        for r in 0..rev {
            let old = if r == 0 { base.to_string() } else { format!("{base}-lc{r}") };
            let Ok(old) = name.site_name().alignment(old) else { continue };
            out.push(pb::AlignmentSuperseded { old_alignment: old.to_string(), new_alignment: a.name.clone() });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_earlier_revision_is_superseded() {
        let a = pb::Alignment { name: "sites/s/alignments/dev-lc3".into(), ..Default::default() };
        let olds: Vec<_> = superseded_by(&[a]).into_iter().map(|s| s.old_alignment).collect();
        assert_eq!(olds, ["sites/s/alignments/dev", "sites/s/alignments/dev-lc1", "sites/s/alignments/dev-lc2"]);
    }
}
