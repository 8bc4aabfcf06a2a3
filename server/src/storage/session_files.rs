//! One durable session's files in the data directory:
//!
//! ```text
//! <data-dir>/sessions/<id>/manifest.pb           spec, vehicles, closed (replaced whole)
//! <data-dir>/sessions/<id>/wal/<position>.seg    write-ahead log of accepted items and map edits
//! <data-dir>/sessions/<id>/snapshot-<position>.snap  map + pipelines after <position> records
//! ```
//!
//! The manifest and snapshots are checked files (magic, length, CRC-32C) written
//! atomically; the two newest snapshots are kept, and the log's segments wholly before the
//! older one are deleted, so that a damaged newest snapshot falls back to the one before
//! it with the log still there to replay.
//!
//! This is the one place a session's files meet their wire format
//! (`proto/seamap/v1/storage.proto`): what goes in and comes out are domain types
//! ([`Manifest`], [`SessionSnapshot`], [`LogRecord`]), so the running session knows no
//! wire type. The files know what a session stores, not how it runs.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use prost::Message;
use seamap_core::correction::NavCorrection;
use seamap_core::error::{FieldError, at_least_one};
use seamap_core::geometry::Transform;
use seamap_core::mapping::MapEdit;
use seamap_core::sensors::SensorData;
use seamap_core::session_data::{HELD_STREAMS, SessionSpec};
use seamap_core::vehicle::PipelineState;
use seamap_proto::convert::{
    held_stamps_from_wire, held_stamps_to_wire, logged_item_bytes, map_edit_from_wire, map_edit_to_wire,
    nav_correction_from_wire, nav_correction_to_wire, pipeline_state_from_wire, pipeline_state_to_wire,
    sensor_data_from_wire, sensor_message, session_spec_from_wire, session_spec_to_wire,
    stream_positions_to_wire, transform_from_wire, transform_to_wire,
};
use seamap_proto::recording::RecordingWriter;
use seamap_proto::v1;
use serde::{Deserialize, Serialize};

use crate::storage::{CutTail, FsyncPolicy, GroupCommit, LogError, SegmentLog, checked_file};

const MANIFEST: &str = "manifest.pb";
const MANIFEST_MAGIC: &[u8; 8] = b"SMMANI01";
const SNAPSHOT_MAGIC: &[u8; 8] = b"SMSNAP01";
const WAL: &str = "wal";
/// Snapshots kept: the newest, and one to fall back to.
const SNAPSHOTS_KEPT: usize = 2;

/// How durable sessions write (the server's `[storage]` settings, less where and
/// whether).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StorageSettings {
    /// When an appended item counts as durable.
    pub fsync: FsyncPolicy,
    /// The flush period of policy `interval`.
    #[serde(rename = "fsync_interval_ms", with = "crate::duration_serde::millis")]
    pub fsync_interval: Duration,
    /// How long one `fsync` waits for more items to cover (policy `always`).
    #[serde(rename = "commit_window_ms", with = "crate::duration_serde::millis")]
    pub commit_window: Duration,
    /// Size a log segment rolls over at, bytes.
    pub segment_bytes: u64,
    /// A snapshot is written when the last one is this old and items came since.
    #[serde(rename = "snapshot_interval_s", with = "crate::duration_serde::seconds")]
    pub snapshot_interval: Duration,
    /// … or when this many log bytes came since the last one.
    pub snapshot_log_bytes: u64,
}

impl Default for StorageSettings {
    fn default() -> Self {
        Self {
            fsync: FsyncPolicy::Always,
            fsync_interval: Duration::from_secs(1),
            commit_window: Duration::from_millis(10),
            segment_bytes: 64 << 20,
            snapshot_interval: Duration::from_secs(30),
            snapshot_log_bytes: 256 << 20,
        }
    }
}

impl StorageSettings {
    /// Refuses settings a log cannot be written with, naming the key.
    pub fn validate(&self) -> Result<(), FieldError> {
        let refuse = |field, reason: String| Err(FieldError::new("setting", field, reason));
        if self.fsync_interval.is_zero() {
            return refuse("fsync_interval_ms", "must be at least 1".into());
        }
        if self.snapshot_interval.is_zero() {
            return refuse("snapshot_interval_s", "must be positive, got 0".into());
        }
        if self.segment_bytes < 4096 {
            return refuse(
                "segment_bytes",
                format!("must be at least 4096, got {}", self.segment_bytes),
            );
        }
        at_least_one("setting", "snapshot_log_bytes", self.snapshot_log_bytes as usize)?;
        Ok(())
    }

