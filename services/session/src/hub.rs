//! The sessions of this replica: opened on the first join, subscribed to the
//! bus, dropped after they have had no local member for the idle period.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use sim_kit::names::{InspectionName, MapName};
use sim_kit::principal::Principal;
use tokio::sync::OnceCell;
use tracing::Instrument as _;

use crate::Error;
use crate::bus::{Bus, Sink};
use crate::outbox::Stats;
use crate::session::{Info, Session};
use crate::store::MapStore;

/// Limits of the hub.
#[derive(Debug, Clone)]
pub(crate) struct Limits {
    pub replay_log: usize,
    pub outbox_events: usize,
    /// Minimum time between two pose batches to one participant.
    pub pose_interval: Duration,
    pub idle: Duration,
}

type Cell = Arc<OnceCell<Arc<Session>>>;

/// See the module docs.
#[derive(Debug)]
pub(crate) struct Hub {
    pub store: MapStore,
    pub limits: Limits,
    pub stats: Arc<Stats>,
    bus: Arc<dyn Bus>,
    sessions: Mutex<HashMap<String, Cell>>,
    next_conn: AtomicU64,
}

impl Hub {
    pub(crate) fn new(store: MapStore, bus: Arc<dyn Bus>, limits: Limits) -> Arc<Self> {
        Arc::new(Self {
            store,
            limits,
            stats: Arc::new(Stats::default()),
            bus,
            sessions: Mutex::new(HashMap::new()),
            next_conn: AtomicU64::new(1),
        })
    }

    /// The bus the sessions are on.
    pub(crate) fn bus(&self) -> &Arc<dyn Bus> {
        &self.bus
    }

    /// A new connection id.
    pub(crate) fn conn_id(&self) -> u64 {
        self.next_conn.fetch_add(1, Ordering::Relaxed)
    }

    fn cell(&self, key: &str) -> Cell {
        let mut map = self.sessions.lock().unwrap_or_else(|e| e.into_inner());
        map.entry(key.to_string()).or_default().clone()
    }

    /// The session of `inspection`, opened with `principal`'s rights on first use.
    pub(crate) async fn open(&self, inspection: &InspectionName, principal: &Principal) -> Result<Arc<Session>, Error> {
        let key = Info::key(inspection);
        let cell = self.cell(&key);
        let span = tracing::info_span!("session.hub.open", key = %key);
        let session = cell
            .get_or_try_init(|| async {
                let insp = self.store.get_inspection(principal, inspection).await?;
                let map = if insp.map.is_empty() {
                    None
                } else {
                    let map = MapName::parse("inspection.map", &insp.map).map_err(|e| Error::Unusable {
                        resource: format!("inspection {inspection}"),
                        reason: e.to_string(),
                    })?;
                    Some(map)
                };
                let mut info = Info {
                    key: key.clone(),
                    inspection: inspection.clone(),
                    map,
                    reference_frame: OnceLock::new(),
                    panoramas: Vec::new(),
                };
                if let Some(name) = &info.map {
                    let map = self.store.get_map(principal, name).await?;
                    if !map.frame.is_empty() {
                        let _ = info.reference_frame.set(map.frame);
                    }
                    info.panoramas = self.store.list_panoramas(principal, name).await?;
                }
                let session = Arc::new(Session::new(info, self.limits.replay_log));
                let sink: Arc<dyn Sink> = session.clone();
                let topic = self.bus.open(&key, sink).await?;
                session.set_topic(topic);
                tracing::info!("session opened");
                Ok::<_, Error>(session)
            })
            .instrument(span)
            .await?;
        Ok(session.clone())
    }

    /// Called when a member left: drops the session after the idle period if
    /// nobody joined again meanwhile.
    pub(crate) fn release(self: &Arc<Self>, session: &Arc<Session>) {
        if !session.is_empty() {
            return;
        }
        let hub = Arc::clone(self);
        let session = Arc::clone(session);
        tokio::spawn(async move {
            tokio::time::sleep(hub.limits.idle).await;
            let mut map = hub.sessions.lock().unwrap_or_else(|e| e.into_inner());
            let current = map.get(&session.info.key).and_then(|c| c.get()).is_some_and(|s| Arc::ptr_eq(s, &session));
            if current && session.close_if_empty() {
                map.remove(&session.info.key);
                drop(map);
                if let Ok(topic) = session.topic() {
                    topic.close();
                }
                tracing::info!(key = %session.info.key, "session closed after idle period");
            }
        });
    }
}
