//! A durable session's persistence: recovery from its files (the newest readable
//! snapshot, then the log after it replayed through the same pipelines), its manifest,
//! its snapshots (a clean cut of the log: ingest held out while every pipeline reaches its
//! place, then let go while the file is written) and, for a session that retains its raw
//! data, its recording. The files themselves are [`SessionStore`]'s.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant, SystemTime};

use prost::Message;
use tokio::sync::oneshot;

use crate::session::mapping_session::{ServiceContext, in_registration_order, parse_binding};
use crate::session::session_store::{SessionStore, StoredSession};
use crate::session::vehicle_worker::VehicleJob;
use crate::session::{MappingSession, SessionError};
use seamap_core::formats::snapshot;
use seamap_core::fusion::Fuser;
use seamap_core::sensors::VehicleRig;
use seamap_core::session::SessionSpec;
use seamap_proto::convert::{
    held_stamps_to_wire, pipeline_state_to_wire, sensor_data_from_wire, session_spec_to_wire,
    transform_from_wire, transform_to_wire,
};
use seamap_proto::recording::RecordingWriter;
use seamap_proto::v1;

/// When the last snapshot was written, and what it covered.
#[derive(Debug)]
pub(super) struct SnapshotMark {
    pub(super) at: Instant,
    pub(super) log_position: u64,
    pub(super) logged_bytes: u64,
}

/// What recovering a session found and did.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovery {
    /// Log records replayed after the snapshot.
    pub replayed: u64,
    /// Where the snapshot left off (0: none was used).
    pub snapshot_position: u64,
    /// A torn or damaged log tail that was cut, described.
    pub cut: Option<String>,
}

impl MappingSession {
    /// Rebuilds a durable session from its files: the map and pipelines from the newest
    /// readable snapshot, then the log after it replayed through the same pipelines.
    pub(crate) async fn recover(
        store: SessionStore,
        stored: StoredSession,
        context: Arc<ServiceContext>,
    ) -> Result<(Arc<Self>, Recovery), SessionError> {
        let StoredSession {
            manifest,
            snapshot,
            cut,
        } = stored;
        let spec = seamap_proto::convert::session_spec_from_wire(manifest.spec.as_ref())?;
        let created = SystemTime::UNIX_EPOCH
            + Duration::from_millis(u64::try_from(manifest.created_unix_ms).unwrap_or_default());
        let (map, position, mut vehicle_states) = match snapshot {
            Some(snap) => {
                let map = snapshot::read(&mut snap.map.as_slice())
                    .map_err(|e| SessionError::Unavailable(format!("the snapshot's map: {e}")))?
                    .restore()?;
                let states: BTreeMap<String, v1::VehicleSnapshot> = snap
                    .vehicles
                    .into_iter()
                    .map(|v| (v.vehicle_id.clone(), v))
                    .collect();
                (map, snap.log_position, states)
            }
            None => (spec.new_map()?, 0, BTreeMap::new()),
        };
        let id = manifest.session_id.clone();
        let session = Self::start_with(id, spec, created, map, context, Some(store))?;
        for registration in &manifest.vehicles {
            let rig = VehicleRig::parse_toml(&registration.rig_toml, "rig_toml").map_err(|e| {
                SessionError::Unavailable(format!(
                    "the manifest's rig of {:?}: {e}",
                    registration.vehicle_id
                ))
            })?;
            let alignment = transform_from_wire(registration.alignment.as_ref())?;
            let ros2 = parse_binding(&registration.ros2_binding_toml).map_err(|e| {
                SessionError::Unavailable(format!(
                    "the manifest's ROS 2 binding of {:?}: {e}",
                    registration.vehicle_id
                ))
            })?;
            let restored = vehicle_states.remove(&registration.vehicle_id);
            // Accepted before: its camera is not checked against today's limit.
            let fuser = Arc::new(Fuser::new(rig.clone(), session.fusion)?);
            session.add_vehicle(
                &registration.vehicle_id,
                rig,
                &registration.rig_toml,
                alignment,
                ros2,
                fuser,
                restored,
            )?;
        }
        // What the newest snapshot covers, not the log's end: a stop right after recovery
        // must write one covering the replayed tail.
        session.snapshot_mark.lock().await.log_position = position;
        let replayed = session.replay_log(position).await?;
        let all: Vec<Arc<str>> = session.vehicle_ids();
        session.barrier(&all).await;
        if manifest.closed {
            session.closed.store(true, Ordering::Release);
        }
        let recovery = Recovery {
            replayed,
            snapshot_position: position,
            cut: cut.map(|c| format!("{} cut at byte {}: {}", c.path.display(), c.offset, c.damage)),
        };
        Ok((session, recovery))
    }