    /// How long the log's flusher waits: the commit window, or the flush period of policy
    /// `interval`.
    fn flusher_wait(&self) -> Duration {
        match self.fsync {
            FsyncPolicy::Interval => self.fsync_interval,
            FsyncPolicy::Always | FsyncPolicy::Never => self.commit_window,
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

/// What a session's manifest says: how it was created and its vehicles, in registration
/// order.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The session's id (its directory's name).
    pub session_id: String,
    /// How it was created.
    pub spec: SessionSpec,
    /// When (kept to the millisecond).
    pub created: SystemTime,
    /// Whether it was closed.
    pub closed: bool,
    /// Its vehicles, in registration order.
    pub vehicles: Vec<VehicleRegistration>,
}

/// One vehicle as it was registered.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRegistration {
    /// Its id.
    pub vehicle_id: String,
    /// Its rig file's text.
    pub rig_toml: String,
    /// `T_map_odom`.
    pub alignment: Transform,
    /// Its ROS 2 binding's text (empty: none).
    pub ros2_binding_toml: String,
}

/// A snapshot: the map and every vehicle's pipeline after the log's first
/// `log_position` records.
#[derive(Debug, Clone)]
pub struct SessionSnapshot {
    /// Log records it covers.
    pub log_position: u64,
    /// The map, in seamap's snapshot format (`seamap_core::formats::snapshot`).
    pub map: Vec<u8>,
    /// The stamp of the newest keyframe in the map, seconds (`None`: none yet).
    pub map_data_stamp: Option<f64>,
    /// The map's keyframes, in seamap's keyframe-store format
    /// (`seamap_core::formats::keyframe_store`); empty in snapshots from before
    /// corrections.
    pub keyframes: Vec<u8>,
    /// Each vehicle's state.
    pub vehicles: Vec<VehicleState>,
}

/// A vehicle's state in a snapshot.
#[derive(Debug, Clone)]
pub struct VehicleState {
    /// Its id.
    pub vehicle_id: String,
    /// Its pipeline (synchroniser, poses, keyframe gate).
    pub pipeline: PipelineState,
    /// Per sender stream id, the highest sequence held.
    pub streams: BTreeMap<String, u64>,
    /// Items received.
    pub received: u64,
    /// Items refused.
    pub rejected: u64,
    /// Camera frames its mode ignored.
    pub frames_ignored: u64,
    /// The newest stamp of each sensor stream held (`seamap_core::session_data::held_stream`).
    pub held: [Option<f64>; HELD_STREAMS],
}

/// One record of a session's log: an accepted item, or an edit of the map or a
/// navigation correction in its place.
#[derive(Debug, Clone)]
pub enum LogRecord {
    /// An accepted item.
    Item(LoggedItem),
    /// A map edit, applied after every record before it.
    MapEdit(MapEdit),
    /// A vehicle's navigation correction, applied after every record before it.
    Correction {
        /// The vehicle.
        vehicle_id: String,
        /// Its correction.
        correction: NavCorrection,
    },
}

impl LogRecord {
    /// Decodes one log record.
    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let record = v1::LoggedItem::decode(bytes).map_err(|e| format!("not a log record: {e}"))?;
        match record.entry {
            None => Err("the log record has neither an item nor a map edit".into()),
            Some(v1::logged_item::Entry::MapEdit(edit)) => map_edit_from_wire(Some(&edit))
                .map(LogRecord::MapEdit)
                .map_err(|e| e.to_string()),
            Some(v1::logged_item::Entry::Correction(correction)) => {
                nav_correction_from_wire(Some(&correction))
                    .map(|(vehicle_id, correction)| LogRecord::Correction {
                        vehicle_id,
                        correction,
                    })
                    .map_err(|e| e.to_string())
            }
            Some(v1::logged_item::Entry::Message(message)) => {
                let vehicle_id = message.vehicle_id.clone();
                let data = sensor_data_from_wire(message).map_err(|e| e.to_string())?;
                Ok(LogRecord::Item(LoggedItem {
                    stream_id: record.stream_id,
                    sequence: record.sequence,
                    vehicle_id,
                    data,
                }))
            }
        }
    }

