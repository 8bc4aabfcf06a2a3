//! One vehicle's worker: takes its queued items in order, runs them through its
//! [`VehiclePipeline`] on the shared fusion pool, and hands the keyframes to the map
//! writer. The queue is bounded, so a busy pipeline slows the vehicle's senders down.
//! Frames the session's model segments keep their place in that order
//! (`frames_at_model.rs`).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{Semaphore, mpsc, oneshot};

use crate::session::frames_at_model::FramesAtModel;
use crate::session::map_writer::{KeyframeJob, MapJob};
use crate::session::{LatestPings, Limit, ServiceMetrics, VehiclePath};
use seamap_core::geometry::Transform;
use seamap_core::sensors::{SensorData, SonarRole};
use seamap_core::session_data::{Refusal, RefusalReason};
use seamap_core::vehicle::{IngestError, MapInput, PipelineState, VehiclePipeline};
use seamap_segmentation::{ModelError, Segmentation, Segmenter};

/// Items a worker takes from its queue at once, to amortise a trip to the pool.
const BATCH: usize = 32;
/// Arrival times of horizontal pings kept to time keyframes (a few seconds' worth).
const ARRIVALS_KEPT: usize = 64;

/// Where an item's outcome goes: the stream that sent it, under its sequence number. A
/// ticket dropped unanswered (its session was deleted with the item still queued)
/// answers that the session is gone, so no stream waits for it forever. A logged item's
/// outcome names its log record, so that the stream acknowledges it once that is durable.
#[derive(Debug)]
pub struct ItemTicket {
    sequence: u64,
    vehicle_id: Arc<str>,
    reply: Option<mpsc::UnboundedSender<ItemOutcome>>,
    log_position: Option<u64>,
}

/// What became of one item.
#[derive(Debug, Clone, PartialEq)]
pub struct ItemOutcome {
    /// The sender's sequence number.
    pub sequence: u64,
    /// The vehicle it was for.
    pub vehicle_id: Arc<str>,
    /// Taken into the pipeline, or refused and why.
    pub result: Result<(), Refusal>,
    /// Its record in the session's log (a durable session's): it is acknowledged once
    /// the log is durable past it.
    pub log_position: Option<u64>,
}

impl ItemTicket {
    /// A ticket for an item of `vehicle_id`'s.
    pub fn new(sequence: u64, vehicle_id: &str, reply: mpsc::UnboundedSender<ItemOutcome>) -> Self {
        Self {
            sequence,
            vehicle_id: vehicle_id.into(),
            reply: Some(reply),
            log_position: None,
        }
    }

    /// The item is the log's record at `position`.
    pub(crate) fn logged_at(&mut self, position: u64) {
        self.log_position = Some(position);
    }

    /// The sender's sequence number.
    pub fn sequence(&self) -> u64 {
        self.sequence
    }

    /// Reports the outcome; a stream that went away no longer cares.
    pub(crate) fn answer(mut self, result: Result<(), Refusal>) {
        if let Some(reply) = self.reply.take() {
            let _ = reply.send(ItemOutcome {
                sequence: self.sequence,
                vehicle_id: Arc::clone(&self.vehicle_id),
                result,
                log_position: self.log_position,
            });
        }
    }

    /// Drops the ticket without an answer (the caller was told directly).
    pub(crate) fn dismiss(mut self) {
        self.reply = None;
    }
}

impl Drop for ItemTicket {
    fn drop(&mut self) {
        if self.reply.is_some() {
            let refusal = Refusal::new(
                RefusalReason::SessionClosed,
                "the session was deleted before the item was processed",
            );
            let reply = self.reply.take().expect("checked");
            let _ = reply.send(ItemOutcome {
                sequence: self.sequence,
                vehicle_id: Arc::clone(&self.vehicle_id),
                result: Err(refusal),
                log_position: None,
            });
        }
    }
}

