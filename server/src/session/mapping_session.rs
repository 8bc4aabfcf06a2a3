//! One mapping session: a shared map in one map frame, the vehicles that feed it, its map
//! writer and its delta log. Each session owns its map; nothing is locked across sessions.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Instant, SystemTime};

use tokio::sync::{Semaphore, mpsc, oneshot};

use crate::session::delta_log::{ClearanceInterest, Received, Receiver};
use crate::session::limits::{Limit, LimitReached, ResourceLimits, WatcherSlot};
use crate::session::map_writer::{MapJob, MapState, SharedMap, run_map_writer};
use crate::session::persistence::{SnapshotMark, take_snapshots};
use crate::session::session_error::check_id;
use crate::session::session_store::SessionStore;
use crate::session::vehicle_worker::{CameraUse, VehicleCounters, VehicleJob, VehicleWorker};
use crate::session::{
    DeltaLog, ItemTicket, LatestPings, MapGaugeValues, MapGauges, ServiceMetrics, SessionError, VehiclePath,
};
use seamap_core::error::{FieldError, shown};
use seamap_core::fusion::{Fuser, FusionParams};
use seamap_core::geometry::Transform;
use seamap_core::mapping::{Clearance, Obstacles, OccupancyMap, map_stats};
use seamap_core::mapping::{ClearanceDelta, MapDelta};
use seamap_core::sensors::{SensorData, VehicleRig};
use seamap_core::session::{Refusal, RefusalReason, Segmentation, SessionSpec};
use seamap_core::session::{SessionSummary, VehicleSummary, held_stream};
use seamap_core::vehicle::{PipelineState, VehiclePipeline};
use seamap_proto::convert::{
    held_stamps_from_wire, logged_item_bytes, pipeline_state_from_wire, sensor_message,
};
use seamap_proto::v1;
use seamap_ros2::binding::Ros2Binding;
use seamap_segmentation::{OnnxSettings, Segmenter};

/// Queue lengths, the fusion pool every session of a service shares, how ONNX
/// segmentation models are run, and how far clearance is kept.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceSettings {
    /// Items a vehicle's queue holds before its senders wait.
    pub vehicle_queue: usize,
    /// Keyframes a session's map writer holds before the vehicle workers wait.
    pub map_queue: usize,
    /// Frame batches fused at once, across sessions.
    pub fusion_workers: usize,
    /// Sessions at most.
    pub max_sessions: usize,
    /// Vehicles per session at most.
    pub max_vehicles: usize,
    /// What one client can make a session hold.
    pub limits: ResourceLimits,
    /// The ONNX Runtime and the segmentation pools of sessions that run a model.
    pub onnx: OnnxSettings,
    /// How far each session's clearance field holds distances, metres (at most 126
    /// voxels of its map).
    pub clearance_max_distance_m: f64,
}

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            vehicle_queue: 64,
            map_queue: 16,
            fusion_workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            max_sessions: 64,
            max_vehicles: 16,
            limits: ResourceLimits::default(),
            onnx: OnnxSettings::default(),
            clearance_max_distance_m: 2.0,
        }
    }
}

/// What the sessions of a service share.
#[derive(Debug)]
pub(crate) struct ServiceContext {
    pub(crate) settings: ServiceSettings,
    pub(crate) metrics: Arc<ServiceMetrics>,
    pub(crate) pool: Arc<Semaphore>,
}

#[derive(Debug)]
pub(super) struct VehicleFeed {
    pub(super) id: Arc<str>,
    pub(super) rig: Arc<VehicleRig>,
    pub(super) rig_toml: Arc<str>,
    /// The ROS 2 binding, and its text as registered (empty: none).
    pub(super) ros2: Option<Arc<Ros2Binding>>,
    pub(super) ros2_toml: Arc<str>,
    /// Registration order (the manifest lists vehicles in it).
    pub(super) order: usize,
    pub(super) alignment: Transform,
    pub(super) queue: mpsc::Sender<VehicleJob>,
    pub(super) counters: Arc<VehicleCounters>,
    /// Held from an item's log append to its queueing, so the log and the queue see one
    /// vehicle's items in the same order.
    pub(super) sending: Arc<tokio::sync::Mutex<()>>,
    /// What the session holds of the vehicle's streams.
    pub(super) held: Arc<Mutex<Held>>,
    /// Where it has been.
    pub(super) path: Arc<Mutex<VehiclePath>>,
    /// Its newest pings.
    pub(super) pings: Arc<Mutex<LatestPings>>,
}

/// What a session holds of a vehicle's items: per sender stream id the highest sequence,
/// and the newest stamp of each sensor stream ([`held_stream`]). Where a sender resumes.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Held {
    pub(super) sequences: BTreeMap<String, u64>,
    pub(super) stamps: [Option<f64>; 4],
}

impl Held {
    /// Records an item as held (taken live, or replayed from the log).
    pub(super) fn hold(&mut self, stream_id: String, sequence: u64, data: &SensorData) {
        if !stream_id.is_empty() {
            self.sequences.insert(stream_id, sequence);
        }
        let slot = &mut self.stamps[held_stream(data)];
        *slot = Some(slot.map_or(data.stamp(), |s| s.max(data.stamp())));
    }