    /// Feeds the log's records from `position` on into the vehicles' queues.
    async fn replay_log(self: &Arc<Self>, position: u64) -> Result<u64, SessionError> {
        let session = Arc::clone(self);
        let runtime = tokio::runtime::Handle::current();
        tokio::task::spawn_blocking(move || {
            let store = session.store.as_ref().expect("a recovered session is durable");
            let mut replayed = 0;
            let mut failure = None;
            store
                .replay_from(position, |at, bytes| {
                    if failure.is_some() {
                        return;
                    }
                    match session.replay_record(&bytes, &runtime) {
                        Ok(()) => replayed += 1,
                        Err(reason) => failure = Some(format!("log record {at}: {reason}")),
                    }
                })
                .map_err(|e| SessionError::Unavailable(e.to_string()))?;
            match failure {
                Some(reason) => Err(SessionError::Unavailable(reason)),
                None => Ok(replayed),
            }
        })
        .await
        .expect("replay does not panic")
    }

    fn replay_record(&self, bytes: &[u8], runtime: &tokio::runtime::Handle) -> Result<(), String> {
        let item = v1::LoggedItem::decode(bytes).map_err(|e| format!("not a logged item: {e}"))?;
        let message = item.message.ok_or("the logged item has no message")?;
        let vehicle_id = message.vehicle_id.clone();
        let data = sensor_data_from_wire(message).map_err(|e| e.to_string())?;
        let (queue, counters, held) = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            let feed = vehicles
                .get(&vehicle_id)
                .ok_or_else(|| format!("names vehicle {vehicle_id:?}, which the manifest does not list"))?;
            (
                feed.queue.clone(),
                Arc::clone(&feed.counters),
                Arc::clone(&feed.held),
            )
        };
        self.context.metrics.count_received(data.kind());
        counters.received.fetch_add(1, Ordering::Relaxed);
        held.lock()
            .expect("held lock")
            .hold(item.stream_id, item.sequence, &data);
        let job = VehicleJob::Item {
            data,
            received: Instant::now(),
            ticket: None,
        };
        runtime
            .block_on(queue.send(job))
            .map_err(|_| "the vehicle's worker stopped".to_owned())
    }

    /// How far the session's log is durable (a durable session's), to acknowledge items
    /// by their [`ItemOutcome::log_position`](crate::session::ItemOutcome).
    pub fn durability(&self) -> Option<tokio::sync::watch::Receiver<crate::storage::Durable>> {
        self.store.as_ref().map(|s| s.log().durability())
    }

    /// Whether the session is kept in the data directory (its transports then pass each
    /// item's wire message in its [`ItemOrigin`]).
    pub fn is_durable(&self) -> bool {
        self.store.is_some()
    }

    /// The manifest that describes the session now.
    pub(super) fn manifest(&self, closed: bool) -> v1::SessionManifest {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        let feeds = in_registration_order(&vehicles);
        v1::SessionManifest {
            session_id: self.id.clone(),
            spec: Some(session_spec_to_wire(&self.spec)),
            created_unix_ms: self
                .created
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX)),
            closed,
            vehicles: feeds
                .into_iter()
                .map(|f| v1::VehicleRegistration {
                    vehicle_id: f.id.to_string(),
                    rig_toml: f.rig_toml.to_string(),
                    alignment: Some(transform_to_wire(&f.alignment)),
                    ros2_binding_toml: f.ros2_toml.to_string(),
                })
                .collect(),
        }
    }

    /// The manifest of a new session (written before the session exists).
    pub(crate) fn new_manifest(id: &str, spec: &SessionSpec) -> v1::SessionManifest {
        v1::SessionManifest {
            session_id: id.to_owned(),
            spec: Some(session_spec_to_wire(spec)),
            created_unix_ms: SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX)),
            closed: false,
            vehicles: Vec::new(),
        }
    }

    /// Writes a snapshot of the map and every vehicle pipeline (durable sessions only):
    /// ingest waits while the pipelines drain to a clean cut of the log, then goes on
    /// while the file is written. Skipped when nothing was logged since the last one,
    /// unless `force` (the pipelines changed without the log: a close). Logs its log
    /// position, size, time and how long ingest waited.
    pub async fn write_snapshot(&self, force: bool) -> Result<(), SessionError> {
        let Some(store) = &self.store else {
            return Ok(());
        };
        let unavailable = |e: &dyn std::fmt::Display| {
            SessionError::Storage(format!("session {:?}: snapshot: {e}", self.id))
        };
        let mut mark = self.snapshot_mark.lock().await;
        let started = Instant::now();
        let gate = self.ingest_gate.write().await;
        let log_position = store.log().next_position();
        if log_position == mark.log_position && !force {
            return Ok(());
        }
        let feeds: Vec<_> = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            vehicles
                .values()
                .map(|f| {
                    (
                        Arc::clone(&f.id),
                        f.queue.clone(),
                        Arc::clone(&f.counters),
                        Arc::clone(&f.held),
                    )
                })
                .collect()
        };
        let mut vehicles = Vec::with_capacity(feeds.len());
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
            let streams = held
                .sequences
                .into_iter()
                .map(|(stream_id, held_through)| v1::StreamPosition {
                    stream_id,
                    held_through,
                })
                .collect();
            vehicles.push(v1::VehicleSnapshot {
                vehicle_id: id.to_string(),
                pipeline: Some(pipeline_state_to_wire(&captured.pipeline)),
                streams,
                received: counters.received.load(Ordering::Relaxed),
                rejected: counters.rejected.load(Ordering::Relaxed),
                frames_ignored: captured.frames_ignored,
                held: Some(held_stamps_to_wire(&held.stamps)),
            });
        }
        tokio::task::block_in_place(|| store.log().sync_now()).map_err(|e| unavailable(&e))?;
        let map = self
            .read(|map| {
                let mut bytes = Vec::new();
                snapshot::write(&mut bytes, &map.snapshot()).expect("writing into memory cannot fail");
                bytes
            })
            .await;
        drop(gate);
        let paused_s = started.elapsed().as_secs_f64();
        let logged_bytes = self.logged_bytes.load(Ordering::Relaxed);
        let snapshot = v1::SessionSnapshot {
            log_position,
            map,
            vehicles,
        };
        let bytes = tokio::task::block_in_place(|| store.write_snapshot(&snapshot, self.spec.retain_raw))
            .map_err(|e| unavailable(&e))?;
        *mark = SnapshotMark {
            at: Instant::now(),
            log_position,
            logged_bytes,
        };
        let seconds = started.elapsed().as_secs_f64();
        tracing::info!(session = %self.id, log_position, bytes, seconds, paused_s, "snapshot written");
        Ok(())
    }

    /// One vehicle's items as the session took them (its log, in order), as an
    /// `SMREC001` recording; only for a durable session that retains its raw data.
    pub async fn export_recording(&self, vehicle_id: &str) -> Result<Vec<u8>, SessionError> {
        let store = match &self.store {
            Some(store) if self.spec.retain_raw => store,
            _ => {
                return Err(SessionError::Unavailable(format!(
                    "session {:?} does not keep its raw data: create it with retain_raw on a server with a data directory",
                    self.id
                )));
            }
        };
        let rig_toml = self.with_feed(vehicle_id, |feed| feed.rig_toml.to_string())?;
        let header = v1::RecordingHeader {
            source: format!("session {}", self.id),
            seed: 0,
            vehicle_id: vehicle_id.to_owned(),
            rig_toml,
        };
        let storage =
            |e: &dyn std::fmt::Display| SessionError::Storage(format!("session {:?}: {e}", self.id));
        tokio::task::block_in_place(|| {
            let mut writer = RecordingWriter::new(Vec::new(), &header).map_err(|e| storage(&e))?;
            let mut failure = None;
            store
                .replay_from(0, |at, bytes| {
                    let item = match v1::LoggedItem::decode(bytes.as_slice()) {
                        Ok(item) => item,
                        Err(e) => {
                            failure.get_or_insert(format!("log record {at}: {e}"));
                            return;
                        }
                    };
                    if let Some(message) = item.message.filter(|m| m.vehicle_id == vehicle_id)
                        && let Err(e) = writer.write(&message)
                    {
                        failure.get_or_insert(e.to_string());
                    }
                })
                .map_err(|e| storage(&e))?;
            if let Some(failure) = failure {
                return Err(storage(&failure));
            }
            writer.finish().map_err(|e| storage(&e))
        })
    }

    /// Whether a snapshot is due by the configured time or log-size trigger.
    async fn snapshot_due(&self) -> bool {
        let Some(store) = &self.store else {
            return false;
        };
        let mark = self.snapshot_mark.lock().await;
        let settings = store.settings();
        let logged = self.logged_bytes.load(Ordering::Relaxed) - mark.logged_bytes;
        let grown = store.log().next_position() > mark.log_position;
        grown && (logged >= settings.snapshot_log_bytes || mark.at.elapsed() >= settings.snapshot_interval)
    }

    /// Deletes the session's files (it is being deleted).
    pub(crate) fn remove_files(&self) -> Result<(), SessionError> {
        match &self.store {
            Some(store) => store
                .remove()
                .map_err(|e| SessionError::Storage(format!("session {:?}: {e}", self.id))),
            None => Ok(()),
        }
    }
}

/// Writes a durable session's snapshots when they are due, until the session is gone.
pub(super) async fn take_snapshots(session: Weak<MappingSession>) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let Some(session) = session.upgrade() else {
            return;
        };
        if session.stopping.load(Ordering::Acquire) || session.is_closed() {
            return;
        }
        if session.snapshot_due().await
            && let Err(error) = session.write_snapshot(false).await
        {
            tracing::error!(%error, "snapshot failed; the log keeps everything meanwhile");
        }
    }
}
