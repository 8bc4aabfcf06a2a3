//! The service's sessions by id.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::Instant;

use std::time::SystemTime;

use tokio::sync::{broadcast, watch};

use crate::session::durability::Durability;
use crate::session::limits::{Limit, LimitReached};
use crate::session::recovery::recover;
use crate::session::service::ServiceContext;
use crate::session::{MappingSession, ServiceMetrics, ServiceSettings, SessionError};
use crate::storage::session_files::session_dirs;
use crate::storage::{DataDir, SessionFiles, StorageSettings, StoreError};
use seamap_core::session_data::SessionSpec;

/// The data directory of a durable registry.
#[derive(Debug)]
struct Storage {
    /// Held (locked) for as long as the registry lives.
    data_dir: DataDir,
    sessions_dir: PathBuf,
    settings: StorageSettings,
}

/// What opening a data directory recovered.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecoveryReport {
    /// Sessions recovered.
    pub sessions: usize,
    /// Log records replayed, over all sessions.
    pub replayed: u64,
    /// Time taken, seconds.
    pub seconds: f64,
    /// Sessions that could not be recovered, with why.
    pub unrecoverable: Vec<(String, String)>,
}

/// Every session of a service. Looking a session up takes a short read lock; each
/// session's own work never holds it.
#[derive(Debug)]
pub struct SessionRegistry {
    sessions: RwLock<BTreeMap<String, Arc<MappingSession>>>,
    context: Arc<ServiceContext>,
    next_id: AtomicU64,
    created: broadcast::Sender<Arc<MappingSession>>,
    storage: Option<Storage>,
    unrecoverable: RwLock<BTreeMap<String, String>>,
    stopping: watch::Sender<bool>,
}

impl SessionRegistry {
    /// An empty registry whose sessions live in memory only (`--ephemeral`).
    pub fn new(settings: ServiceSettings) -> Self {
        Self::with_storage(settings, None)
    }

    fn with_storage(settings: ServiceSettings, storage: Option<Storage>) -> Self {
        Self {
            sessions: RwLock::default(),
            context: Arc::new(ServiceContext::new(settings)),
            next_id: AtomicU64::new(1),
            created: broadcast::channel(64).0,
            storage,
            unrecoverable: RwLock::default(),
            stopping: watch::Sender::new(false),
        }
    }

    /// A registry whose sessions are kept in `data_dir` (inside a tokio runtime): every
    /// session found there is recovered first, from its newest readable snapshot and its
    /// log. A session that cannot be recovered is reported (and left on disk untouched);
    /// the others serve.
    pub async fn open(
        settings: ServiceSettings,
        data_dir: DataDir,
        storage: StorageSettings,
    ) -> Result<(Self, RecoveryReport), StoreError> {
        let started = Instant::now();
        let sessions_dir = data_dir.path().join("sessions");
        let dirs = session_dirs(&sessions_dir)?;
        let registry = Self::with_storage(
            settings,
            Some(Storage {
                data_dir,
                sessions_dir,
                settings: storage.clone(),
            }),
        );
        let mut report = RecoveryReport::default();
        for dir in dirs {
            let name = dir.file_name().unwrap_or_default().to_string_lossy().into_owned();
            match registry.recover_one(&dir, &storage).await {
                Ok(Some(replayed)) => {
                    report.sessions += 1;
                    report.replayed += replayed;
                }
                Ok(None) => {}
                Err(reason) => {
                    tracing::error!(session = %name, %reason, "session not recovered; the other sessions serve");
                    report.unrecoverable.push((name.clone(), reason.clone()));
                    registry
                        .unrecoverable
                        .write()
                        .expect("unrecoverable lock")
                        .insert(name, reason);
                }
            }
        }
        report.seconds = started.elapsed().as_secs_f64();
        Ok((registry, report))
    }

    async fn recover_one(&self, dir: &Path, storage: &StorageSettings) -> Result<Option<u64>, String> {
        let Some((files, stored)) = SessionFiles::open(dir, storage).map_err(|e| e.to_string())? else {
            return Ok(None);
        };
        let started = Instant::now();
        let (session, recovery) = recover(files, stored, Arc::clone(&self.context))
            .await
            .map_err(|e| e.to_string())?;
        if let Some(cut) = &recovery.cut {
            tracing::warn!(session = %session.id(), cut, "torn log tail cut");
        }
        tracing::info!(
            session = %session.id(),
            snapshot_position = recovery.snapshot_position,
            replayed = recovery.replayed,
            seconds = started.elapsed().as_secs_f64(),
            "session recovered"
        );
        self.sessions
            .write()
            .expect("session table lock")
            .insert(session.id().to_owned(), session);
        Ok(Some(recovery.replayed))
    }

    /// The data directory, if sessions are durable.
    pub fn data_dir(&self) -> Option<&Path> {
        self.storage.as_ref().map(|s| s.data_dir.path())
    }

