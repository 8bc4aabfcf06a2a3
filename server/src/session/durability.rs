//! A durable session's side of its files: every accepted item is appended to the log
//! before it is queued, a map edit once every item before it is mapped, the manifest
//! follows registrations, and snapshots are clean cuts
//! of the log (ingest held out while every pipeline reaches its place, then let go while
//! the file is written). Recovery, which reads them back, is `recovery.rs`; the files
//! themselves are `storage::SessionFiles`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tokio::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard, oneshot};

use crate::session::SessionError;
use crate::session::map_handle::MapHandle;
use crate::session::vehicle_table::VehicleTable;
use crate::session::vehicle_worker::VehicleJob;
use crate::storage::{Durable, Manifest, SessionFiles, SessionSnapshot, StoreError, VehicleState};

/// When the last snapshot was written, and what it covered.
#[derive(Debug)]
struct SnapshotMark {
    at: Instant,
    log_position: u64,
    logged_bytes: u64,
}

/// A durable session's log, manifest and snapshots.
#[derive(Debug)]
pub(super) struct Durability {
    files: SessionFiles,
    /// Shared by every submission from its log append to its queueing, exclusive for a
    /// snapshot, so that a snapshot's log position is a clean cut.
    cut: RwLock<()>,
    mark: tokio::sync::Mutex<SnapshotMark>,
    logged_bytes: AtomicU64,
}

impl Durability {
    /// The durability of a session whose files these are; the last snapshot is taken to
    /// cover the log's first `snapshot_position` records.
    pub(super) fn new(files: SessionFiles, snapshot_position: u64) -> Self {
        Self {
            files,
            cut: RwLock::new(()),
            mark: tokio::sync::Mutex::new(SnapshotMark {
                at: Instant::now(),
                log_position: snapshot_position,
                logged_bytes: 0,
            }),
            logged_bytes: AtomicU64::new(0),
        }
    }

    /// The session's files.
    pub(super) fn files(&self) -> &SessionFiles {
        &self.files
    }

