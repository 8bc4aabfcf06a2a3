//! One mapping session, a thin façade over its parts: the vehicles that feed it
//! ([`VehicleTable`]), what an item passes to be accepted ([`Admission`]), its map with
//! its writer, delta log and watchers ([`MapHandle`]) and, on a durable server, its log,
//! manifest and snapshots ([`Durability`]). Each session owns its map; nothing is locked
//! across sessions.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, Weak};
use std::time::{Duration, SystemTime};

use tokio::sync::{RwLockWriteGuard, mpsc};

use crate::session::admission::{Admission, Against, FrameSizes, ItemOrigin, Submitted};
use crate::session::corrections_in_flight::CorrectionsInFlight;
use crate::session::delta_watch::DeltaWatch;
use crate::session::durability::Durability;
use crate::session::limits::{Limit, LimitReached};
use crate::session::map_handle::MapHandle;
use crate::session::map_writer::{CorrectionJob, CorrectionReport, StampedMap};
use crate::session::service::ServiceContext;
use crate::session::session_error::check_id;
use crate::session::vehicle_table::{Held, RegisteredVehicle, VehicleTable};
use crate::session::vehicle_worker::{CameraUse, VehicleCounters, VehicleJob, VehicleWorker};
use crate::session::{ItemTicket, LatestPings, MapGaugeValues, SessionError, VehiclePath};
use crate::storage::{Durable, LogRecord, Manifest, VehicleRegistration, VehicleState};
use seamap_core::correction::{KeyframeStore, NavCorrection};
use seamap_core::error::{FieldError, shown};
use seamap_core::fusion::{Fuser, FusionParams};
use seamap_core::geometry::Transform;
use seamap_core::mapping::{Clearance, InsertReport, MapEdit, Obstacles, OccupancyMap, map_stats};
use seamap_core::sensors::{SensorData, VehicleRig};
use seamap_core::session_data::{Refusal, RefusalReason, Segmentation, SessionSpec};
use seamap_core::session_data::{SessionSummary, VehicleSummary};
use seamap_core::vehicle::{MAX_POSE_DISTANCE, VehiclePipeline};
use seamap_segmentation::Segmenter;

/// What a session is made of before it runs: everything that can be refused (its id, its
/// fusion parameters, its map, its segmentation model), checked before any file is
/// written for it.
#[derive(Debug)]
pub(super) struct PreparedSession {
    id: String,
    spec: SessionSpec,
    fusion: FusionParams,
    created: SystemTime,
    map: StampedMap,
    segmenter: Option<Arc<Segmenter>>,
}

impl PreparedSession {
    /// The manifest of the session as prepared (no vehicles yet).
    pub(super) fn manifest(&self) -> Manifest {
        Manifest {
            session_id: self.id.clone(),
            spec: self.spec.clone(),
            created: self.created,
            closed: false,
            vehicles: Vec::new(),
        }
    }
}

/// A vehicle to add: as registered, with its rig parsed, its fuser built and (recovered
/// from a snapshot) its state.
#[derive(Debug)]
pub(super) struct NewVehicle {
    pub(super) registration: VehicleRegistration,
    pub(super) rig: VehicleRig,
    pub(super) fuser: Arc<Fuser>,
    pub(super) restored: Option<VehicleState>,
}

/// One mapping session.
#[derive(Debug)]
pub struct MappingSession {
    pub(super) id: String,
    pub(super) spec: SessionSpec,
    pub(super) fusion: FusionParams,
    pub(super) created: SystemTime,
    pub(super) context: Arc<ServiceContext>,
    pub(super) segmenter: Option<Arc<Segmenter>>,
    pub(super) vehicles: VehicleTable,
    pub(super) admission: Admission,
    pub(super) map: MapHandle,
    /// Its files, on a durable server.
    pub(super) durability: Option<Durability>,
    /// The navigation corrections being applied.
    pub(super) corrections: CorrectionsInFlight,
    /// Set once the session is deleted or the server stops.
    pub(super) ended: tokio::sync::watch::Sender<bool>,
}

