//! One durable session's files in the data directory:
//!
//! ```text
//! <data-dir>/sessions/<id>/manifest.pb           spec, vehicles, closed (replaced whole)
//! <data-dir>/sessions/<id>/wal/<position>.seg    write-ahead log of accepted items
//! <data-dir>/sessions/<id>/snapshot-<position>.snap  map + pipelines after <position> records
//! ```
//!
//! The manifest and snapshots are checked files (magic, length, CRC-32C) written
//! atomically; the two newest snapshots are kept, and the log's segments wholly before the
//! older one are deleted, so that a damaged newest snapshot falls back to the one before
//! it with the log still there to replay.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use prost::Message;
use seamap_proto::v1;

use crate::storage::{CutTail, FsyncPolicy, GroupCommit, LogError, SegmentLog, checked_file};

const MANIFEST: &str = "manifest.pb";
const MANIFEST_MAGIC: &[u8; 8] = b"SMMANI01";
const SNAPSHOT_MAGIC: &[u8; 8] = b"SMSNAP01";
const WAL: &str = "wal";
/// Snapshots kept: the newest, and one to fall back to.
const SNAPSHOTS_KEPT: usize = 2;

/// How durable sessions write.
#[derive(Debug, Clone, PartialEq)]
pub struct StorageSettings {
    /// When an appended item counts as durable.
    pub fsync: FsyncPolicy,
    /// How long one `fsync` waits for more items to cover (policy `always`).
    pub commit_window: Duration,
    /// Size a log segment rolls over at, bytes.
    pub segment_bytes: u64,
    /// A snapshot is written when the last one is this old and items came since.
    pub snapshot_interval: Duration,
    /// … or when this many log bytes came since the last one.
    pub snapshot_log_bytes: u64,
}

impl Default for StorageSettings {
    fn default() -> Self {
        Self {
            fsync: FsyncPolicy::Always,
            commit_window: Duration::from_millis(10),
            segment_bytes: 64 << 20,
            snapshot_interval: Duration::from_secs(30),
            snapshot_log_bytes: 256 << 20,
        }
    }
}

/// Why a session's files could not be read or written; names the file.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The log.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A manifest or snapshot.
    #[error(transparent)]
    File(#[from] checked_file::CheckedFileError),
    /// The operating system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What it said.
        source: std::io::Error,
    },
    /// A file's checksum is right but its contents are not what seamap writes.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_owned(),
        source,
    }
}

/// What a session's directory held at start-up.
#[derive(Debug)]
pub(crate) struct StoredSession {
    pub(crate) manifest: v1::SessionManifest,
    /// The newest readable snapshot, if any.
    pub(crate) snapshot: Option<v1::SessionSnapshot>,
    /// The log tail opening cut off.
    pub(crate) cut: Option<CutTail>,
}

/// A durable session's directory, its log open for appending.
#[derive(Debug)]
pub(crate) struct SessionStore {
    dir: PathBuf,
    log: GroupCommit,
    settings: StorageSettings,
}

impl SessionStore {
    /// Creates the directory of a new session, with its manifest written before anything
    /// else can refer to it.
    pub(crate) fn create(
        sessions_dir: &Path,
        manifest: &v1::SessionManifest,
        settings: &StorageSettings,
    ) -> Result<Self, StoreError> {
        let dir = sessions_dir.join(&manifest.session_id);
        if dir.exists() {
            // A creation a crash interrupted before its manifest was written.
            fs::remove_dir_all(&dir).map_err(io_error(&dir))?;
        }
        fs::create_dir_all(&dir).map_err(io_error(&dir))?;
        let (log, _) = SegmentLog::open(&dir.join(WAL), settings.segment_bytes)?;
        let store = Self {
            log: GroupCommit::start(log, settings.fsync, settings.commit_window),
            dir,
            settings: settings.clone(),
        };
        store.write_manifest(manifest)?;
        sync_dir(sessions_dir)?;
        Ok(store)
    }

    /// Opens an existing session's directory: its manifest, its newest readable snapshot,
    /// its log (a torn tail cut). `Ok(None)` for a directory whose creation never
    /// finished (no manifest), which is removed.
    pub(crate) fn open(
        dir: &Path,
        settings: &StorageSettings,
    ) -> Result<Option<(Self, StoredSession)>, StoreError> {
        let manifest_path = dir.join(MANIFEST);
        let Some(bytes) = checked_file::read(&manifest_path, MANIFEST_MAGIC)? else {
            fs::remove_dir_all(dir).map_err(io_error(dir))?;
            return Ok(None);
        };
        let manifest = v1::SessionManifest::decode(bytes.as_slice()).map_err(|e| StoreError::Invalid {
            path: manifest_path.clone(),
            reason: format!("not a session manifest: {e}"),
        })?;
        let (log, cut) = SegmentLog::open(&dir.join(WAL), settings.segment_bytes)?;
        let mut damaged_snapshots = Vec::new();
        let mut snapshot = None;
        for (_, path) in snapshots(dir)?.into_iter().rev() {
            match read_snapshot(&path) {
                Ok(s) => {
                    snapshot = Some(s);
                    break;
                }
                Err(error) => {
                    tracing::warn!(%error, "snapshot unreadable; trying an older one");
                    damaged_snapshots.push(error.to_string());
                }
            }
        }
        let first = crate::storage::segment_log::first_position(&dir.join(WAL))?;
        let from = snapshot.as_ref().map_or(0, |s| s.log_position);
        if first.is_some_and(|first| first > from) {
            return Err(StoreError::Invalid {
                path: dir.join(WAL),
                reason: format!(
                    "the log starts at record {}, but the newest readable snapshot needs it from record {from}{}",
                    first.unwrap_or_default(),
                    damaged_snapshots
                        .first()
                        .map(|e| format!(" (newer snapshots unreadable: {e})"))
                        .unwrap_or_default()
                ),
            });
        }
        if snapshot
            .as_ref()
            .is_some_and(|s| s.log_position > log.next_position())
        {
            return Err(StoreError::Invalid {
                path: dir.join(WAL),
                reason: format!(
                    "the log ends at record {}, before the snapshot's record {from}",
                    log.next_position()
                ),
            });
        }
        let store = Self {
            log: GroupCommit::start(log, settings.fsync, settings.commit_window),
            dir: dir.to_owned(),
            settings: settings.clone(),
        };
        let stored = StoredSession {
            manifest,
            snapshot,
            cut,
        };
        Ok(Some((store, stored)))
    }

