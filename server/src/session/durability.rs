//! A durable session's side of its files: every accepted item is appended to the log
//! before it is queued, the manifest follows registrations, and snapshots are clean cuts
//! of the log (ingest held out while every pipeline reaches its place, then let go while
//! the file is written). Recovery, which reads them back, is `recovery.rs`; the files
//! themselves are `storage::SessionFiles`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tokio::sync::{RwLock, RwLockReadGuard, oneshot};

use crate::session::SessionError;
use crate::session::map_handle::MapHandle;
use crate::session::vehicle_table::VehicleTable;
use crate::session::vehicle_worker::VehicleJob;
use crate::storage::{Durable, Manifest, SessionFiles, SessionSnapshot, StoreError, VehicleState};
use seamap_core::formats::snapshot;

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
        tokio::task::block_in_place(|| self.files.log().sync_now()).map_err(|e| unavailable(&e))?;
        let map = map
            .read(|map| {
                let mut bytes = Vec::new();
                snapshot::write(&mut bytes, &map.snapshot()).expect("writing into memory cannot fail");
                bytes
            })
            .await;
        drop(cut);
        let paused_s = started.elapsed().as_secs_f64();
        let logged_bytes = self.logged_bytes.load(Ordering::Relaxed);
        let snapshot = SessionSnapshot {
            log_position,
            map,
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