impl MappingSession {
    /// Checks what a session is made of and builds its parts (`map`: a recovered one,
    /// with its newest keyframe's stamp; `None`: a new, empty one); nothing runs and
    /// nothing is written yet.
    pub(super) fn prepare(
        id: String,
        spec: SessionSpec,
        created: SystemTime,
        map: Option<StampedMap>,
        context: &ServiceContext,
    ) -> Result<PreparedSession, SessionError> {
        check_id("session", &id)?;
        let fusion = spec.fusion_params()?;
        let map = match map {
            Some(map) => map,
            None => StampedMap {
                map: spec.new_map()?,
                data_stamp: None,
                keyframes: KeyframeStore::new(context.settings.correction.max_keyframe_bytes),
            },
        };
        let segmenter = match &spec.segmentation {
            Segmentation::Onnx(path) => Some(Arc::new(Segmenter::open(
                path,
                &context.settings.onnx,
                &spec.classes,
            )?)),
            Segmentation::VehicleMasks | Segmentation::None => None,
        };
        Ok(PreparedSession {
            id,
            spec,
            fusion,
            created,
            map,
            segmenter,
        })
    }

    /// Starts a prepared session (inside a tokio runtime): its map writer and, if it is
    /// durable, its snapshot taker.
    pub(super) fn start(
        prepared: PreparedSession,
        context: Arc<ServiceContext>,
        durability: Option<Durability>,
    ) -> Arc<Self> {
        let PreparedSession {
            id,
            spec,
            fusion,
            created,
            map,
            segmenter,
        } = prepared;
        let settings = &context.settings;
        let session = Arc::new(Self {
            vehicles: VehicleTable::new(&id, settings.ingest.max_vehicles),
            admission: Admission::new(&id, Arc::clone(&context.metrics), settings.limits.max_map_bytes),
            map: MapHandle::start(map, Arc::clone(&context)),
            id,
            spec,
            fusion,
            created,
            context,
            segmenter,
            durability,
            corrections: CorrectionsInFlight::default(),
            ended: tokio::sync::watch::channel(false).0,
        });
        if session.durability.is_some() {
            tokio::spawn(take_snapshots(Arc::downgrade(&session)));
        }
        session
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
        self.admission.is_closed()
    }