    /// Whether an item of this stream and sequence is held already.
    fn holds(&self, stream_id: &str, sequence: u64) -> bool {
        !stream_id.is_empty() && self.sequences.get(stream_id).is_some_and(|h| sequence <= *h)
    }
}

/// Where an ingest item came from: its sender's stream and number, and (for a durable
/// session, [`MappingSession::is_durable`]) the log record of the item as it came on the
/// wire (`logged_item_bytes` of the stream id, the sequence and the wire message).
#[derive(Debug, Clone, Default)]
pub struct ItemOrigin {
    /// The sender's stream id (empty: none; nothing is then recognised as a duplicate).
    pub stream_id: String,
    /// Its sequence number in that stream.
    pub sequence: u64,
    /// The item's log record; a durable session encodes one from the item if it is
    /// missing.
    pub record: Option<Vec<u8>>,
}

/// What became of a submitted item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Submitted {
    /// Queued into its vehicle's pipeline (logged first, on a durable session); its
    /// ticket will be answered.
    Queued,
    /// The session holds it already (same vehicle, stream id and a sequence up to the one
    /// held); skipped, and the ticket dropped.
    Duplicate,
}

/// Distinct sender stream ids a vehicle keeps positions of (in memory and in every
/// snapshot) at most.
pub const MAX_STREAMS_PER_VEHICLE: usize = 256;

/// One mapping session.
#[derive(Debug)]
pub struct MappingSession {
    pub(super) id: String,
    pub(super) spec: SessionSpec,
    pub(super) fusion: FusionParams,
    pub(super) created: SystemTime,
    pub(super) map: SharedMap,
    pub(super) gauges: Arc<MapGauges>,
    pub(super) deltas: Arc<DeltaLog>,
    pub(super) vehicles: RwLock<BTreeMap<String, VehicleFeed>>,
    pub(super) map_jobs: mpsc::Sender<MapJob>,
    pub(super) closed: AtomicBool,
    /// The server is stopping: ingest is refused as unavailable, nothing is persisted.
    pub(super) stopping: AtomicBool,
    pub(super) context: Arc<ServiceContext>,
    pub(super) segmenter: Option<Arc<Segmenter>>,
    /// The session's files, on a durable server.
    pub(super) store: Option<SessionStore>,
    /// Shared by every submission from its log append to its queueing, exclusive for a
    /// snapshot, so that a snapshot's log position is a clean cut.
    pub(super) ingest_gate: tokio::sync::RwLock<()>,
    pub(super) snapshot_mark: tokio::sync::Mutex<SnapshotMark>,
    pub(super) logged_bytes: AtomicU64,
    /// Clients' watchers open now.
    pub(super) watchers: Arc<AtomicUsize>,
    /// Set once the session is deleted or the server stops.
    pub(super) ended: tokio::sync::watch::Sender<bool>,
}

impl MappingSession {
    /// Builds the session and starts its map writer (inside a tokio runtime); `store`
    /// makes it durable (its directory holds a manifest already).
    pub(crate) fn start(
        id: String,
        spec: SessionSpec,
        context: Arc<ServiceContext>,
        store: Option<SessionStore>,
    ) -> Result<Arc<Self>, SessionError> {
        let map = spec.new_map()?;
        Self::start_with(id, spec, SystemTime::now(), map, context, store)
    }

    pub(super) fn start_with(
        id: String,
        spec: SessionSpec,
        created: SystemTime,
        map: Box<dyn OccupancyMap>,
        context: Arc<ServiceContext>,
        store: Option<SessionStore>,
    ) -> Result<Arc<Self>, SessionError> {
        check_id("session", &id)?;
        let fusion = spec.fusion_params()?;
        let map: SharedMap = Arc::new(RwLock::new(MapState { map, clearance: None }));
        let segmenter = match &spec.segmentation {
            Segmentation::Onnx(path) => Some(Arc::new(Segmenter::open(
                path,
                &context.settings.onnx,
                &spec.classes,
            )?)),
            Segmentation::VehicleMasks | Segmentation::None => None,
        };
        let deltas = Arc::new(DeltaLog::default());
        let gauges = Arc::new(MapGauges::default());
        gauges.record(map.read().expect("map lock").map.as_ref());
        let (map_jobs, jobs) = mpsc::channel(context.settings.map_queue);
        tokio::spawn(run_map_writer(
            Arc::clone(&map),
            Arc::clone(&deltas),
            (Arc::clone(&context.metrics), Arc::clone(&gauges)),
            context.settings.limits.max_map_bytes,
            jobs,
        ));
        let log_position = store.as_ref().map_or(0, |s| s.log().next_position());
        let session = Arc::new(Self {
            id,
            spec,
            fusion,
            created,
            map,
            gauges,
            deltas,
            vehicles: RwLock::default(),
            map_jobs,
            closed: AtomicBool::new(false),
            stopping: AtomicBool::new(false),
            context,
            segmenter,
            store,
            ingest_gate: tokio::sync::RwLock::new(()),
            snapshot_mark: tokio::sync::Mutex::new(SnapshotMark {
                at: Instant::now(),
                log_position,
                logged_bytes: 0,
            }),
            logged_bytes: AtomicU64::new(0),
            watchers: Arc::default(),
            ended: tokio::sync::watch::channel(false).0,
        });
        if session.store.is_some() {
            tokio::spawn(take_snapshots(Arc::downgrade(&session)));
        }
        Ok(session)
    }