    /// Sessions found in the data directory that could not be recovered, with why.
    pub fn unrecoverable(&self) -> Vec<(String, String)> {
        let map = self.unrecoverable.read().expect("unrecoverable lock");
        map.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
    }

    /// Becomes true when the server starts stopping (transports end their streams).
    pub fn stopping(&self) -> watch::Receiver<bool> {
        self.stopping.subscribe()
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
    /// Everything that can be refused is checked before a file is written: a refused
    /// session leaves nothing in the data directory.
    pub fn create(&self, id: Option<&str>, spec: SessionSpec) -> Result<Arc<MappingSession>, SessionError> {
        let mut sessions = self.sessions.write().expect("session table lock");
        let max = self.context.settings.ingest.max_sessions;
        if sessions.len() >= max {
            self.context.metrics.limits.count(Limit::Sessions, 1);
            return Err(LimitReached::new(
                Limit::Sessions,
                max,
                format_args!("{} sessions exist; delete one first", sessions.len()),
            )
            .into());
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
        let unrecoverable = self
            .unrecoverable
            .read()
            .expect("unrecoverable lock")
            .contains_key(&id);
        if sessions.contains_key(&id) || unrecoverable {
            return Err(SessionError::Exists { what: "session", id });
        }
        let prepared = MappingSession::prepare(id.clone(), spec, SystemTime::now(), None, &self.context)?;
        let durability = match &self.storage {
            Some(storage) => {
                let files =
                    SessionFiles::create(&storage.sessions_dir, &prepared.manifest(), &storage.settings)
                        .map_err(|e| SessionError::Storage(format!("session {id:?} not created: {e}")))?;
                let position = files.log().next_position();
                Some(Durability::new(files, position))
            }
            None => None,
        };
        let session = MappingSession::start(prepared, Arc::clone(&self.context), durability);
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

    /// Ends every session's watches and open ingest streams and refuses further ingest as
    /// unavailable: the server is stopping, and a watch would otherwise hold its
    /// connection (and the shutdown) open for ever. Nothing about the sessions changes on
    /// disk.
    pub fn shut_down(&self) {
        self.stopping.send_replace(true);
        for session in self.list() {
            session.stop();
        }
    }

    /// Writes a snapshot of every durable session (after [`Self::shut_down`]: what the
    /// queues hold is mapped first), so a restart replays nothing.
    pub async fn snapshot_all(&self) {
        for session in self.list() {
            if let Err(error) = session.write_snapshot(false).await {
                tracing::error!(%error, "snapshot at shutdown failed; the log keeps everything");
            }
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
        session.remove_files()?;
        tracing::info!(session = %id, "session deleted");
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::session_data::Segmentation;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    async fn open(path: &Path, max_sessions: usize) -> (SessionRegistry, RecoveryReport) {
        let mut settings = ServiceSettings::default();
        settings.ingest.max_sessions = max_sessions;
        SessionRegistry::open(settings, DataDir::open(path).unwrap(), StorageSettings::default())
            .await
            .unwrap()
    }

    /// Every refusal of a create is made before a file is written: nothing is left in
    /// the data directory, the id stays free, and a restart finds nothing to recover.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_refused_create_leaves_nothing_on_disk() {
        let path = std::env::temp_dir().join(format!("seamap-registry-refused-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        let sessions = path.join("sessions");
        let (registry, _) = open(&path, 2).await;
        let onnx = SessionSpec {
            segmentation: Segmentation::Onnx("/etc/passwd".into()),
            ..SessionSpec::default()
        };
        let no_preset = SessionSpec {
            preset: "nosuch".into(),
            ..SessionSpec::default()
        };
        let refusals = [
            ("bad id!", SessionSpec::default()),
            ("onnx1", onnx),
            ("nopreset", no_preset),
        ];
        for (id, spec) in refusals {
            let error = registry.create(Some(id), spec).expect_err(id);
            assert!(
                entries(&sessions).is_empty(),
                "{id}: {error} left {:?}",
                entries(&sessions)
            );
        }
        registry.create(Some("onnx1"), SessionSpec::default()).unwrap();
        registry.create(Some("second"), SessionSpec::default()).unwrap();
        let full = registry
            .create(Some("third"), SessionSpec::default())
            .unwrap_err();
        assert!(matches!(full, SessionError::LimitReached(_)), "{full}");
        assert_eq!(entries(&sessions), ["onnx1", "second"]);
        registry.shut_down();
        drop(registry);
        let (again, report) = open(&path, 2).await;
        assert_eq!(report.sessions, 2);
        assert!(report.unrecoverable.is_empty(), "{:?}", report.unrecoverable);
        assert!(again.get("onnx1").is_ok());
        drop(again);
        std::fs::remove_dir_all(&path).unwrap();
    }
}