    /// Held by a submission from its log append to its queueing.
    pub(super) async fn hold_cut(&self) -> RwLockReadGuard<'_, ()> {
        self.cut.read().await
    }

    /// Held by a map edit from draining the pipelines to its log append and its
    /// application: no submission lands between the two.
    pub(super) async fn hold_whole_cut(&self) -> RwLockWriteGuard<'_, ()> {
        self.cut.write().await
    }

    /// Waits until the log is durable past `position` (it was appended); a failing flush
    /// is waited out, as items' acknowledgements are.
    pub(super) async fn durable_past(&self, position: u64) {
        let mut durable = self.durable();
        let _ = durable.wait_for(|d| d.through > position).await;
    }

    /// Appends an item's record (into the page cache, not an fsync: short enough for an
    /// async thread); its log position.
    pub(super) fn append(&self, record: &[u8]) -> Result<u64, StoreError> {
        let position = self.files.log().append(record)?;
        self.logged_bytes
            .fetch_add(record.len() as u64, Ordering::Relaxed);
        Ok(position)
    }

    /// How far the log is durable.
    pub(super) fn durable(&self) -> tokio::sync::watch::Receiver<Durable> {
        self.files.log().durability()
    }

    /// Replaces the manifest.
    pub(super) fn write_manifest(&self, manifest: &Manifest) -> Result<(), SessionError> {
        self.files
            .write_manifest(manifest)
            .map_err(|e| SessionError::Storage(format!("session {:?}: {e}", manifest.session_id)))
    }

    /// Whether a snapshot is due by the configured time or log-size trigger.
    pub(super) async fn snapshot_due(&self) -> bool {
        let mark = self.mark.lock().await;
        let settings = self.files.settings();
        let logged = self.logged_bytes.load(Ordering::Relaxed) - mark.logged_bytes;
        let grown = self.files.log().next_position() > mark.log_position;
        grown && (logged >= settings.snapshot_log_bytes || mark.at.elapsed() >= settings.snapshot_interval)
    }

    /// Writes a snapshot of the map and every vehicle pipeline: ingest waits while the
    /// pipelines drain to a clean cut of the log, then goes on while the file is written.
    /// Skipped when nothing was logged since the last one, unless `force` (the pipelines
    /// changed without the log: a close). Logs its log position, size, time and how long
    /// ingest waited.
    pub(super) async fn write_snapshot(
        &self,
        session_id: &str,
        (vehicles, map): (&VehicleTable, &MapHandle),
        retain_raw: bool,
        force: bool,
    ) -> Result<(), SessionError> {
        let unavailable = |e: &dyn std::fmt::Display| {
            SessionError::Storage(format!("session {session_id:?}: snapshot: {e}"))
        };
        let mut mark = self.mark.lock().await;
        let started = Instant::now();
        let cut = self.cut.write().await;
        let log_position = self.files.log().next_position();
        if log_position == mark.log_position && !force {
            return Ok(());
        }
        let feeds = vehicles.each(|v| {
            (
                Arc::clone(&v.id),
                v.queue.clone(),
                Arc::clone(&v.counters),
                Arc::clone(&v.held),
            )
        });
        let mut states = Vec::with_capacity(feeds.len());
        for (id, queue, counters, held) in feeds {
            let (reply, captured) = oneshot::channel();
            if queue.send(VehicleJob::Capture(reply)).await.is_err() {
                return Err(unavailable(&"a vehicle's worker stopped"));
            }
            let captured = captured
                .await
                .map_err(|_| unavailable(&"a vehicle's worker stopped"))?;
            let _ = captured.mapped.await;
            let held = held.lock().expect("held lock").clone();
            states.push(VehicleState {
                vehicle_id: id.to_string(),
                pipeline: captured.pipeline,
                streams: held.sequences,
                received: counters.received.load(Ordering::Relaxed),
                rejected: counters.rejected.load(Ordering::Relaxed),
                frames_ignored: captured.frames_ignored,
                held: held.stamps,
            });
        }
        // A map edit queued before the cut (its caller gone before the answer) is in the
        // map the snapshot reads, with or without vehicles whose captures wait behind it.
        map.barrier().await;
        tokio::task::block_in_place(|| self.files.log().sync_now()).map_err(|e| unavailable(&e))?;
        let (map, keyframes, map_data_stamp) = map.images().await;
        drop(cut);
        let paused_s = started.elapsed().as_secs_f64();
        let logged_bytes = self.logged_bytes.load(Ordering::Relaxed);
        let snapshot = SessionSnapshot {
            log_position,
            map,
            map_data_stamp,
            keyframes,
            vehicles: states,
        };
        let bytes = tokio::task::block_in_place(|| self.files.write_snapshot(&snapshot, retain_raw))
            .map_err(|e| unavailable(&e))?;
        *mark = SnapshotMark {
            at: Instant::now(),
            log_position,
            logged_bytes,
        };
        let seconds = started.elapsed().as_secs_f64();
        tracing::info!(session = %session_id, log_position, bytes, seconds, paused_s, "snapshot written");
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, SystemTime};

    use super::*;
    use crate::session::ServiceSettings;
    use crate::session::map_writer::StampedMap;
    use crate::session::service::ServiceContext;
    use crate::storage::{FsyncPolicy, StorageSettings};
    use seamap_core::correction::KeyframeStore;
    use seamap_core::mapping::{LogOddsMap, LogOddsParams};
    use seamap_core::session_data::SessionSpec;

    /// A durable session's files in a fresh directory, with snapshots due after
    /// `snapshot_log_bytes` of log (and not by time during the test).
    fn durability(name: &str, snapshot_log_bytes: u64) -> (std::path::PathBuf, Durability) {
        let root = std::env::temp_dir().join(format!("seamap-durability-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let settings = StorageSettings {
            fsync: FsyncPolicy::Never,
            snapshot_interval: Duration::from_secs(3600),
            snapshot_log_bytes,
            ..StorageSettings::default()
        };
        let manifest = Manifest {
            session_id: "harbour".into(),
            spec: SessionSpec::default(),
            created: SystemTime::UNIX_EPOCH,
            closed: false,
            vehicles: Vec::new(),
        };
        let files = SessionFiles::create(&root, &manifest, &settings).unwrap();
        (root, Durability::new(files, 0))
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_snapshot_is_due_once_enough_was_logged_and_covers_every_record_before_it() {
        let (root, durability) = durability("due", 100);
        assert!(!durability.snapshot_due().await, "nothing logged");
        assert_eq!(durability.append(&[7; 60]).unwrap(), 0);
        assert!(!durability.snapshot_due().await, "60 of 100 bytes");
        assert_eq!(durability.append(&[7; 60]).unwrap(), 1);
        assert!(durability.snapshot_due().await, "120 of 100 bytes");

        let context = Arc::new(ServiceContext::new(ServiceSettings::default()));
        let map = StampedMap {
            map: Box::new(LogOddsMap::new(LogOddsParams::default()).unwrap()),
            data_stamp: None,
            keyframes: KeyframeStore::new(usize::MAX),
        };
        let map = MapHandle::start(map, context);
        let vehicles = VehicleTable::new("harbour", 4);
        durability
            .write_snapshot("harbour", (&vehicles, &map), false, false)
            .await
            .unwrap();
        assert!(
            !durability.snapshot_due().await,
            "the snapshot covers what was logged"
        );
        let (_, stored) = SessionFiles::open(&root.join("harbour"), durability.files().settings())
            .unwrap()
            .unwrap();
        assert_eq!(stored.snapshot.unwrap().log_position, 2);

        // Nothing logged since: no new snapshot; one more record, one more snapshot.
        let snapshots = || {
            std::fs::read_dir(root.join("harbour"))
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .starts_with("snapshot-")
                })
                .count()
        };
        assert_eq!(snapshots(), 1);
        durability
            .write_snapshot("harbour", (&vehicles, &map), false, false)
            .await
            .unwrap();
        assert_eq!(snapshots(), 1);
        durability.append(&[1; 10]).unwrap();
        durability
            .write_snapshot("harbour", (&vehicles, &map), false, false)
            .await
            .unwrap();
        assert_eq!(snapshots(), 2);
        std::fs::remove_dir_all(&root).unwrap();
    }
}