    /// Its id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// How it was created.
    pub fn spec(&self) -> &SessionSpec {
        &self.spec
    }

    /// Whether it still takes ingest.
    pub fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    /// Adds a vehicle with its rig file's text, `T_map_odom` and its ROS 2 binding's text
    /// (empty: none), and starts its worker; on a durable session the manifest lists it
    /// before this returns. The rig's per-pixel tables are built on a blocking thread,
    /// holding no lock, so other vehicles and sessions go on meanwhile.
    pub async fn register_vehicle(
        &self,
        vehicle_id: &str,
        rig_toml: &str,
        alignment: Transform,
        ros2_binding_toml: &str,
    ) -> Result<VehicleSummary, SessionError> {
        check_id("vehicle", vehicle_id)?;
        if self.is_closed() {
            return Err(SessionError::Closed(self.id.clone()));
        }
        let rig =
            VehicleRig::parse_toml(rig_toml, "rig_toml").map_err(|e| SessionError::BadRig(e.to_string()))?;
        let ros2 = parse_binding(ros2_binding_toml).map_err(SessionError::BadBinding)?;
        self.check_room(&self.vehicles.read().expect("vehicle table lock"), vehicle_id)?;
        let limits = &self.context.settings.limits;
        if let Some(camera) = &rig.camera {
            let (w, h) = (camera.model().width(), camera.model().height());
            let pixels = w as usize * h as usize;
            if pixels > limits.max_camera_pixels {
                self.context.metrics.limits.count(Limit::CameraPixels, 1);
                return Err(LimitReached::new(
                    Limit::CameraPixels,
                    limits.max_camera_pixels,
                    format_args!(
                        "rig {:?}'s camera is {w} × {h} = {pixels} pixels (its ray table {} MiB)",
                        shown(&rig.name),
                        (pixels * 8) >> 20
                    ),
                )
                .into());
            }
        }
        let (for_fuser, fusion) = (rig.clone(), self.fusion);
        let fuser = tokio::task::spawn_blocking(move || Fuser::new(for_fuser, fusion))
            .await
            .expect("building a fuser does not panic")?;
        let summary = self.add_vehicle(vehicle_id, rig, rig_toml, alignment, ros2, Arc::new(fuser), None)?;
        if let Some(store) = &self.store
            && let Err(error) = store.write_manifest(&self.manifest(false))
        {
            self.vehicles
                .write()
                .expect("vehicle table lock")
                .remove(vehicle_id);
            return Err(SessionError::Storage(format!(
                "vehicle {vehicle_id:?} not registered: {error}"
            )));
        }
        tracing::info!(session = %self.id, vehicle = vehicle_id, "vehicle registered");
        Ok(summary)
    }

    /// Whether a vehicle of this id may be added to `vehicles`.
    fn check_room(
        &self,
        vehicles: &BTreeMap<String, VehicleFeed>,
        vehicle_id: &str,
    ) -> Result<(), SessionError> {
        if vehicles.contains_key(vehicle_id) {
            return Err(SessionError::Exists {
                what: "vehicle",
                id: vehicle_id.to_owned(),
            });
        }
        let max = self.context.settings.max_vehicles;
        if vehicles.len() >= max {
            self.context.metrics.limits.count(Limit::VehiclesPerSession, 1);
            return Err(LimitReached::new(
                Limit::VehiclesPerSession,
                max,
                format_args!("session {:?} has {} vehicles", self.id, vehicles.len()),
            )
            .into());
        }
        Ok(())
    }