    /// The log record of a map edit.
    pub fn map_edit(edit: &MapEdit) -> Vec<u8> {
        v1::LoggedItem {
            entry: Some(v1::logged_item::Entry::MapEdit(map_edit_to_wire(edit))),
            ..Default::default()
        }
        .encode_to_vec()
    }

    /// The log record of a vehicle's navigation correction.
    pub fn correction(vehicle_id: &str, correction: &NavCorrection) -> Vec<u8> {
        v1::LoggedItem {
            entry: Some(v1::logged_item::Entry::Correction(nav_correction_to_wire(
                vehicle_id, correction,
            ))),
            ..Default::default()
        }
        .encode_to_vec()
    }
}

/// An accepted item as the log keeps it, with where it came from.
#[derive(Debug, Clone)]
pub struct LoggedItem {
    /// The sender's stream id (empty: none).
    pub stream_id: String,
    /// Its sequence number in that stream.
    pub sequence: u64,
    /// The vehicle it is for.
    pub vehicle_id: String,
    /// The item.
    pub data: SensorData,
}

impl LoggedItem {
    /// The log record of a domain item (a transport that kept the wire message logs its
    /// own bytes instead, `seamap_proto::convert::logged_item_bytes`).
    pub fn record(stream_id: &str, sequence: u64, vehicle_id: &str, data: &SensorData) -> Vec<u8> {
        logged_item_bytes(stream_id, sequence, &sensor_message(vehicle_id, data))
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_owned(),
        source,
    }
}

/// What a session's directory held at start-up.
#[derive(Debug)]
pub struct StoredSession {
    /// Its manifest.
    pub manifest: Manifest,
    /// The newest readable snapshot, if any.
    pub snapshot: Option<SessionSnapshot>,
    /// The log tail opening cut off.
    pub cut: Option<CutTail>,
}

/// A durable session's directory, its log open for appending.
#[derive(Debug)]
pub struct SessionFiles {
    dir: PathBuf,
    log: GroupCommit,
    settings: StorageSettings,
}