    /// Adds a vehicle with its rig file's text, `T_map_odom` and its ROS 2 binding's text
    /// (empty: none; the ROS 2 transport checks and reads it), and starts its worker; on a
    /// durable session the manifest lists it before this returns. The rig's per-pixel
    /// tables are built on a blocking thread, holding no lock, so other vehicles and
    /// sessions go on meanwhile.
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
        self.vehicles.check_room(vehicle_id, &self.context.metrics)?;
        self.check_camera(&rig)?;
        let (for_fuser, fusion) = (rig.clone(), self.fusion);
        let fuser = tokio::task::spawn_blocking(move || Fuser::new(for_fuser, fusion))
            .await
            .expect("building a fuser does not panic")?;
        let summary = self.add_vehicle(NewVehicle {
            registration: VehicleRegistration {
                vehicle_id: vehicle_id.to_owned(),
                rig_toml: rig_toml.to_owned(),
                alignment,
                ros2_binding_toml: ros2_binding_toml.to_owned(),
            },
            rig,
            fuser: Arc::new(fuser),
            restored: None,
        })?;
        if let Some(durability) = &self.durability
            && let Err(error) = durability.write_manifest(&self.manifest(false))
        {
            self.vehicles.remove(vehicle_id);
            return Err(SessionError::Storage(format!(
                "vehicle {vehicle_id:?} not registered: {error}"
            )));
        }
        tracing::info!(session = %self.id, vehicle = vehicle_id, "vehicle registered");
        Ok(summary)
    }

    /// A new rig's camera must fit `limits.max_camera_pixels` (its ray table is built
    /// next).
    fn check_camera(&self, rig: &VehicleRig) -> Result<(), SessionError> {
        let Some(camera) = &rig.camera else {
            return Ok(());
        };
        let max = self.context.settings.limits.max_camera_pixels;
        let (w, h) = (camera.model().width(), camera.model().height());
        let pixels = w as usize * h as usize;
        if pixels <= max {
            return Ok(());
        }
        self.context.metrics.limits.count(Limit::CameraPixels, 1);
        Err(LimitReached::new(
            Limit::CameraPixels,
            max,
            format_args!(
                "rig {:?}'s camera is {w} × {h} = {pixels} pixels (its ray table {} MiB)",
                shown(&rig.name),
                (pixels * 8) >> 20
            ),
        )
        .into())
    }

    /// Adds a vehicle and starts its worker.
    pub(super) fn add_vehicle(&self, vehicle: NewVehicle) -> Result<VehicleSummary, SessionError> {
        let NewVehicle {
            registration,
            rig,
            fuser,
            restored,
        } = vehicle;
        let vehicle_id = registration.vehicle_id.clone();
        self.vehicles.insert(&vehicle_id, &self.context.metrics, |order| {
            let id: Arc<str> = vehicle_id.as_str().into();
            let counters = Arc::new(VehicleCounters::default());
            let sync_limits = self.context.settings.limits.sync();
            let (pipeline, held, frames_ignored) = match restored {
                None => (
                    VehiclePipeline::with_limits(fuser, sync_limits),
                    Held::default(),
                    0,
                ),
                Some(state) => {
                    let pipeline =
                        VehiclePipeline::restore(fuser, sync_limits, state.pipeline).map_err(|e| {
                            SessionError::Unavailable(format!("vehicle {vehicle_id:?}'s snapshot: {e}"))
                        })?;
                    counters.received.store(state.received, Ordering::Relaxed);
                    counters.rejected.store(state.rejected, Ordering::Relaxed);
                    let held = Held {
                        sequences: state.streams,
                        stamps: state.held,
                    };
                    (pipeline, held, state.frames_ignored)
                }
            };
            let (queue, jobs) = mpsc::channel(self.context.settings.ingest.vehicle_queue);
            let camera = match &self.segmenter {
                _ if self.spec.segmentation == Segmentation::None => CameraUse::Ignore,
                Some(segmenter) => CameraUse::Segment(Arc::clone(segmenter)),
                None => CameraUse::VehicleMasks,
            };
            let worker = VehicleWorker::new(
                Arc::clone(&id),
                pipeline,
                registration.alignment,
                camera,
                Arc::clone(&counters),
                Arc::clone(&self.context.metrics),
                frames_ignored,
            );
            let path = Arc::clone(&worker.path);
            let pings = Arc::clone(&worker.pings);
            let max_waiting = self.context.settings.ingest.vehicle_queue;
            tokio::spawn(worker.run(jobs, self.map.jobs(), Arc::clone(&self.context.pool), max_waiting));
            Ok(RegisteredVehicle {
                id,
                rig: Arc::new(rig),
                rig_toml: registration.rig_toml.into(),
                ros2_binding_toml: registration.ros2_binding_toml.into(),
                order,
                alignment: registration.alignment,
                queue,
                counters,
                sending: Arc::default(),
                held: Arc::new(Mutex::new(held)),
                path,
                pings,
            })
        })
    }

    /// Queues one item of a vehicle's; waits while the vehicle's queue is full. On a
    /// durable session the item is appended to the log first (its ticket is answered once
    /// that is durable). Refuses items for unknown vehicles, for a closed session, camera
    /// frames that do not fit the rig and items the log cannot take (the ticket then stays
    /// silent); refusals later in the pipeline go to the ticket. An item the session holds
    /// already (same vehicle and stream id, a sequence not above the one held) is skipped.
    /// Transports hand items in through `api::admission`, which calls this.
    pub async fn submit(
        &self,
        vehicle_id: &str,
        data: SensorData,
        origin: ItemOrigin,
        ticket: Option<ItemTicket>,
    ) -> Result<Submitted, Refusal> {
        let against = Against {
            vehicles: &self.vehicles,
            map: self.map.gauges(),
            durability: self.durability.as_ref(),
        };
        self.admission
            .submit(against, vehicle_id, data, origin, ticket)
            .await
    }

    /// Counts the refusal of an item of a vehicle's that a transport could not hand in
    /// (too large, not decodable, a frame that does not fit), by reason and in the
    /// vehicle's counters; returns it.
    pub fn refused_at_edge(&self, vehicle_id: &str, refusal: Refusal) -> Refusal {
        self.admission
            .refused_at_edge(&self.vehicles, vehicle_id, refusal)
    }

    /// Checks a camera frame's stated image and mask sizes against the vehicle's camera,
    /// before anything is decoded.
    pub fn check_stated_frame(&self, vehicle_id: &str, sizes: FrameSizes) -> Result<(), Refusal> {
        self.admission
            .check_stated_frame(&self.vehicles, vehicle_id, sizes)
    }

    /// The vehicles registered with a ROS 2 binding, with its text.
    pub fn ros2_bindings(&self) -> Vec<(Arc<str>, Arc<str>)> {
        self.vehicles
            .each(|v| (Arc::clone(&v.id), Arc::clone(&v.ros2_binding_toml)))
            .into_iter()
            .filter(|(_, binding)| !binding.trim().is_empty())
            .collect()
    }

    /// The vehicle's camera's width and height (`None`: no such vehicle, or no camera).
    pub fn camera_size(&self, vehicle_id: &str) -> Option<(u32, u32)> {
        self.vehicles
            .get(vehicle_id, |v| {
                let camera = v.rig.camera.as_ref()?;
                Some((camera.model().width(), camera.model().height()))
            })
            .flatten()
    }

    /// Waits until everything queued so far for these vehicles is in the map.
    pub async fn barrier(&self, vehicle_ids: &[Arc<str>]) {
        for wait in self.vehicles.send_each(vehicle_ids, VehicleJob::Barrier).await {
            let _ = wait.await;
        }
    }

    /// A clean cut of the session's data for a command (an edit, a correction): ingest
    /// held out (a durable session's whole cut), every vehicle's queue drained into the
    /// map. Refused while the server stops and for a closed session (checked under the
    /// cut: a close's final snapshot is either before the command or after it).
    async fn clean_cut(&self, what: &str) -> Result<Option<RwLockWriteGuard<'_, ()>>, SessionError> {
        if self.admission.is_stopping() {
            return Err(SessionError::Unavailable(format!(
                "the server is stopping; send the {what} again after it restarts"
            )));
        }
        let cut = match &self.durability {
            Some(durability) => Some(durability.hold_whole_cut().await),
            None => None,
        };
        if self.is_closed() {
            return Err(SessionError::Closed(self.id.clone()));
        }
        self.barrier(&self.vehicle_ids()).await;
        Ok(cut)
    }

    /// Appends a command's record to a durable session's log; its position (`None`:
    /// ephemeral, nothing to log).
    fn log_command(&self, record: &[u8], what: &str) -> Result<Option<u64>, SessionError> {
        let Some(durability) = &self.durability else {
            return Ok(None);
        };
        let position = durability.append(record).map_err(|e| {
            SessionError::Storage(format!(
                "session {:?}: the log could not take the {what}: {e}",
                self.id
            ))
        })?;
        Ok(Some(position))
    }

    /// Applies a map edit at one point of the session's data: every keyframe and cloud
    /// that the items accepted before it make is in the map first (each vehicle's queue
    /// drained; an item still waiting for its partners, a ping for the pose after it, maps
    /// after the edit), and nothing of the items accepted after it. A durable session logs
    /// it in that place, where recovery replays it, and answers once the log holds it
    /// durably. Refused for a closed session, while the server stops, and when the log
    /// cannot take it (the map is then unchanged).
    pub async fn edit_map(&self, edit: MapEdit) -> Result<InsertReport, SessionError> {
        edit.validate()?;
        let cut = self.clean_cut("edit").await?;
        let mut logged = None;
        let record = LogRecord::map_edit(&edit);
        let log = || {
            logged = self.log_command(&record, "edit")?;
            Ok(())
        };
        let report = self.map.edit(edit, log).await?;
        drop(cut);
        if let (Some(durability), Some(position)) = (&self.durability, logged) {
            durability.durable_past(position).await;
        }
        tracing::info!(session = %self.id, ?edit, version = report.version, forgotten = report.changed.len(), "map edited");
        Ok(report)
    }

    /// The writer's job for a correction of a registered vehicle.
    pub(super) fn correction_job(
        &self,
        vehicle_id: &str,
        correction: NavCorrection,
    ) -> Result<CorrectionJob, SessionError> {
        let (vehicle, alignment) = self
            .vehicles
            .with(vehicle_id, |v| (Arc::clone(&v.id), v.alignment))?;
        Ok(CorrectionJob {
            vehicle,
            alignment,
            correction,
            tolerance: self.context.settings.correction.tolerance(),
        })
    }

    /// Applies a vehicle's navigation correction at one point of the session's data, as
    /// [`Self::edit_map`] applies an edit: every keyframe the items accepted before it
    /// make is in the map first, then each keyframe the correction moves by more than the
    /// tolerance is re-integrated at its new pose, and keyframes mapped later are placed
    /// by it. Checked against the keyframes before it is logged (refused: nothing
    /// changes); answers once it is applied and durable. Ingest waits only while it is
    /// checked and logged; queries answer throughout, each on one map version.
    pub async fn correct_navigation(
        &self,
        vehicle_id: &str,
        correction: NavCorrection,
    ) -> Result<CorrectionReport, SessionError> {
        correction.validate()?;
        let newest = self.vehicles.with(vehicle_id, |v| {
            let held = v.held.lock().expect("held lock");
            held.stamps.iter().flatten().copied().reduce(f64::max)
        })?;
        if let (NavCorrection::Trajectory(poses), Some(newest)) = (&correction, newest)
            && poses[0].0 > newest + MAX_POSE_DISTANCE
        {
            return Err(FieldError::new(
                "navigation correction",
                "trajectory.poses[0].stamp",
                format_args!(
                    "is {} s, after anything {vehicle_id:?} sent (its newest item is at {newest} s)",
                    poses[0].0
                ),
            )
            .into());
        }
        let _in_flight = self.corrections.begin(vehicle_id, correction.range())?;
        let job = self.correction_job(vehicle_id, correction)?;
        let cut = self.clean_cut("correction").await?;
        self.map.check_correction(job.clone()).await?;
        let mut logged = None;
        let record = LogRecord::correction(vehicle_id, &job.correction);
        let log = || {
            logged = self.log_command(&record, "correction")?;
            Ok(())
        };
        let applied = self.map.correct(job, log).await?;
        // Logged and queued: ingest goes on behind it.
        drop(cut);
        let report = applied
            .await
            .map_err(|_| SessionError::Unavailable("the session's map writer stopped".into()))??;
        if let (Some(durability), Some(position)) = (&self.durability, logged) {
            durability.durable_past(position).await;
        }
        tracing::info!(
            session = %self.id,
            vehicle = vehicle_id,
            moved = report.moved,
            version = report.map_version,
            "navigation corrected"
        );
        Ok(report)
    }

    /// Refuses further ingest, fuses what the vehicles still buffer and waits until it is
    /// in the map; a durable session then writes a snapshot and marks its manifest closed.
    /// Closing twice is harmless.
    pub async fn close(&self) -> Result<(), SessionError> {
        self.admission.close();
        let all = self.vehicle_ids();
        for wait in self.vehicles.send_each(&all, VehicleJob::Flush).await {
            let _ = wait.await;
        }
        if let Some(durability) = &self.durability {
            self.write_snapshot(true).await?;
            durability.write_manifest(&self.manifest(true))?;
        }
        tracing::info!(session = %self.id, "session closed");
        Ok(())
    }

    /// Ends the session's watches and refuses ingest: it is being deleted.
    pub(crate) fn shut_down(&self) {
        self.admission.close();
        self.map.close();
        self.ended.send_replace(true);
    }

    /// Ends the session's watches and refuses ingest as unavailable, persisting nothing:
    /// the server is stopping (a durable session comes back as it was).
    pub(crate) fn stop(&self) {
        self.admission.stop();
        self.map.close();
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

    /// Runs `f` on the map at one version, off the async threads, and says the stamp of
    /// the newest keyframe in it then (seconds; `None`: none yet).
    pub async fn read_stamped<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> (R, Option<f64>) {
        self.map.read_stamped(f).await
    }

    /// Runs `f` on the map at one version, off the async threads.
    pub async fn read<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> R {
        self.map.read(f).await
    }

    /// Runs `f` on the map and its clearance fields at one version, off the async threads.
    /// The first call builds the fields from the whole map (seconds for a large one);
    /// from then on every insert keeps them.
    pub async fn read_with_clearance<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap, &Clearance) -> R + Send + 'static,
    ) -> Result<R, FieldError> {
        self.map.read_with_clearance(f).await
    }

    /// A vehicle's summary.
    pub fn vehicle(&self, vehicle_id: &str) -> Result<VehicleSummary, SessionError> {
        self.vehicles.with(vehicle_id, RegisteredVehicle::summary)
    }

    /// A vehicle's rig and where it has been.
    pub fn vehicle_path(&self, vehicle_id: &str) -> Result<(Arc<VehicleRig>, VehiclePath), SessionError> {
        self.vehicles.with(vehicle_id, |v| {
            (Arc::clone(&v.rig), v.path.lock().expect("path lock").clone())
        })
    }

    /// The vehicles' ids, in registration order.
    pub fn vehicle_ids(&self) -> Vec<Arc<str>> {
        self.vehicles.ids()
    }

    /// A vehicle's newest pose, `(stamp, T_map_vehicle)`, if it reported one.
    pub fn latest_pose(&self, vehicle_id: &str) -> Result<Option<(f64, Transform)>, SessionError> {
        self.vehicles
            .with(vehicle_id, |v| v.path.lock().expect("path lock").latest)
    }

    /// A vehicle's newest pings; the vehicle keeps them for 5 s after each look (none
    /// before the first).
    pub fn watch_pings(&self, vehicle_id: &str) -> Result<LatestPings, SessionError> {
        self.vehicles.with(vehicle_id, |v| {
            let mut pings = v.pings.lock().expect("pings lock");
            pings.look();
            pings.clone()
        })
    }

    /// Every vehicle's keyframe poses, in registration order.
    pub(super) fn vehicle_paths(&self) -> Vec<(String, Vec<(f64, Transform)>)> {
        self.vehicles.each(|v| {
            (
                v.id.to_string(),
                v.path.lock().expect("path lock").keyframes.clone(),
            )
        })
    }

    /// Keyframes fused so far by these vehicles.
    pub fn keyframes_of(&self, vehicle_ids: &[Arc<str>]) -> u64 {
        self.vehicles.keyframes_of(vehicle_ids)
    }

    /// The map's version now.
    pub fn map_version(&self) -> u64 {
        self.map.version()
    }

    /// The map's version, voxels by state and memory as of its last insert, read without
    /// touching the map (for `/metrics`).
    pub fn map_gauges(&self) -> MapGaugeValues {
        self.map.gauges()
    }

    /// Each vehicle's id and the items waiting in its queue.
    pub fn queue_depths(&self) -> Vec<(String, usize)> {
        self.vehicles.queue_depths()
    }

    /// The session's state, its vehicles' counters and its map's statistics.
    pub async fn summary(&self) -> SessionSummary {
        let (map, resolution) = self.read(|map| (map_stats(map), map.grid().resolution())).await;
        SessionSummary {
            id: self.id.clone(),
            spec: self.spec.clone(),
            closed: self.is_closed(),
            created: self.created,
            vehicles: self.vehicles.summaries(),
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
        self.map.client_watch(&self.id, from_version, clearance).await
    }

    /// Follows the map's changes and those of its clearance field to `obstacles`: first
    /// the whole map and field as a reset (building the fields if no planner query has
    /// yet), then each delta with the field's changes at its version.
    pub async fn watch_with_clearance(&self, obstacles: Obstacles) -> Result<DeltaWatch, SessionError> {
        self.map.watch_with_clearance(obstacles).await
    }

    /// Follows the map's changes after `from_version` (0: from the whole map).
    pub async fn watch(&self, from_version: u64) -> DeltaWatch {
        self.map.watch(from_version).await
    }

    /// How far the session's log is durable (a durable session's), to acknowledge items
    /// by their [`ItemOutcome::log_position`](crate::session::ItemOutcome).
    pub fn durability(&self) -> Option<tokio::sync::watch::Receiver<Durable>> {
        self.durability.as_ref().map(Durability::durable)
    }

    /// Whether the session is kept in the data directory (its transports then pass each
    /// item's wire message in its [`ItemOrigin`]).
    pub fn is_durable(&self) -> bool {
        self.durability.is_some()
    }

    /// The manifest that describes the session now.
    pub(super) fn manifest(&self, closed: bool) -> Manifest {
        Manifest {
            session_id: self.id.clone(),
            spec: self.spec.clone(),
            created: self.created,
            closed,
            vehicles: self.vehicles.each(|v| VehicleRegistration {
                vehicle_id: v.id.to_string(),
                rig_toml: v.rig_toml.to_string(),
                alignment: v.alignment,
                ros2_binding_toml: v.ros2_binding_toml.to_string(),
            }),
        }
    }

    /// Writes a snapshot of the map and every vehicle pipeline (durable sessions only);
    /// skipped when nothing was logged since the last one, unless `force`.
    pub async fn write_snapshot(&self, force: bool) -> Result<(), SessionError> {
        let Some(durability) = &self.durability else {
            return Ok(());
        };
        durability
            .write_snapshot(&self.id, (&self.vehicles, &self.map), self.spec.retain_raw, force)
            .await
    }

    /// One vehicle's items as the session took them (its log, in order), as an
    /// `SMREC001` recording; only for a durable session that retains its raw data.
    pub async fn export_recording(&self, vehicle_id: &str) -> Result<Vec<u8>, SessionError> {
        let durability = match &self.durability {
            Some(durability) if self.spec.retain_raw => durability,
            _ => {
                return Err(SessionError::Unavailable(format!(
                    "session {:?} does not keep its raw data: create it with retain_raw on a server with a data directory",
                    self.id
                )));
            }
        };
        let rig_toml = self.vehicles.with(vehicle_id, |v| v.rig_toml.to_string())?;
        let source = format!("session {}", self.id);
        tokio::task::block_in_place(|| durability.files().recording(vehicle_id, source, rig_toml))
            .map_err(|e| SessionError::Storage(format!("session {:?}: {e}", self.id)))
    }

    /// Deletes the session's files (it is being deleted).
    pub(crate) fn remove_files(&self) -> Result<(), SessionError> {
        match &self.durability {
            Some(durability) => durability
                .files()
                .remove()
                .map_err(|e| SessionError::Storage(format!("session {:?}: {e}", self.id))),
            None => Ok(()),
        }
    }
}

/// Writes a durable session's snapshots when they are due, until the session is gone.
async fn take_snapshots(session: Weak<MappingSession>) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let Some(session) = session.upgrade() else {
            return;
        };
        if session.admission.is_stopping() || session.is_closed() {
            return;
        }
        let Some(durability) = &session.durability else {
            return;
        };
        if durability.snapshot_due().await
            && let Err(error) = session.write_snapshot(false).await
        {
            tracing::error!(%error, "snapshot failed; the log keeps everything meanwhile");
        }
    }
}