    /// Adds a vehicle fusing with `fuser` (built from `rig`) and starts its worker.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn add_vehicle(
        &self,
        vehicle_id: &str,
        rig: VehicleRig,
        rig_toml: &str,
        alignment: Transform,
        ros2: Option<(Arc<Ros2Binding>, String)>,
        fuser: Arc<Fuser>,
        restored: Option<v1::VehicleSnapshot>,
    ) -> Result<VehicleSummary, SessionError> {
        let mut vehicles = self.vehicles.write().expect("vehicle table lock");
        self.check_room(&vehicles, vehicle_id)?;
        let id: Arc<str> = vehicle_id.into();
        let counters = Arc::new(VehicleCounters::default());
        let sync_limits = self.context.settings.limits.sync();
        let (pipeline, held, frames_ignored) = match restored {
            None => (
                VehiclePipeline::with_limits(fuser, sync_limits),
                Held::default(),
                0,
            ),
            Some(snap) => {
                let state: PipelineState = pipeline_state_from_wire(snap.pipeline.unwrap_or_default())?;
                let pipeline = VehiclePipeline::restore(fuser, sync_limits, state).map_err(|e| {
                    SessionError::Unavailable(format!("vehicle {vehicle_id:?}'s snapshot: {e}"))
                })?;
                counters.received.store(snap.received, Ordering::Relaxed);
                counters.rejected.store(snap.rejected, Ordering::Relaxed);
                let held = Held {
                    sequences: snap
                        .streams
                        .into_iter()
                        .map(|p| (p.stream_id, p.held_through))
                        .collect(),
                    stamps: held_stamps_from_wire(snap.held.as_ref()),
                };
                (pipeline, held, snap.frames_ignored)
            }
        };
        let (queue, jobs) = mpsc::channel(self.context.settings.vehicle_queue);
        let camera = match &self.segmenter {
            _ if self.spec.segmentation == Segmentation::None => CameraUse::Ignore,
            Some(segmenter) => CameraUse::Segment(Arc::clone(segmenter), queue.downgrade()),
            None => CameraUse::VehicleMasks,
        };
        let worker = VehicleWorker::new(
            Arc::clone(&id),
            pipeline,
            alignment,
            camera,
            Arc::clone(&counters),
            Arc::clone(&self.context.metrics),
            frames_ignored,
        );
        let path = Arc::clone(&worker.path);
        let pings = Arc::clone(&worker.pings);
        tokio::spawn(worker.run(jobs, self.map_jobs.clone(), Arc::clone(&self.context.pool)));
        let feed = VehicleFeed {
            id,
            rig: Arc::new(rig),
            rig_toml: rig_toml.into(),
            ros2_toml: ros2.as_ref().map_or("", |(_, text)| text.as_str()).into(),
            ros2: ros2.map(|(binding, _)| binding),
            order: vehicles.len(),
            alignment,
            queue,
            counters,
            sending: Arc::default(),
            held: Arc::new(Mutex::new(held)),
            path,
            pings,
        };
        let summary = feed.summary();
        vehicles.insert(vehicle_id.to_owned(), feed);
        Ok(summary)
    }

    /// Queues one item of a vehicle's; waits while the vehicle's queue is full. On a
    /// durable session the item is appended to the log first (its ticket is answered once
    /// that is durable). Refuses items for unknown vehicles, for a closed session, camera
    /// frames that do not fit the rig and items the log cannot take (the ticket then stays
    /// silent); refusals later in the pipeline go to the ticket. An item the session holds
    /// already (same vehicle and stream id, a sequence not above the one held) is skipped.
    pub async fn submit(
        &self,
        vehicle_id: &str,
        data: SensorData,
        origin: ItemOrigin,
        ticket: Option<ItemTicket>,
    ) -> Result<Submitted, Refusal> {
        let metrics = &self.context.metrics;
        let refuse = |refusal: Refusal, ticket: Option<ItemTicket>| {
            if let Some(ticket) = ticket {
                ticket.dismiss();
            }
            metrics.count_refused(refusal.reason);
            Err(refusal)
        };
        if self.stopping.load(Ordering::Acquire) {
            return refuse(
                Refusal::new(
                    RefusalReason::Unavailable,
                    "the server is stopping; send it again after it restarts",
                ),
                ticket,
            );
        }
        if self.is_closed() {
            return refuse(
                Refusal::new(
                    RefusalReason::SessionClosed,
                    format_args!("session {:?} is closed", self.id),
                ),
                ticket,
            );
        }
        let max_map_bytes = self.context.settings.limits.max_map_bytes;
        let map_bytes = self.gauges.read().memory_bytes;
        if map_bytes >= max_map_bytes as u64 {
            metrics.limits.count(Limit::MapBytes, 1);
            let full = LimitReached::new(
                Limit::MapBytes,
                max_map_bytes,
                format_args!(
                    "session {:?}'s map holds {map_bytes} bytes of voxels and takes no more (queries go on)",
                    self.id
                ),
            );
            return refuse(Refusal::new(RefusalReason::ResourceExhausted, full), ticket);
        }
        let (queue, counters, rig, sending, held) = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            let Some(feed) = vehicles.get(vehicle_id) else {
                return refuse(
                    Refusal::new(
                        RefusalReason::UnknownVehicle,
                        format_args!(
                            "session {:?} has no vehicle {:?}",
                            self.id,
                            seamap_core::error::shown(vehicle_id)
                        ),
                    ),
                    ticket,
                );
            };
            (
                feed.queue.clone(),
                Arc::clone(&feed.counters),
                Arc::clone(&feed.rig),
                Arc::clone(&feed.sending),
                Arc::clone(&feed.held),
            )
        };
        let _gate = self.ingest_gate.read().await;
        let _sending = sending.lock().await;
        {
            let held = held.lock().expect("held lock");
            if held.holds(&origin.stream_id, origin.sequence) {
                drop(held);
                if let Some(ticket) = ticket {
                    ticket.dismiss();
                }
                return Ok(Submitted::Duplicate);
            }
            let new_stream = !origin.stream_id.is_empty() && !held.sequences.contains_key(&origin.stream_id);
            if new_stream && held.sequences.len() >= MAX_STREAMS_PER_VEHICLE {
                drop(held);
                return refuse(
                    Refusal::new(
                        RefusalReason::Malformed,
                        format_args!(
                            "vehicle {vehicle_id:?} holds {MAX_STREAMS_PER_VEHICLE} stream ids, the most; reuse one of them for `stream_id`"
                        ),
                    ),
                    ticket,
                );
            }
        }
        metrics.count_received(data.kind());
        counters.received.fetch_add(1, Ordering::Relaxed);
        if let Err(refusal) = check_against_rig(&rig, &data) {
            counters.rejected.fetch_add(1, Ordering::Relaxed);
            return refuse(refusal, ticket);
        }
        let mut ticket = ticket;
        let ItemOrigin {
            stream_id,
            sequence,
            record,
        } = origin;
        if let Some(store) = &self.store {
            let record = record.unwrap_or_else(|| {
                logged_item_bytes(&stream_id, sequence, &sensor_message(vehicle_id, &data))
            });
            // A write into the page cache, not an fsync: short enough for this thread.
            match store.log().append(&record) {
                Ok(position) => {
                    self.logged_bytes
                        .fetch_add(record.len() as u64, Ordering::Relaxed);
                    if let Some(ticket) = ticket.as_mut() {
                        ticket.logged_at(position);
                    }
                }
                Err(error) => {
                    counters.rejected.fetch_add(1, Ordering::Relaxed);
                    return refuse(
                        Refusal::new(
                            RefusalReason::Unavailable,
                            format_args!("the session's log could not be written: {error}"),
                        ),
                        ticket,
                    );
                }
            }
        }
        held.lock().expect("held lock").hold(stream_id, sequence, &data);
        let job = VehicleJob::Item {
            data,
            received: Instant::now(),
            ticket,
        };
        if let Err(mpsc::error::SendError(job)) = queue.send(job).await {
            let ticket = match job {
                VehicleJob::Item { ticket, .. } => ticket,
                _ => None,
            };
            return refuse(
                Refusal::new(
                    RefusalReason::SessionClosed,
                    format_args!("session {:?} was deleted", self.id),
                ),
                ticket,
            );
        }
        Ok(Submitted::Queued)
    }

    /// The vehicles bound to ROS 2 topics, with their bindings.
    pub fn ros2_vehicles(&self) -> Vec<(Arc<str>, Arc<Ros2Binding>)> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        vehicles
            .values()
            .filter_map(|f| Some((Arc::clone(&f.id), Arc::clone(f.ros2.as_ref()?))))
            .collect()
    }

    /// Counts an item of a vehicle's that was refused before it could be submitted (it did
    /// not decode, or was too large), so the vehicle's counters show it.
    pub fn count_refused_at_edge(&self, vehicle_id: &str) {
        if let Some(feed) = self.vehicles.read().expect("vehicle table lock").get(vehicle_id) {
            feed.counters.received.fetch_add(1, Ordering::Relaxed);
            feed.counters.rejected.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The vehicle's camera's width and height (`None`: no such vehicle, or no camera).
    pub fn camera_size(&self, vehicle_id: &str) -> Option<(u32, u32)> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        let camera = vehicles.get(vehicle_id)?.rig.camera.as_ref()?;
        Some((camera.model().width(), camera.model().height()))
    }

    /// Checks a camera frame's image and mask sizes, as its message states them, against
    /// the vehicle's camera: what a transport asks before it decodes the image, so that
    /// an image cannot cost more than the rig's camera allows.
    pub fn check_stated_frame(&self, vehicle_id: &str, frame: &v1::CameraFrame) -> Result<(), Refusal> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        let Some(feed) = vehicles.get(vehicle_id) else {
            return Err(Refusal::new(
                RefusalReason::UnknownVehicle,
                format_args!("session {:?} has no vehicle {:?}", self.id, shown(vehicle_id)),
            ));
        };
        let sizes = [
            ("image", frame.image.as_ref().map(|i| (i.width, i.height))),
            ("mask", frame.mask.as_ref().map(|m| (m.width, m.height))),
        ];
        check_frame_sizes(&feed.rig, sizes, "; not decoded")
    }

    /// Waits until everything queued so far for these vehicles is in the map.
    pub async fn barrier(&self, vehicle_ids: &[Arc<str>]) {
        let waits = self.send_to_vehicles(vehicle_ids, VehicleJob::Barrier).await;
        for wait in waits {
            let _ = wait.await;
        }
    }

    /// Refuses further ingest, fuses what the vehicles still buffer and waits until it is
    /// in the map; a durable session then writes a snapshot and marks its manifest closed.
    /// Closing twice is harmless.
    pub async fn close(&self) -> Result<(), SessionError> {
        self.closed.store(true, Ordering::Release);
        let all = self.vehicle_ids();
        for wait in self.send_to_vehicles(&all, VehicleJob::Flush).await {
            let _ = wait.await;
        }
        if let Some(store) = &self.store {
            self.write_snapshot(true).await?;
            store
                .write_manifest(&self.manifest(true))
                .map_err(|e| SessionError::Storage(format!("session {:?}: {e}", self.id)))?;
        }
        tracing::info!(session = %self.id, "session closed");
        Ok(())
    }

    async fn send_to_vehicles(
        &self,
        vehicle_ids: &[Arc<str>],
        job: fn(oneshot::Sender<()>) -> VehicleJob,
    ) -> Vec<oneshot::Receiver<()>> {
        let queues: Vec<_> = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            vehicle_ids
                .iter()
                .filter_map(|id| vehicles.get(&**id).map(|v| v.queue.clone()))
                .collect()
        };
        let mut waits = Vec::with_capacity(queues.len());
        for queue in queues {
            let (done, wait) = oneshot::channel();
            if queue.send(job(done)).await.is_ok() {
                waits.push(wait);
            }
        }
        waits
    }

    /// Ends the session's watches and refuses ingest: it is being deleted.
    pub(crate) fn shut_down(&self) {
        self.closed.store(true, Ordering::Release);
        self.deltas.close();
        self.ended.send_replace(true);
    }

    /// Completes once the session is deleted or the server stops: where a transport's
    /// per-session task ends.
    pub async fn ended(&self) {
        let mut ended = self.ended.subscribe();
        let _ = ended.wait_for(|e| *e).await;
    }

    /// Counts a refusal made for this session by a transport.
    pub fn count_refused(&self, reason: RefusalReason) {
        self.context.metrics.count_refused(reason);
    }

    /// Ends the session's watches and refuses ingest as unavailable, persisting nothing:
    /// the server is stopping (a durable session comes back as it was).
    pub(crate) fn stop(&self) {
        self.stopping.store(true, Ordering::Release);
        self.deltas.close();
        self.ended.send_replace(true);
    }

    /// Runs `f` on the map at one version, off the async threads.
    pub async fn read<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> R {
        read_map(&self.map, f).await
    }

    /// Runs `f` on the map and its clearance fields at one version, off the async threads.
    /// The first call builds the fields from the whole map (seconds for a large one);
    /// from then on every insert keeps them.
    pub async fn read_with_clearance<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap, &Clearance) -> R + Send + 'static,
    ) -> Result<R, FieldError> {
        let map = Arc::clone(&self.map);
        let max_distance = self.context.settings.clearance_max_distance_m;
        tokio::task::spawn_blocking(move || {
            if map.read().expect("map lock").clearance.is_none() {
                let mut state = map.write().expect("map lock");
                if state.clearance.is_none() {
                    let built = Clearance::of_map(state.map.as_ref(), max_distance)?;
                    state.clearance = Some(built);
                }
            }
            let state = map.read().expect("map lock");
            let clearance = state.clearance.as_ref().expect("built above, never removed");
            Ok(f(state.map.as_ref(), clearance))
        })
        .await
        .expect("map reads do not panic")
    }

    /// What `f` makes of a vehicle's feed, under the vehicle table's read lock.
    pub(super) fn with_feed<R>(
        &self,
        vehicle_id: &str,
        f: impl FnOnce(&VehicleFeed) -> R,
    ) -> Result<R, SessionError> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        vehicles
            .get(vehicle_id)
            .map(f)
            .ok_or_else(|| SessionError::UnknownVehicle {
                session: self.id.clone(),
                vehicle: vehicle_id.to_owned(),
            })
    }

    /// A vehicle's summary.
    pub fn vehicle(&self, vehicle_id: &str) -> Result<VehicleSummary, SessionError> {
        self.with_feed(vehicle_id, VehicleFeed::summary)
    }

    /// A vehicle's rig and where it has been.
    pub fn vehicle_path(&self, vehicle_id: &str) -> Result<(Arc<VehicleRig>, VehiclePath), SessionError> {
        self.with_feed(vehicle_id, |feed| {
            (
                Arc::clone(&feed.rig),
                feed.path.lock().expect("path lock").clone(),
            )
        })
    }

    /// The vehicles' ids, in registration order.
    pub fn vehicle_ids(&self) -> Vec<Arc<str>> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        in_registration_order(&vehicles)
            .into_iter()
            .map(|f| Arc::clone(&f.id))
            .collect()
    }

    /// A vehicle's newest pose, `(stamp, T_map_vehicle)`, if it reported one.
    pub fn latest_pose(&self, vehicle_id: &str) -> Result<Option<(f64, Transform)>, SessionError> {
        self.with_feed(vehicle_id, |feed| feed.path.lock().expect("path lock").latest)
    }

    /// A vehicle's newest pings; the vehicle keeps them for 5 s after each look (none
    /// before the first).
    pub fn watch_pings(&self, vehicle_id: &str) -> Result<LatestPings, SessionError> {
        self.with_feed(vehicle_id, |feed| {
            let mut pings = feed.pings.lock().expect("pings lock");
            pings.look();
            pings.clone()
        })
    }

    /// Every vehicle's keyframe poses, in registration order.
    pub(super) fn vehicle_paths(&self) -> Vec<(String, Vec<(f64, Transform)>)> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        in_registration_order(&vehicles)
            .into_iter()
            .map(|f| {
                (
                    f.id.to_string(),
                    f.path.lock().expect("path lock").keyframes.clone(),
                )
            })
            .collect()
    }

    /// Keyframes fused so far by these vehicles.
    pub fn keyframes_of(&self, vehicle_ids: &[Arc<str>]) -> u64 {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        vehicle_ids
            .iter()
            .filter_map(|id| vehicles.get(&**id))
            .map(|v| v.counters.keyframes.load(Ordering::Relaxed))
            .sum()
    }

    /// The map's version now.
    pub fn map_version(&self) -> u64 {
        self.map.read().expect("map lock").map.version()
    }

    /// The map's version, voxels by state and memory as of its last insert, read without
    /// touching the map (for `/metrics`).
    pub fn map_gauges(&self) -> MapGaugeValues {
        self.gauges.read()
    }

    /// Each vehicle's id and the items waiting in its queue.
    pub fn queue_depths(&self) -> Vec<(String, usize)> {
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        vehicles
            .values()
            .map(|v| (v.id.to_string(), v.queue_depth()))
            .collect()
    }

    /// The session's state, its vehicles' counters and its map's statistics.
    pub async fn summary(&self) -> SessionSummary {
        let (map, resolution) = self.read(|map| (map_stats(map), map.grid().resolution())).await;
        let vehicles = self.vehicles.read().expect("vehicle table lock");
        SessionSummary {
            id: self.id.clone(),
            spec: self.spec.clone(),
            closed: self.is_closed(),
            created: self.created,
            vehicles: vehicles.values().map(VehicleFeed::summary).collect(),
            map,
            resolution,
        }
    }

    /// [`Self::watch`] for a client, counted against the watcher limits; with `clearance`,
    /// [`Self::watch_with_clearance`].
    pub async fn client_watch(
        &self,
        from_version: u64,
        clearance: Option<Obstacles>,
    ) -> Result<DeltaWatch, SessionError> {
        let metrics = &self.context.metrics;
        let slot = WatcherSlot::take(
            &self.watchers,
            &metrics.watchers,
            &self.context.settings.limits,
            &self.id,
        )
        .inspect_err(|e| metrics.limits.count(e.limit, 1))?;
        let mut watch = match clearance {
            None => self.watch(from_version).await,
            Some(obstacles) => self.watch_with_clearance(obstacles).await?,
        };
        watch.slot = Some(slot);
        Ok(watch)
    }

    /// Follows the map's changes and those of its clearance field to `obstacles`: first
    /// the whole map and field as a reset (building the fields if no planner query has
    /// yet), then each delta with the field's changes at its version.
    pub async fn watch_with_clearance(&self, obstacles: Obstacles) -> Result<DeltaWatch, SessionError> {
        // Wanted before the read below: every insert after it carries the changes.
        let interest = self.deltas.clearance_interest();
        let deltas = Arc::clone(&self.deltas);
        let (reset, receiver) = self
            .read_with_clearance(move |map, clearance| {
                let (_, receiver) = deltas.subscribe(map.version(), map.version());
                (whole(map, Some((obstacles, clearance))), receiver)
            })
            .await?;
        Ok(DeltaWatch {
            map: Arc::clone(&self.map),
            last: reset.version,
            pending: VecDeque::from([Arc::new(reset)]),
            receiver,
            slot: None,
            clearance: Some((obstacles, interest)),
            metrics: Arc::clone(&self.context.metrics),
        })
    }

    /// Follows the map's changes after `from_version` (0: from the whole map).
    pub async fn watch(&self, from_version: u64) -> DeltaWatch {
        let deltas = Arc::clone(&self.deltas);
        let (pending, receiver, last) = self
            .read(move |map| {
                let (replay, receiver) = deltas.subscribe(from_version, map.version());
                let pending = replay.unwrap_or_else(|| vec![Arc::new(MapDelta::whole_map(map))]);
                (pending, receiver, from_version.min(map.version()))
            })
            .await;
        DeltaWatch {
            map: Arc::clone(&self.map),
            pending: pending.into(),
            receiver,
            last,
            slot: None,
            clearance: None,
            metrics: Arc::clone(&self.context.metrics),
        }
    }
}

