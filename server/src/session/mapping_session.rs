//! One mapping session: a shared map in one map frame, the vehicles that feed it, its map
//! writer and its delta log. Each session owns its map; nothing is locked across sessions.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, RwLock};
use std::time::{Instant, SystemTime};

use tokio::sync::{Semaphore, mpsc, oneshot};

use crate::session::delta_log::{Received, Receiver};
use crate::session::map_writer::{MapJob, SharedMap, run_map_writer};
use crate::session::session_error::check_id;
use crate::session::vehicle_worker::{CameraUse, VehicleCounters, VehicleJob, VehicleWorker};
use crate::session::{DeltaLog, ItemTicket, MapGaugeValues, MapGauges, ServiceMetrics, SessionError};
use seamap_core::fusion::{Fuser, FusionParams};
use seamap_core::geometry::Transform;
use seamap_core::mapping::MapDelta;
use seamap_core::mapping::{OccupancyMap, map_stats};
use seamap_core::sensors::{SensorData, VehicleRig};
use seamap_core::session::{Refusal, RefusalReason, Segmentation, SessionSpec};
use seamap_core::session::{SessionSummary, VehicleSummary};
use seamap_core::vehicle::VehiclePipeline;
use seamap_segmentation::{OnnxSettings, Segmenter};

/// Queue lengths, the fusion pool every session of a service shares, and how ONNX
/// segmentation models are run.
#[derive(Debug, Clone, PartialEq, Eq)]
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
    /// The ONNX Runtime and the segmentation pools of sessions that run a model.
    pub onnx: OnnxSettings,
}

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            vehicle_queue: 64,
            map_queue: 16,
            fusion_workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            max_sessions: 64,
            max_vehicles: 16,
            onnx: OnnxSettings::default(),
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
struct VehicleFeed {
    id: Arc<str>,
    rig: Arc<VehicleRig>,
    alignment: Transform,
    queue: mpsc::Sender<VehicleJob>,
    counters: Arc<VehicleCounters>,
}

/// One mapping session.
#[derive(Debug)]
pub struct MappingSession {
    id: String,
    spec: SessionSpec,
    fusion: FusionParams,
    created: SystemTime,
    map: SharedMap,
    gauges: Arc<MapGauges>,
    deltas: Arc<DeltaLog>,
    vehicles: RwLock<BTreeMap<String, VehicleFeed>>,
    map_jobs: mpsc::Sender<MapJob>,
    closed: AtomicBool,
    context: Arc<ServiceContext>,
    segmenter: Option<Arc<Segmenter>>,
}

impl MappingSession {
    /// Builds the session and starts its map writer (inside a tokio runtime).
    pub(crate) fn start(
        id: String,
        spec: SessionSpec,
        context: Arc<ServiceContext>,
    ) -> Result<Arc<Self>, SessionError> {
        check_id("session", &id)?;
        let fusion = spec.fusion_params()?;
        let map: SharedMap = Arc::new(RwLock::new(spec.new_map()?));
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
        gauges.record(map.read().expect("map lock").as_ref());
        let (map_jobs, jobs) = mpsc::channel(context.settings.map_queue);
        tokio::spawn(run_map_writer(
            Arc::clone(&map),
            Arc::clone(&deltas),
            (Arc::clone(&context.metrics), Arc::clone(&gauges)),
            jobs,
        ));
        Ok(Arc::new(Self {
            id,
            spec,
            fusion,
            created: SystemTime::now(),
            map,
            gauges,
            deltas,
            vehicles: RwLock::default(),
            map_jobs,
            closed: AtomicBool::new(false),
            context,
            segmenter,
        }))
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

    /// Adds a vehicle with its rig and `T_map_odom`, and starts its worker.
    pub fn register_vehicle(
        &self,
        vehicle_id: &str,
        rig: VehicleRig,
        alignment: Transform,
    ) -> Result<VehicleSummary, SessionError> {
        check_id("vehicle", vehicle_id)?;
        if self.is_closed() {
            return Err(SessionError::Closed(self.id.clone()));
        }
        let mut vehicles = self.vehicles.write().expect("vehicle table lock");
        if vehicles.contains_key(vehicle_id) {
            return Err(SessionError::Exists {
                what: "vehicle",
                id: vehicle_id.to_owned(),
            });
        }
        if vehicles.len() >= self.context.settings.max_vehicles {
            return Err(SessionError::Unavailable(format!(
                "session {:?} has {} vehicles, the configured most",
                self.id,
                vehicles.len()
            )));
        }
        let fuser = Arc::new(Fuser::new(rig.clone(), self.fusion)?);
        let id: Arc<str> = vehicle_id.into();
        let counters = Arc::new(VehicleCounters::default());
        let (queue, jobs) = mpsc::channel(self.context.settings.vehicle_queue);
        let camera = match &self.segmenter {
            _ if self.spec.segmentation == Segmentation::None => CameraUse::Ignore,
            Some(segmenter) => CameraUse::Segment(Arc::clone(segmenter), queue.downgrade()),
            None => CameraUse::VehicleMasks,
        };
        let worker = VehicleWorker::new(
            Arc::clone(&id),
            VehiclePipeline::new(fuser),
            alignment,
            camera,
            Arc::clone(&counters),
            Arc::clone(&self.context.metrics),
        );
        tokio::spawn(worker.run(jobs, self.map_jobs.clone(), Arc::clone(&self.context.pool)));
        let feed = VehicleFeed {
            id,
            rig: Arc::new(rig),
            alignment,
            queue,
            counters,
        };
        let summary = feed.summary();
        vehicles.insert(vehicle_id.to_owned(), feed);
        tracing::info!(session = %self.id, vehicle = vehicle_id, "vehicle registered");
        Ok(summary)
    }

    /// Queues one item of a vehicle's; waits while the vehicle's queue is full. Refuses
    /// items for unknown vehicles, for a closed session and camera frames that do not fit
    /// the rig (the ticket then stays silent); refusals later in the pipeline go to the
    /// ticket.
    pub async fn submit(
        &self,
        vehicle_id: &str,
        data: SensorData,
        ticket: Option<ItemTicket>,
    ) -> Result<(), Refusal> {
        let metrics = &self.context.metrics;
        let refuse = |refusal: Refusal, ticket: Option<ItemTicket>| {
            if let Some(ticket) = ticket {
                ticket.dismiss();
            }
            metrics.count_refused(refusal.reason);
            Err(refusal)
        };
        if self.is_closed() {
            return refuse(
                Refusal::new(
                    RefusalReason::SessionClosed,
                    format_args!("session {:?} is closed", self.id),
                ),
                ticket,
            );
        }
        let (queue, counters, rig) = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            let Some(feed) = vehicles.get(vehicle_id) else {
                return refuse(
                    Refusal::new(
                        RefusalReason::UnknownVehicle,
                        format_args!("session {:?} has no vehicle {vehicle_id:?}", self.id),
                    ),
                    ticket,
                );
            };
            (
                feed.queue.clone(),
                Arc::clone(&feed.counters),
                Arc::clone(&feed.rig),
            )
        };
        metrics.count_received(data.kind());
        counters.received.fetch_add(1, Ordering::Relaxed);
        if let Err(refusal) = check_against_rig(&rig, &data) {
            counters.rejected.fetch_add(1, Ordering::Relaxed);
            return refuse(refusal, ticket);
        }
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
        Ok(())
    }

