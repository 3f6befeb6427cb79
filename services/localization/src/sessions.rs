//! Telling live sessions what localization changed (thesis §4.3, §5.3.1):
//! a panorama placed in the map, or alignments recomputed after a loop
//! closure. The session service reads the named resources back from the map
//! store and moves every affected participant's view.
//!
//! Best effort by design: the change is already stored when this runs, and a
//! session that misses a notification still shows it to anyone who (re)joins;
//! a failure is logged and reported in the response as `sessions_notified`
//! staying unset, never as a failed localization.

use sim_proto::v1 as pb;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tonic::transport::{Channel, Endpoint};

use crate::store::Auth;
use crate::update::revision;

/// A lazily connected session service client; `None` = not configured.
#[derive(Debug, Clone, Default)]
pub struct Sessions {
    client: Option<SessionServiceClient<Channel>>,
}

impl Sessions {
    /// A notifier for the session service at `url`; empty = disabled.
    pub fn new(url: &str) -> Self {
        if url.is_empty() {
            return Self::default();
        }
        match Endpoint::from_shared(url.to_string()) {
            Ok(ep) => Self { client: Some(SessionServiceClient::new(ep.connect_lazy())) },
            Err(e) => {
                tracing::warn!(url, error = %e, "invalid session service url; live sessions will not be notified");
                Self::default()
            }
        }
    }

    /// Publishes the change to the site's live sessions; returns how many
    /// sessions it reached (`None` if disabled or the call failed).
    pub async fn notify(
        &self,
        auth: &Auth,
        site: &str,
        panoramas: Vec<String>,
        superseded: Vec<pb::AlignmentSuperseded>,
    ) -> Option<i32> {
        let client = self.client.clone()?;
        if panoramas.is_empty() && superseded.is_empty() {
            return Some(0);
        }
        let req =
            pb::NotifySiteChangeRequest { site: format!("sites/{site}"), panoramas, superseded_alignments: superseded };
        let mut client = client;
        match client.notify_site_change(auth.wrap(req)).await {
            Ok(r) => {
                let n = r.into_inner().sessions_notified;
                tracing::info!(site, sessions = n, "live sessions notified");
                Some(n)
            }
            Err(e) => {
                tracing::warn!(site, error = %e, "could not notify live sessions");
                None
            }
        }
    }
}

/// For each recomputed alignment `{base}-lc{n}`, every earlier revision
/// (`{base}`, `{base}-lc1` .. `{base}-lc{n-1}`) it supersedes: a participant
/// may still be on any of them.
pub fn superseded_by(recomputed: &[pb::Alignment]) -> Vec<pb::AlignmentSuperseded> {
    let mut out = Vec::new();
    for a in recomputed {
        let Some((parent, id)) = a.name.rsplit_once('/') else { continue };
        let (base, rev) = revision(id);
        for r in 0..rev {
            let old = if r == 0 { base.to_string() } else { format!("{base}-lc{r}") };
            out.push(pb::AlignmentSuperseded {
                old_alignment: format!("{parent}/{old}"),
                new_alignment: a.name.clone(),
            });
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