impl VehicleFeed {
    fn queue_depth(&self) -> usize {
        self.queue.max_capacity() - self.queue.capacity()
    }

    fn summary(&self) -> VehicleSummary {
        let c = &self.counters;
        let held = self.held.lock().expect("held lock").clone();
        VehicleSummary {
            id: self.id.to_string(),
            rig_name: self.rig.name.clone(),
            alignment: self.alignment,
            received: c.received.load(Ordering::Relaxed),
            rejected: c.rejected.load(Ordering::Relaxed),
            frame_sets: c.frame_sets.load(Ordering::Relaxed),
            keyframes: c.keyframes.load(Ordering::Relaxed),
            sonar_only_keyframes: c.sonar_only_keyframes.load(Ordering::Relaxed),
            queue_depth: self.queue_depth(),
            streams: held.sequences.into_iter().collect(),
            held: held.stamps,
            ros2_binding_toml: self.ros2_toml.to_string(),
        }
    }
}

/// The vehicles as they were registered (the manifest's order).
pub(super) fn in_registration_order(vehicles: &BTreeMap<String, VehicleFeed>) -> Vec<&VehicleFeed> {
    let mut feeds: Vec<&VehicleFeed> = vehicles.values().collect();
    feeds.sort_by_key(|f| f.order);
    feeds
}