/// Work for a vehicle's worker.
#[derive(Debug)]
pub(crate) enum VehicleJob {
    /// An item, already validated against the rig.
    Item {
        data: SensorData,
        received: Instant,
        ticket: Option<ItemTicket>,
    },
    /// Fuse everything buffered (the session closes), then answer once it is mapped.
    Flush(oneshot::Sender<()>),
    /// Answer once everything queued before it is in the map.
    Barrier(oneshot::Sender<()>),
    /// Hand out the pipeline's state after everything queued before it, and map what
    /// that brought (a snapshot).
    Capture(oneshot::Sender<CapturedVehicle>),
    /// A frame the session's model segmented (or failed to), in the place the frame came
    /// in (made by `FramesAtModel`, never queued).
    Segmented {
        stamp: f64,
        result: Result<Segmentation, ModelError>,
        /// From the frame's submission to the model's answer.
        latency: Duration,
        ticket: Option<ItemTicket>,
    },
}

/// A vehicle's state for a snapshot.
#[derive(Debug)]
pub(crate) struct CapturedVehicle {
    pub(crate) pipeline: PipelineState,
    pub(crate) frames_ignored: u64,
    /// Answers once every keyframe of the items before the capture is in the map.
    pub(crate) mapped: oneshot::Receiver<()>,
}

/// What a vehicle's camera frames are used for.
#[derive(Debug)]
pub(crate) enum CameraUse {
    /// Their own masks (frames without one add nothing).
    VehicleMasks,
    /// Nothing (segmentation `none`).
    Ignore,
    /// Frames without a mask go to the session's model.
    Segment(Arc<Segmenter>),
}

/// A vehicle's counters, shared by its worker and the session's summaries.
#[derive(Debug, Default)]
pub struct VehicleCounters {
    /// Items that reached the worker or were refused at the edge.
    pub received: AtomicU64,
    /// Items refused.
    pub rejected: AtomicU64,
    /// Synchronised sets formed.
    pub frame_sets: AtomicU64,
    /// Keyframes fused.
    pub keyframes: AtomicU64,
    /// Keyframes fused without camera regions.
    pub sonar_only_keyframes: AtomicU64,
    /// Point clouds placed at their poses.
    pub point_clouds: AtomicU64,
    /// Camera frames dropped: no mask came, or the session ignores the camera.
    pub frames_unused: AtomicU64,
}

/// The worker's state, moved onto the pool for each batch.
#[derive(Debug)]
pub(crate) struct VehicleWorker {
    pub(crate) id: Arc<str>,
    pub(crate) pipeline: VehiclePipeline,
    /// `T_map_odom`.
    pub(crate) alignment: Transform,
    /// What camera frames are used for.
    pub(crate) camera: CameraUse,
    pub(crate) counters: Arc<VehicleCounters>,
    /// Where it has been, shared with the session's views.
    pub(crate) path: Arc<Mutex<VehiclePath>>,
    /// Its newest pings, shared with the session's views.
    pub(crate) pings: Arc<Mutex<LatestPings>>,
    pub(crate) metrics: Arc<ServiceMetrics>,
    arrivals: VecDeque<(f64, Instant)>,
    ignored_frames: u64,
    /// The synchroniser's drops already counted in the service's metrics.
    sync_overflowed: u64,
}

/// What a batch produced, in order.
struct BatchOutput {
    map_jobs: Vec<MapJob>,
    outcomes: Vec<(ItemTicket, Result<(), Refusal>)>,
}

impl VehicleWorker {
    pub(crate) fn new(
        id: Arc<str>,
        pipeline: VehiclePipeline,
        alignment: Transform,
        camera: CameraUse,
        counters: Arc<VehicleCounters>,
        metrics: Arc<ServiceMetrics>,
        ignored_frames: u64,
    ) -> Self {
        Self {
            id,
            pipeline,
            alignment,
            camera,
            counters,
            path: Arc::default(),
            pings: Arc::default(),
            metrics,
            arrivals: VecDeque::new(),
            ignored_frames,
            sync_overflowed: 0,
        }
    }