    /// How it writes.
    pub(crate) fn settings(&self) -> &StorageSettings {
        &self.settings
    }

    /// The log.
    pub(crate) fn log(&self) -> &GroupCommit {
        &self.log
    }

    /// Every logged item from `position` on, in order, to `each`.
    pub(crate) fn replay_from(
        &self,
        position: u64,
        each: impl FnMut(u64, Vec<u8>),
    ) -> Result<(), StoreError> {
        Ok(crate::storage::segment_log::for_each_from(
            &self.dir.join(WAL),
            position,
            each,
        )?)
    }

    /// Replaces the manifest.
    pub(crate) fn write_manifest(&self, manifest: &v1::SessionManifest) -> Result<(), StoreError> {
        let path = self.dir.join(MANIFEST);
        checked_file::write(&path, MANIFEST_MAGIC, &manifest.encode_to_vec()).map_err(io_error(&path))
    }

    /// Writes a snapshot (its log position must be durable already), keeps the newest
    /// [`SNAPSHOTS_KEPT`], and deletes the log segments none of them needs.
    pub(crate) fn write_snapshot(
        &self,
        snapshot: &v1::SessionSnapshot,
        retain_raw: bool,
    ) -> Result<u64, StoreError> {
        let path = snapshot_path(&self.dir, snapshot.log_position);
        let bytes = snapshot.encode_to_vec();
        checked_file::write(&path, SNAPSHOT_MAGIC, &bytes).map_err(io_error(&path))?;
        let all = snapshots(&self.dir)?;
        let keep_from = all.len().saturating_sub(SNAPSHOTS_KEPT);
        for (_, old) in &all[..keep_from] {
            fs::remove_file(old).map_err(io_error(old))?;
        }
        // With one snapshot the whole log stays: a damaged snapshot then falls back to
        // replaying it from the start. A session that retains its raw data keeps it all.
        if all.len() >= SNAPSHOTS_KEPT && !retain_raw {
            self.log.remove_before(all[keep_from].0)?;
        }
        Ok(bytes.len() as u64)
    }

    /// Removes the session's directory: renamed away first (one atomic step), then deleted.
    pub(crate) fn remove(&self) -> Result<(), StoreError> {
        let dir = &self.dir;
        let parent = dir.parent().unwrap_or(Path::new("."));
        let trash = parent.join(format!(
            ".deleted-{}-{}",
            dir.file_name().unwrap_or_default().to_string_lossy(),
            std::process::id()
        ));
        fs::rename(dir, &trash).map_err(io_error(dir))?;
        sync_dir(parent)?;
        fs::remove_dir_all(&trash).map_err(io_error(&trash))
    }
}

/// The session directories under `sessions_dir`, by id; leftovers of deletions a crash
/// interrupted are removed.
pub(crate) fn session_dirs(sessions_dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
    fs::create_dir_all(sessions_dir).map_err(io_error(sessions_dir))?;
    let mut dirs = Vec::new();
    for entry in fs::read_dir(sessions_dir).map_err(io_error(sessions_dir))? {
        let path = entry.map_err(io_error(sessions_dir))?.path();
        let name = path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        if name.starts_with(".deleted-") {
            fs::remove_dir_all(&path).map_err(io_error(&path))?;
        } else if path.is_dir() {
            dirs.push(path);
        }
    }
    dirs.sort();
    Ok(dirs)
}

fn read_snapshot(path: &Path) -> Result<v1::SessionSnapshot, StoreError> {
    let bytes = checked_file::read(path, SNAPSHOT_MAGIC)?.ok_or_else(|| StoreError::Invalid {
        path: path.to_owned(),
        reason: "vanished while being read".into(),
    })?;
    v1::SessionSnapshot::decode(bytes.as_slice()).map_err(|e| StoreError::Invalid {
        path: path.to_owned(),
        reason: format!("not a session snapshot: {e}"),
    })
}

fn snapshot_path(dir: &Path, position: u64) -> PathBuf {
    dir.join(format!("snapshot-{position:020}.snap"))
}

/// The snapshots in `dir`, oldest first.
fn snapshots(dir: &Path) -> Result<Vec<(u64, PathBuf)>, StoreError> {
    let mut out = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_error(dir))? {
        let path = entry.map_err(io_error(dir))?.path();
        let position = path.file_name().and_then(|n| n.to_str()).and_then(|n| {
            n.strip_prefix("snapshot-")?
                .strip_suffix(".snap")?
                .parse::<u64>()
                .ok()
        });
        if let Some(position) = position {
            out.push((position, path));
        }
    }
    out.sort();
    Ok(out)
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io_error(dir))
}