    /// Counts an item of a vehicle's that was refused before it could be submitted (it did
    /// not decode, or was too large), so the vehicle's counters show it.
    pub fn count_refused_at_edge(&self, vehicle_id: &str) {
        if let Some(feed) = self.vehicles.read().expect("vehicle table lock").get(vehicle_id) {
            feed.counters.received.fetch_add(1, Ordering::Relaxed);
            feed.counters.rejected.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Waits until everything queued so far for these vehicles is in the map.
    pub async fn barrier(&self, vehicle_ids: &[Arc<str>]) {
        let waits = self.send_to_vehicles(vehicle_ids, VehicleJob::Barrier).await;
        for wait in waits {
            let _ = wait.await;
        }
    }

    /// Refuses further ingest, fuses what the vehicles still buffer and waits until it is
    /// in the map. Closing twice is harmless.
    pub async fn close(&self) {
        self.closed.store(true, Ordering::Release);
        let all: Vec<Arc<str>> = {
            let vehicles = self.vehicles.read().expect("vehicle table lock");
            vehicles.values().map(|v| Arc::clone(&v.id)).collect()
        };
        for wait in self.send_to_vehicles(&all, VehicleJob::Flush).await {
            let _ = wait.await;
        }
        tracing::info!(session = %self.id, "session closed");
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

    /// Ends the session's watches and refuses ingest (it is being deleted, or the server
    /// is stopping).
    pub(crate) fn shut_down(&self) {
        self.closed.store(true, Ordering::Release);
        self.deltas.close();
    }

    /// Runs `f` on the map at one version, off the async threads.
    pub async fn read<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> R {
        read_map(&self.map, f).await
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
        self.map.read().expect("map lock").version()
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
        }
    }
}

impl VehicleFeed {
    fn queue_depth(&self) -> usize {
        self.queue.max_capacity() - self.queue.capacity()
    }

    fn summary(&self) -> VehicleSummary {
        let c = &self.counters;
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
        }
    }
}

async fn read_map<R: Send + 'static>(
    map: &SharedMap,
    f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
) -> R {
    let map = Arc::clone(map);
    tokio::task::spawn_blocking(move || f(map.read().expect("map lock").as_ref()))
        .await
        .expect("map reads do not panic")
}

/// Camera frames must fit the rig's camera.
fn check_against_rig(rig: &VehicleRig, data: &SensorData) -> Result<(), Refusal> {
    let SensorData::Camera { mask, image, .. } = data else {
        return Ok(());
    };
    let Some(camera) = &rig.camera else {
        return Err(Refusal::new(
            RefusalReason::Malformed,
            format_args!("rig {:?} has no camera; camera frames are refused", rig.name),
        ));
    };
    let expected = (camera.model().width(), camera.model().height());
    let sizes = [
        ("mask", mask.as_ref().map(|m| (m.width(), m.height()))),
        ("image", image.as_ref().map(|i| (i.width(), i.height()))),
    ];
    for (field, size) in sizes {
        if let Some(got) = size.filter(|s| *s != expected) {
            return Err(Refusal::new(
                RefusalReason::Malformed,
                format_args!(
                    "camera frame {field} is {} × {} pixels, the rig's camera is {} × {}",
                    got.0, got.1, expected.0, expected.1
                ),
            ));
        }
    }
    Ok(())
}

/// A session's changes, in version order; a watcher that falls behind is sent a reset.
#[derive(Debug)]
pub struct DeltaWatch {
    map: SharedMap,
    pending: VecDeque<Arc<MapDelta>>,
    receiver: Receiver,
    last: u64,
}

impl DeltaWatch {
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
                Received::Delta(delta) => self.pending.push_back(delta),
                Received::Lagged => {
                    let reset = read_map(&self.map, |map| MapDelta::whole_map(map)).await;
                    self.pending.push_back(Arc::new(reset));
                }
                Received::Closed => return None,
            }
        }
    }
}