    /// Runs until the queue's senders are gone and no frame is at the model. At most
    /// `max_waiting` items wait behind frames at the model.
    pub(crate) async fn run(
        mut self,
        mut jobs: mpsc::Receiver<VehicleJob>,
        map_jobs: mpsc::Sender<MapJob>,
        pool: Arc<Semaphore>,
        max_waiting: usize,
    ) {
        let segmenter = match &self.camera {
            CameraUse::Segment(segmenter) => Some(Arc::clone(segmenter)),
            _ => None,
        };
        let mut order = FramesAtModel::new(max_waiting);
        let mut batch = Vec::with_capacity(BATCH);
        let mut open = true;
        loop {
            tokio::select! {
                biased;
                () = order.take_answer(), if order.awaits_model() => {}
                taken = jobs.recv_many(&mut batch, BATCH), if open && order.has_room() => {
                    open = taken > 0;
                    for job in batch.drain(..) {
                        order.push(job, segmenter.as_ref()).await;
                    }
                }
                else => break,
            }
            let work = order.take_ready();
            if work.is_empty() {
                continue;
            }
            let permit = pool.acquire().await.expect("the fusion pool is never closed");
            let started = Instant::now();
            let (worker, output) = tokio::task::spawn_blocking(move || {
                let mut worker = self;
                let output = worker.process(work);
                (worker, output)
            })
            .await
            .expect("vehicle pipelines do not panic");
            drop(permit);
            self = worker;
            self.metrics.fusion_batch.observe(started.elapsed());
            for (ticket, result) in output.outcomes {
                ticket.answer(result);
            }
            for job in output.map_jobs {
                if map_jobs.send(job).await.is_err() {
                    return; // the session is gone
                }
            }
        }
    }

    fn process(&mut self, jobs: Vec<VehicleJob>) -> BatchOutput {
        let mut out = BatchOutput {
            map_jobs: Vec::new(),
            outcomes: Vec::new(),
        };
        for job in jobs {
            match job {
                VehicleJob::Item {
                    data,
                    received,
                    ticket,
                } => {
                    let result = self.push(data, received, &mut out.map_jobs);
                    if let Err(refusal) = &result {
                        self.counters.rejected.fetch_add(1, Ordering::Relaxed);
                        self.metrics.count_refused(refusal.reason);
                    }
                    if let Some(ticket) = ticket {
                        out.outcomes.push((ticket, result));
                    }
                }
                VehicleJob::Flush(done) => {
                    let clouds = self.pipeline.finish();
                    self.queue_scans(clouds, &mut out.map_jobs);
                    out.map_jobs.push(MapJob::Barrier(done));
                }
                VehicleJob::Barrier(done) => out.map_jobs.push(MapJob::Barrier(done)),
                VehicleJob::Capture(reply) => {
                    let (done, mapped) = oneshot::channel();
                    out.map_jobs.push(MapJob::Barrier(done));
                    let _ = reply.send(CapturedVehicle {
                        pipeline: self.pipeline.state(),
                        frames_ignored: self.ignored_frames,
                        mapped,
                    });
                }
                VehicleJob::Segmented {
                    stamp,
                    result,
                    latency,
                    ticket,
                } => {
                    let result = self.take_segmentation(stamp, result, latency, &mut out.map_jobs);
                    if let Some(ticket) = ticket {
                        out.outcomes.push((ticket, result));
                    }
                }
            }
        }
        let stats = self.pipeline.stats();
        if stats.sync_overflowed > self.sync_overflowed {
            let dropped = stats.sync_overflowed - self.sync_overflowed;
            self.metrics.limits.count(Limit::SyncBuffer, dropped);
            if self.sync_overflowed == 0 {
                tracing::warn!(
                    vehicle = %self.id,
                    dropped,
                    "the synchroniser's buffers are full (limits.sync_max_items / limits.sync_max_bytes): its oldest messages are dropped; are the stamps right?"
                );
            }
            self.sync_overflowed = stats.sync_overflowed;
        }
        let c = &self.counters;
        c.frame_sets.store(stats.frame_sets, Ordering::Relaxed);
        c.keyframes.store(stats.keyframes, Ordering::Relaxed);
        c.sonar_only_keyframes
            .store(stats.sonar_only_keyframes, Ordering::Relaxed);
        c.point_clouds.store(stats.point_clouds, Ordering::Relaxed);
        c.frames_unused
            .store(stats.frames_without_mask + self.ignored_frames, Ordering::Relaxed);
        out
    }