/// A binding's text parsed (`None` for an empty one).
pub(super) fn parse_binding(text: &str) -> Result<Option<(Arc<Ros2Binding>, String)>, String> {
    if text.trim().is_empty() {
        return Ok(None);
    }
    let binding = Ros2Binding::from_toml(text).map_err(|e| e.to_string())?;
    Ok(Some((Arc::new(binding), text.to_owned())))
}

async fn read_map<R: Send + 'static>(
    map: &SharedMap,
    f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
) -> R {
    let map = Arc::clone(map);
    tokio::task::spawn_blocking(move || f(map.read().expect("map lock").map.as_ref()))
        .await
        .expect("map reads do not panic")
}

/// Camera frames must fit the rig's camera.
fn check_against_rig(rig: &VehicleRig, data: &SensorData) -> Result<(), Refusal> {
    let SensorData::Camera { mask, image, .. } = data else {
        return Ok(());
    };
    let sizes = [
        ("mask", mask.as_ref().map(|m| (m.width(), m.height()))),
        ("image", image.as_ref().map(|i| (i.width(), i.height()))),
    ];
    check_frame_sizes(rig, sizes, "")
}

/// A camera frame's parts (name, width × height) against the rig's camera; `note` ends
/// the refusal's message.
fn check_frame_sizes(
    rig: &VehicleRig,
    sizes: [(&str, Option<(u32, u32)>); 2],
    note: &str,
) -> Result<(), Refusal> {
    let Some(camera) = &rig.camera else {
        return Err(Refusal::new(
            RefusalReason::Malformed,
            format_args!("rig {:?} has no camera; camera frames are refused", rig.name),
        ));
    };
    let expected = (camera.model().width(), camera.model().height());
    for (field, size) in sizes {
        if let Some(got) = size.filter(|s| *s != expected) {
            return Err(Refusal::new(
                RefusalReason::Malformed,
                format_args!(
                    "camera frame {field} is {} × {} pixels, the rig's camera is {} × {}{note}",
                    got.0, got.1, expected.0, expected.1
                ),
            ));
        }
    }
    Ok(())
}