impl SessionFiles {
    /// Creates the directory of a new session, with its manifest written before anything
    /// else can refer to it.
    pub fn create(
        sessions_dir: &Path,
        manifest: &Manifest,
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
            log: GroupCommit::start(log, settings.fsync, settings.flusher_wait()),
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
    pub fn open(dir: &Path, settings: &StorageSettings) -> Result<Option<(Self, StoredSession)>, StoreError> {
        let manifest_path = dir.join(MANIFEST);
        let Some(bytes) = checked_file::read(&manifest_path, MANIFEST_MAGIC)? else {
            fs::remove_dir_all(dir).map_err(io_error(dir))?;
            return Ok(None);
        };
        let invalid = |reason: String| StoreError::Invalid {
            path: manifest_path.clone(),
            reason,
        };
        let wire = v1::SessionManifest::decode(bytes.as_slice())
            .map_err(|e| invalid(format!("not a session manifest: {e}")))?;
        let manifest = manifest_from_wire(wire).map_err(|e| invalid(e.to_string()))?;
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
            log: GroupCommit::start(log, settings.fsync, settings.flusher_wait()),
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
    pub fn settings(&self) -> &StorageSettings {
        &self.settings
    }

    /// The log.
    pub fn log(&self) -> &GroupCommit {
        &self.log
    }

    /// Every logged item from `position` on, in order, to `each`.
    pub fn replay_from(&self, position: u64, each: impl FnMut(u64, Vec<u8>)) -> Result<(), StoreError> {
        Ok(crate::storage::segment_log::for_each_from(
            &self.dir.join(WAL),
            position,
            each,
        )?)
    }

    /// One vehicle's logged items, in log order, as an `SMREC001` recording whose header
    /// names `source` and the vehicle's rig.
    pub fn recording(
        &self,
        vehicle_id: &str,
        source: String,
        rig_toml: String,
    ) -> Result<Vec<u8>, StoreError> {
        let wal = self.dir.join(WAL);
        let invalid = |reason: String| StoreError::Invalid {
            path: wal.clone(),
            reason,
        };
        let header = v1::RecordingHeader {
            source,
            seed: 0,
            vehicle_id: vehicle_id.to_owned(),
            rig_toml,
        };
        let mut writer = RecordingWriter::new(Vec::new(), &header).map_err(|e| invalid(e.to_string()))?;
        let mut failure = None;
        self.replay_from(0, |at, bytes| {
            let item = match v1::LoggedItem::decode(bytes.as_slice()) {
                Ok(item) => item,
                Err(e) => {
                    failure.get_or_insert(format!("log record {at}: {e}"));
                    return;
                }
            };
            if let Some(v1::logged_item::Entry::Message(message)) = item.entry
                && message.vehicle_id == vehicle_id
                && let Err(e) = writer.write(&message)
            {
                failure.get_or_insert(e.to_string());
            }
        })?;
        if let Some(failure) = failure {
            return Err(invalid(failure));
        }
        writer.finish().map_err(|e| invalid(e.to_string()))
    }

    /// Replaces the manifest.
    pub fn write_manifest(&self, manifest: &Manifest) -> Result<(), StoreError> {
        let path = self.dir.join(MANIFEST);
        let bytes = manifest_to_wire(manifest).encode_to_vec();
        checked_file::write(&path, MANIFEST_MAGIC, &bytes).map_err(io_error(&path))
    }

    /// Writes a snapshot (its log position must be durable already), keeps the newest
    /// [`SNAPSHOTS_KEPT`], and deletes the log segments none of them needs.
    pub fn write_snapshot(&self, snapshot: &SessionSnapshot, retain_raw: bool) -> Result<u64, StoreError> {
        let path = snapshot_path(&self.dir, snapshot.log_position);
        let bytes = snapshot_to_wire(snapshot).encode_to_vec();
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
    pub fn remove(&self) -> Result<(), StoreError> {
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
pub fn session_dirs(sessions_dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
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

fn read_snapshot(path: &Path) -> Result<SessionSnapshot, StoreError> {
    let invalid = |reason: String| StoreError::Invalid {
        path: path.to_owned(),
        reason,
    };
    let bytes = checked_file::read(path, SNAPSHOT_MAGIC)?
        .ok_or_else(|| invalid("vanished while being read".into()))?;
    let wire = v1::SessionSnapshot::decode(bytes.as_slice())
        .map_err(|e| invalid(format!("not a session snapshot: {e}")))?;
    snapshot_from_wire(wire).map_err(|e| invalid(e.to_string()))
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

fn unix_ms(time: SystemTime) -> i64 {
    time.duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

fn manifest_to_wire(manifest: &Manifest) -> v1::SessionManifest {
    v1::SessionManifest {
        session_id: manifest.session_id.clone(),
        spec: Some(session_spec_to_wire(&manifest.spec)),
        created_unix_ms: unix_ms(manifest.created),
        closed: manifest.closed,
        vehicles: manifest
            .vehicles
            .iter()
            .map(|v| v1::VehicleRegistration {
                vehicle_id: v.vehicle_id.clone(),
                rig_toml: v.rig_toml.clone(),
                alignment: Some(transform_to_wire(&v.alignment)),
                ros2_binding_toml: v.ros2_binding_toml.clone(),
            })
            .collect(),
    }
}

fn manifest_from_wire(wire: v1::SessionManifest) -> Result<Manifest, FieldError> {
    let vehicles = wire
        .vehicles
        .into_iter()
        .map(|v| {
            let alignment = transform_from_wire(v.alignment.as_ref())
                .map_err(|e| e.within(&format!("vehicles[{:?}].alignment", v.vehicle_id)))?;
            Ok(VehicleRegistration {
                vehicle_id: v.vehicle_id,
                rig_toml: v.rig_toml,
                alignment,
                ros2_binding_toml: v.ros2_binding_toml,
            })
        })
        .collect::<Result<_, FieldError>>()?;
    Ok(Manifest {
        spec: session_spec_from_wire(wire.spec.as_ref())?,
        created: SystemTime::UNIX_EPOCH
            + Duration::from_millis(u64::try_from(wire.created_unix_ms).unwrap_or_default()),
        session_id: wire.session_id,
        closed: wire.closed,
        vehicles,
    })
}

fn snapshot_to_wire(snapshot: &SessionSnapshot) -> v1::SessionSnapshot {
    v1::SessionSnapshot {
        log_position: snapshot.log_position,
        map: snapshot.map.clone(),
        map_data_stamp: snapshot.map_data_stamp,
        keyframes: snapshot.keyframes.clone(),
        vehicles: snapshot
            .vehicles
            .iter()
            .map(|v| v1::VehicleSnapshot {
                vehicle_id: v.vehicle_id.clone(),
                pipeline: Some(pipeline_state_to_wire(&v.pipeline)),
                streams: stream_positions_to_wire(&v.streams),
                received: v.received,
                rejected: v.rejected,
                frames_ignored: v.frames_ignored,
                held: Some(held_stamps_to_wire(&v.held)),
            })
            .collect(),
    }
}

fn snapshot_from_wire(wire: v1::SessionSnapshot) -> Result<SessionSnapshot, FieldError> {
    let vehicles = wire
        .vehicles
        .into_iter()
        .map(|v| {
            let pipeline = pipeline_state_from_wire(v.pipeline.unwrap_or_default())
                .map_err(|e| e.within(&format!("vehicles[{:?}].pipeline", v.vehicle_id)))?;
            Ok(VehicleState {
                pipeline,
                streams: v
                    .streams
                    .into_iter()
                    .map(|p| (p.stream_id, p.held_through))
                    .collect(),
                received: v.received,
                rejected: v.rejected,
                frames_ignored: v.frames_ignored,
                held: held_stamps_from_wire(v.held.as_ref()),
                vehicle_id: v.vehicle_id,
            })
        })
        .collect::<Result<_, FieldError>>()?;
    Ok(SessionSnapshot {
        log_position: wire.log_position,
        map: wire.map,
        map_data_stamp: wire.map_data_stamp.filter(|s| s.is_finite()),
        keyframes: wire.keyframes,
        vehicles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::Point;
    use seamap_core::session_data::SessionSpec;

    /// What a session writes comes back as it was: its manifest, its snapshot's position
    /// and map, its logged items with where they came from.
    /// The settings read back from the keys the server's file uses, and refuse what no
    /// log can be written with by the key's name.
    #[test]
    fn settings_read_from_the_file_keys_and_refuse_by_name() {
        let settings: StorageSettings =
            toml::from_str("fsync = \"interval\"\nfsync_interval_ms = 250\nsnapshot_interval_s = 0.5")
                .unwrap();
        assert_eq!(settings.fsync, FsyncPolicy::Interval);
        assert_eq!(settings.flusher_wait(), Duration::from_millis(250));
        assert_eq!(settings.snapshot_interval, Duration::from_millis(500));
        assert_eq!(settings.commit_window, StorageSettings::default().commit_window);
        let printed = toml::to_string(&StorageSettings::default()).unwrap();
        assert!(printed.contains("fsync = \"always\"\n"), "{printed}");
        assert_eq!(
            toml::from_str::<StorageSettings>(&printed).unwrap(),
            StorageSettings::default()
        );
        assert!(toml::from_str::<StorageSettings>("fsync = \"sometimes\"").is_err());
        assert!(
            toml::from_str::<StorageSettings>("fsync = \"none\"")
                .unwrap()
                .fsync
                == FsyncPolicy::Never
        );
        for (text, field) in [
            ("segment_bytes = 100", "segment_bytes"),
            ("snapshot_interval_s = 0", "snapshot_interval_s"),
            ("fsync_interval_ms = 0", "fsync_interval_ms"),
            ("snapshot_log_bytes = 0", "snapshot_log_bytes"),
        ] {
            let error = toml::from_str::<StorageSettings>(text)
                .unwrap()
                .validate()
                .unwrap_err();
            assert_eq!(error.field, field, "{text}");
        }
    }

    #[test]
    fn a_manifest_a_snapshot_and_the_log_come_back_as_written() {
        let root = std::env::temp_dir().join(format!("seamap-session-files-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        fs::create_dir_all(&root).unwrap();
        let settings = StorageSettings {
            fsync: FsyncPolicy::Never,
            ..StorageSettings::default()
        };
        let manifest = Manifest {
            session_id: "harbour".into(),
            spec: SessionSpec {
                retain_raw: true,
                ..SessionSpec::default()
            },
            created: SystemTime::UNIX_EPOCH + Duration::from_millis(1_700_000_000_123),
            closed: false,
            vehicles: vec![VehicleRegistration {
                vehicle_id: "rov1".into(),
                rig_toml: "name = \"rig\"".into(),
                alignment: Transform::from_parts(
                    nalgebra::Translation3::new(1.0, -2.0, 0.5),
                    // A half turn about z: a quaternion exact in binary, which the
                    // wire's normalisation leaves as it is.
                    nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.0, 0.0, 0.0, 1.0)),
                ),
                ros2_binding_toml: String::new(),
            }],
        };
        let files = SessionFiles::create(&root, &manifest, &settings).unwrap();
        let pose = SensorData::Pose {
            stamp: 12.5,
            pose: Transform::identity(),
        };
        files
            .log()
            .append(&LoggedItem::record("stream-a", 7, "rov1", &pose))
            .unwrap();
        let clear = MapEdit::ClearBox {
            min: Point::new(-1.0, -2.0, -3.0),
            max: Point::new(1.0, 2.0, 3.5),
        };
        files.log().append(&LogRecord::map_edit(&clear)).unwrap();
        let shift = NavCorrection::Alignment {
            from: 3.5,
            t_map_odom: manifest.vehicles[0].alignment,
        };
        files
            .log()
            .append(&LogRecord::correction("rov1", &shift))
            .unwrap();
        files.log().sync_now().unwrap();
        let snapshot = SessionSnapshot {
            log_position: 1,
            map: vec![1, 2, 3],
            map_data_stamp: Some(12.5),
            keyframes: vec![4, 5],
            vehicles: Vec::new(),
        };
        files.write_snapshot(&snapshot, true).unwrap();
        drop(files);

        let (files, stored) = SessionFiles::open(&root.join("harbour"), &settings)
            .unwrap()
            .expect("a manifest was written");
        assert_eq!(stored.manifest, manifest);
        let read = stored.snapshot.expect("a snapshot was written");
        assert_eq!(
            (read.log_position, read.map, read.map_data_stamp, read.keyframes),
            (1, vec![1, 2, 3], Some(12.5), vec![4, 5])
        );
        let mut items = Vec::new();
        files
            .replay_from(0, |_, bytes| items.push(LogRecord::decode(&bytes).unwrap()))
            .unwrap();
        let [
            LogRecord::Item(item),
            LogRecord::MapEdit(edit),
            LogRecord::Correction {
                vehicle_id,
                correction,
            },
        ] = &items[..]
        else {
            panic!("an item, an edit, a correction: {items:?}");
        };
        assert_eq!((*edit, vehicle_id.as_str(), correction), (clear, "rov1", &shift));
        let items = [item];
        assert_eq!((items[0].stream_id.as_str(), items[0].sequence), ("stream-a", 7));
        assert_eq!(items[0].vehicle_id, "rov1");
        assert_eq!(items[0].data.stamp(), 12.5);
        drop(files);
        fs::remove_dir_all(&root).unwrap();
    }

    /// A record that is not a logged item is refused with what is wrong, not taken.
    #[test]
    fn a_damaged_log_record_is_named() {
        let error = LogRecord::decode(&[0xff, 0xff, 0xff]).unwrap_err();
        assert!(error.starts_with("not a log record"), "{error}");
        let empty = v1::LoggedItem::default().encode_to_vec();
        assert_eq!(
            LogRecord::decode(&empty).unwrap_err(),
            "the log record has neither an item nor a map edit"
        );
        let no_box = v1::LoggedItem {
            entry: Some(v1::logged_item::Entry::MapEdit(v1::MapEdit::default())),
            ..Default::default()
        };
        let error = LogRecord::decode(&no_box.encode_to_vec()).unwrap_err();
        assert!(error.contains("edit"), "{error}");
    }
}