    fn push(
        &mut self,
        data: SensorData,
        received: Instant,
        map_jobs: &mut Vec<MapJob>,
    ) -> Result<(), Refusal> {
        let data = match data {
            SensorData::Pose { stamp, pose } => {
                let pose = self.alignment * pose;
                self.path.lock().expect("path lock").add_pose(stamp, &pose);
                SensorData::Pose { stamp, pose }
            }
            SensorData::Camera { .. } if matches!(self.camera, CameraUse::Ignore) => {
                self.ignored_frames += 1;
                return Ok(());
            }
            SensorData::Ping {
                role: SonarRole::Horizontal,
                ref ping,
            } => {
                if self.arrivals.len() == ARRIVALS_KEPT {
                    self.arrivals.pop_front();
                }
                self.arrivals.push_back((ping.stamp(), received));
                data
            }
            other => other,
        };
        let shown = match &data {
            SensorData::Ping { role, ping } if self.pings.lock().expect("pings lock").wanted() => {
                Some((*role, Arc::new(ping.clone())))
            }
            _ => None,
        };
        let clouds = self.pipeline.push(data).map_err(refusal_of)?;
        if let Some((role, ping)) = shown {
            self.pings.lock().expect("pings lock").set(role, ping);
        }
        self.queue_scans(clouds, map_jobs);
        Ok(())
    }

    /// A segmented frame joins the camera stream in its place; a frame the model failed
    /// on adds nothing (it is counted, and its sonar pair fuses sonar-only).
    fn take_segmentation(
        &mut self,
        stamp: f64,
        result: Result<Segmentation, ModelError>,
        latency: Duration,
        map_jobs: &mut Vec<MapJob>,
    ) -> Result<(), Refusal> {
        self.metrics.segmentation.observe(latency);
        let mask = match result {
            Ok(segmentation) => segmentation.labels,
            Err(error) => {
                tracing::warn!(vehicle = %self.id, %error, "frame not segmented");
                self.metrics.frames_unsegmented.fetch_add(1, Ordering::Relaxed);
                self.ignored_frames += 1;
                return Ok(());
            }
        };
        self.metrics.frames_segmented.fetch_add(1, Ordering::Relaxed);
        let frame = SensorData::Camera {
            stamp,
            mask: Some(mask),
            image: None,
        };
        self.push(frame, Instant::now(), map_jobs)
    }

    fn queue_scans(&mut self, inputs: Vec<MapInput>, map_jobs: &mut Vec<MapJob>) {
        for input in inputs {
            let arrival = match &input {
                MapInput::Keyframe(cloud) => {
                    self.path
                        .lock()
                        .expect("path lock")
                        .add_keyframe(cloud.stamp, &cloud.vehicle_pose);
                    self.metrics.keyframes.fetch_add(1, Ordering::Relaxed);
                    if cloud.sonar_only {
                        self.metrics.sonar_only_keyframes.fetch_add(1, Ordering::Relaxed);
                    }
                    self.arrivals
                        .iter()
                        .find(|(stamp, _)| *stamp == cloud.stamp)
                        .map(|(_, at)| *at)
                }
                MapInput::Cloud(_) => {
                    self.metrics.point_clouds.fetch_add(1, Ordering::Relaxed);
                    None
                }
            };
            // The map writer places the points by the vehicle's corrections: it takes them
            // in the vehicle frame with the pose the vehicle sent.
            let (stamp, odom_pose, cloud) = input.into_keyframe_parts(&self.alignment);
            map_jobs.push(MapJob::Keyframe {
                keyframe: KeyframeJob {
                    vehicle: Arc::clone(&self.id),
                    alignment: self.alignment,
                    stamp,
                    odom_pose,
                    cloud,
                },
                ping_arrival: arrival,
            });
        }
    }
}

/// The refusal a pipeline error amounts to.
fn refusal_of(error: IngestError) -> Refusal {
    let reason = match &error {
        IngestError::Stream(_) | IngestError::Pose(_) => RefusalReason::OutOfOrder,
        IngestError::MaskSize { .. } | IngestError::NoCamera | IngestError::Invalid(_) => {
            RefusalReason::Malformed
        }
    };
    Refusal::new(reason, error)
}