/// The whole map as a reset, and with `clearance` the whole field to its obstacles.
fn whole(map: &dyn OccupancyMap, clearance: Option<(Obstacles, &Clearance)>) -> MapDelta {
    MapDelta {
        clearance: clearance.map(|(obstacles, c)| Arc::new(ClearanceDelta::whole_field(c, obstacles))),
        ..MapDelta::whole_map(map)
    }
}

/// A session's changes, in version order; a watcher that falls behind is sent a reset.
#[derive(Debug)]
pub struct DeltaWatch {
    map: SharedMap,
    pending: VecDeque<Arc<MapDelta>>,
    receiver: Receiver,
    last: u64,
    /// A client's place in the watcher counts.
    slot: Option<WatcherSlot>,
    /// The clearance field followed too, and the wish that keeps its changes coming.
    clearance: Option<(Obstacles, ClearanceInterest)>,
    metrics: Arc<ServiceMetrics>,
}

impl DeltaWatch {
    /// Counts a watch ended because its watcher left more than `limits.watch_backlog_bytes`
    /// unread.
    pub fn count_backlog_overflow(&self) {
        self.metrics.limits.count(Limit::WatchBacklog, 1);
    }

    /// The whole map now (and the field followed), as a reset.
    async fn whole(&self) -> MapDelta {
        let obstacles = self.clearance.as_ref().map(|(o, _)| *o);
        let map = Arc::clone(&self.map);
        tokio::task::spawn_blocking(move || {
            let state = map.read().expect("map lock");
            // A watch that follows a field built it first; fields are never removed.
            let clearance = obstacles.and_then(|o| state.clearance.as_ref().map(|c| (o, c)));
            whole(state.map.as_ref(), clearance)
        })
        .await
        .expect("map reads do not panic")
    }

