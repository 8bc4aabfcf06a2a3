//! The service's sessions by id.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use tokio::sync::{Semaphore, broadcast};

use crate::session::mapping_session::ServiceContext;
use crate::session::{MappingSession, ServiceMetrics, ServiceSettings, SessionError};
use seamap_core::session::SessionSpec;

/// Every session of a service. Looking a session up takes a short read lock; each
/// session's own work never holds it.
#[derive(Debug)]
pub struct SessionRegistry {
    sessions: RwLock<BTreeMap<String, Arc<MappingSession>>>,
    context: Arc<ServiceContext>,
    next_id: AtomicU64,
    created: broadcast::Sender<Arc<MappingSession>>,
}

impl SessionRegistry {
    /// An empty registry.
    pub fn new(settings: ServiceSettings) -> Self {
        Self {
            sessions: RwLock::default(),
            context: Arc::new(ServiceContext {
                pool: Arc::new(Semaphore::new(settings.fusion_workers.max(1))),
                settings,
                metrics: Arc::default(),
            }),
            next_id: AtomicU64::new(1),
            created: broadcast::channel(64).0,
        }
    }

    /// The counters every session adds to.
    pub fn metrics(&self) -> &ServiceMetrics {
        &self.context.metrics
    }

    /// The settings it was made with.
    pub fn settings(&self) -> &ServiceSettings {
        &self.context.settings
    }

    /// Creates a session (inside a tokio runtime); `None` lets the registry choose the id.
    pub fn create(&self, id: Option<&str>, spec: SessionSpec) -> Result<Arc<MappingSession>, SessionError> {
        let mut sessions = self.sessions.write().expect("session table lock");
        if sessions.len() >= self.context.settings.max_sessions {
            return Err(SessionError::Unavailable(format!(
                "{} sessions exist, the configured most; delete one first",
                sessions.len()
            )));
        }
        let id = match id {
            Some(id) => id.to_owned(),
            None => loop {
                let id = format!("s{}", self.next_id.fetch_add(1, Ordering::Relaxed));
                if !sessions.contains_key(&id) {
                    break id;
                }
            },
        };
        if sessions.contains_key(&id) {
            return Err(SessionError::Exists { what: "session", id });
        }
        let session = MappingSession::start(id.clone(), spec, Arc::clone(&self.context))?;
        sessions.insert(id.clone(), Arc::clone(&session));
        let _ = self.created.send(Arc::clone(&session)); // nobody may be listening
        tracing::info!(session = %id, method = session.spec().method.label(), "session created");
        Ok(session)
    }

    /// Sessions as they are created (for transports that serve each one, like Zenoh's
    /// update publishers). A receiver that lags misses some: compare with [`Self::list`].
    pub fn subscribe_created(&self) -> broadcast::Receiver<Arc<MappingSession>> {
        self.created.subscribe()
    }

    /// The session of an id.
    pub fn get(&self, id: &str) -> Result<Arc<MappingSession>, SessionError> {
        self.sessions
            .read()
            .expect("session table lock")
            .get(id)
            .cloned()
            .ok_or_else(|| SessionError::UnknownSession(id.to_owned()))
    }

    /// Every session, by id.
    pub fn list(&self) -> Vec<Arc<MappingSession>> {
        self.sessions
            .read()
            .expect("session table lock")
            .values()
            .cloned()
            .collect()
    }

    /// Ends every session's watches and refuses further ingest: the server is stopping, and
    /// a watch would otherwise hold its connection (and the shutdown) open for ever.
    pub fn shut_down(&self) {
        for session in self.list() {
            session.shut_down();
        }
    }

    /// Removes a session; its streams and watches end.
    pub fn delete(&self, id: &str) -> Result<(), SessionError> {
        let session = self
            .sessions
            .write()
            .expect("session table lock")
            .remove(id)
            .ok_or_else(|| SessionError::UnknownSession(id.to_owned()))?;
        session.shut_down();
        tracing::info!(session = %id, "session deleted");
        Ok(())
    }
}