    /// The field to which obstacles it follows, if any.
    pub fn clearance(&self) -> Option<Obstacles> {
        self.clearance.as_ref().map(|(o, _)| *o)
    }

    /// The version of the last delta handed out.
    pub fn last_version(&self) -> u64 {
        self.last
    }

    /// The whole map now, as a reset, in place of whatever was not handed out yet; the
    /// deltas after it follow.
    pub async fn reset(&mut self) -> Arc<MapDelta> {
        let reset = Arc::new(self.whole().await);
        self.pending.clear();
        self.last = reset.version;
        reset
    }

    /// The next change, or `None` once the session is gone.
    pub async fn next(&mut self) -> Option<Arc<MapDelta>> {
        loop {
            while let Some(delta) = self.pending.pop_front() {
                if delta.reset || delta.version > self.last {
                    self.last = delta.version;
                    return Some(delta);
                }
            }
            match self.receiver.recv().await {
                // A delta without the field's changes the watcher follows (none should
                // come after its start) would leave its copy wrong: a reset instead.
                Received::Delta(delta) if self.clearance.is_none() || delta.clearance.is_some() => {
                    self.pending.push_back(delta)
                }
                Received::Delta(_) | Received::Lagged => {
                    let reset = self.whole().await;
                    self.pending.push_back(Arc::new(reset));
                }
                Received::Closed => return None,
            }
        }
    }
}
