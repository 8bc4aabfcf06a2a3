//! A session's one map writer: places keyframes (recording what re-integration needs),
//! applies edits and navigation corrections in the order they come, brings the clearance
//! field up to date and records each change in the delta log while the map is still
//! locked, and answers barriers once everything before them is in. What a change adds is
//! worked out under the read lock (queries go on meanwhile); only adding it takes the
//! write lock.

use std::sync::atomic::Ordering;
use std::sync::{Arc, RwLock};
use std::time::Instant;

use tokio::sync::{mpsc, oneshot};

use crate::session::{DeltaLog, Limit, MapGauges, ServiceMetrics};
use seamap_core::correction::{
    CorrectionError, KeyframeMove, KeyframeStore, MoveTolerance, NavCorrection, VehicleCloud, apply_moves,
    batches, check_moves, move_terms,
};
use seamap_core::error::FieldError;
use seamap_core::geometry::Transform;
use seamap_core::mapping::{Clearance, InsertReport, MapEdit, OccupancyMap, TermChange, VoxelKey};
use seamap_core::mapping::{ClearanceDelta, MapDelta};

/// The map shared by its writer and the session's readers, with its clearance fields
/// under the same lock, so that an answer from both is at one map version.
pub(crate) type SharedMap = Arc<RwLock<MapState>>;

/// A session's map and what is kept with it.
#[derive(Debug)]
pub(crate) struct MapState {
    pub(crate) map: Box<dyn OccupancyMap>,
    /// The stamp of the newest keyframe in it, seconds (`None`: none yet). What the map's
    /// messages carry as their time (ROS 2 header stamps follow the data, not the clock).
    pub(crate) data_stamp: Option<f64>,
    /// Its clearance fields, updated with every insert once a planner query asked for
    /// them (until then no insert pays for them).
    pub(crate) clearance: Option<Clearance>,
    /// Its keyframes, as re-integration needs them.
    pub(crate) keyframes: KeyframeStore,
}

/// A map as a session starts with it: a new one or a recovered one, with the stamp of
/// the newest keyframe in it and its keyframes.
#[derive(Debug)]
pub(crate) struct StampedMap {
    pub(crate) map: Box<dyn OccupancyMap>,
    pub(crate) data_stamp: Option<f64>,
    pub(crate) keyframes: KeyframeStore,
}

/// A keyframe (or another sensor's cloud) to map: its vehicle's points in the vehicle
/// frame and the pose the vehicle sent.
#[derive(Debug)]
pub(crate) struct KeyframeJob {
    pub(crate) vehicle: Arc<str>,
    /// The vehicle's registration alignment, `T_map_odom`.
    pub(crate) alignment: Transform,
    pub(crate) stamp: f64,
    /// `T_odom_vehicle`, as sent.
    pub(crate) odom_pose: Transform,
    pub(crate) cloud: VehicleCloud,
}

/// A navigation correction for the writer.
#[derive(Debug, Clone)]
pub(crate) struct CorrectionJob {
    pub(crate) vehicle: Arc<str>,
    /// The vehicle's registration alignment, `T_map_odom`.
    pub(crate) alignment: Transform,
    pub(crate) correction: NavCorrection,
    pub(crate) tolerance: MoveTolerance,
}

/// What a correction did (or, checked only, would do).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CorrectionReport {
    /// Keyframes re-integrated at new poses.
    pub moved: usize,
    /// The map's version once they all are.
    pub map_version: u64,
}

/// Work for the map writer.
#[derive(Debug)]
pub(crate) enum MapJob {
    /// A keyframe to place and insert, with its ping's arrival for the latency histogram.
    Keyframe {
        keyframe: KeyframeJob,
        ping_arrival: Option<Instant>,
    },
    /// A navigation correction to apply (or, with `check_only`, to check against the
    /// keyframes); answers with what it did.
    Correct {
        job: CorrectionJob,
        check_only: bool,
        done: oneshot::Sender<Result<CorrectionReport, CorrectionError>>,
    },
    /// An edit to apply; answers with what it did.
    Edit {
        edit: MapEdit,
        done: oneshot::Sender<Result<InsertReport, FieldError>>,
    },
    /// Answer once every earlier job is done.
    Barrier(oneshot::Sender<()>),
}

/// Runs until every sender is gone. Once the map's voxel storage reaches
/// `max_map_bytes`, scans are dropped (and counted) rather than inserted.
pub(crate) async fn run_map_writer(
    map: SharedMap,
    deltas: Arc<DeltaLog>,
    (metrics, gauges): (Arc<ServiceMetrics>, Arc<MapGauges>),
    max_map_bytes: usize,
    mut jobs: mpsc::Receiver<MapJob>,
) {
    while let Some(job) = jobs.recv().await {
        match job {
            MapJob::Keyframe {
                keyframe,
                ping_arrival,
            } => {
                let (map, deltas) = (Arc::clone(&map), Arc::clone(&deltas));
                let (metrics, gauges) = (Arc::clone(&metrics), Arc::clone(&gauges));
                tokio::task::spawn_blocking(move || {
                    if gauges.read().memory_bytes >= max_map_bytes as u64 {
                        metrics.limits.count(Limit::MapBytes, 1);
                        return;
                    }
                    insert(&map, &deltas, (&metrics, &gauges), keyframe, ping_arrival)
                })
                .await
                .expect("map inserts do not panic");
            }
            MapJob::Correct {
                job,
                check_only,
                done,
            } => {
                let (map, deltas) = (Arc::clone(&map), Arc::clone(&deltas));
                let gauges = Arc::clone(&gauges);
                let applied =
                    tokio::task::spawn_blocking(move || correct(&map, &deltas, &gauges, &job, check_only))
                        .await
                        .expect("corrections do not panic");
                let _ = done.send(applied);
            }
            MapJob::Edit { edit, done } => {
                let (map, deltas) = (Arc::clone(&map), Arc::clone(&deltas));
                let gauges = Arc::clone(&gauges);
                let applied = tokio::task::spawn_blocking(move || apply_edit(&map, &deltas, &gauges, &edit))
                    .await
                    .expect("map edits do not panic");
                let _ = done.send(applied);
            }
            MapJob::Barrier(done) => {
                let _ = done.send(());
            }
        }
    }
}

/// Applies an edit. Watchers are sent the whole map as a reset (a delta lists voxels with
/// data, and the edit's have none left) with the clearance fields' changes at its version.
fn apply_edit(
    map: &SharedMap,
    deltas: &DeltaLog,
    gauges: &MapGauges,
    edit: &MapEdit,
) -> Result<InsertReport, FieldError> {
    let mut state = map.write().expect("map lock");
    let MapState {
        map,
        clearance,
        keyframes,
        ..
    } = &mut *state;
    let report = edit.apply(map.as_mut())?;
    keyframes.edit(*edit);
    let clearance_delta = clearance
        .as_mut()
        .and_then(|clearance| follow_clearance(clearance, map.as_ref(), &report.changed, deltas));
    deltas.publish(MapDelta {
        clearance: clearance_delta,
        ..MapDelta::whole_map(map.as_ref())
    });
    gauges.record(map.as_ref());
    Ok(report)
}

/// Brings the clearance fields up to date with the voxels a change touched; their changes,
/// while a watcher wants them.
fn follow_clearance(
    clearance: &mut Clearance,
    map: &dyn OccupancyMap,
    changed: &[VoxelKey],
    deltas: &DeltaLog,
) -> Option<Arc<ClearanceDelta>> {
    // Changes are noted only while a watcher wants them.
    clearance.track_changes(deltas.clearance_wanted());
    clearance.follow(map, changed);
    clearance.tracks_changes().then(|| {
        let (occupied, occupied_or_unknown) = clearance.take_changes();
        Arc::new(ClearanceDelta {
            reset: false,
            max_distance: clearance.max_distance(),
            occupied: Some(occupied),
            occupied_or_unknown: Some(occupied_or_unknown),
        })
    })
}

/// Sends watchers a change's voxels (and the clearance fields' changes at its version).
fn publish_change(
    map: &dyn OccupancyMap,
    clearance: &mut Option<Clearance>,
    report: &InsertReport,
    deltas: &DeltaLog,
) {
    let clearance_delta = clearance
        .as_mut()
        .and_then(|clearance| follow_clearance(clearance, map, &report.changed, deltas));
    let grid = map.grid();
    deltas.publish(MapDelta {
        version: report.version,
        reset: false,
        resolution: grid.resolution(),
        voxels: report
            .changed
            .iter()
            .map(|&k| (grid.key_to_pos(k), map.estimate(k)))
            .collect(),
        clearance: clearance_delta,
    });
}

/// Applies a correction: plans it (refused: nothing changes), adopts the vehicle's new
/// placement, then moves its keyframes batch by batch, each batch one map version whose
/// terms were computed under the read lock.
fn correct(
    map: &SharedMap,
    deltas: &DeltaLog,
    gauges: &MapGauges,
    job: &CorrectionJob,
    check_only: bool,
) -> Result<CorrectionReport, CorrectionError> {
    map.write()
        .expect("map lock")
        .keyframes
        .add_vehicle(&job.vehicle, job.alignment);
    let plan = {
        let state = map.read().expect("map lock");
        let plan = state
            .keyframes
            .plan(&job.vehicle, &job.correction, job.tolerance)?;
        check_moves(state.map.as_ref(), &state.keyframes, &plan.moves)?;
        plan
    };
    let moved = plan.moves.len();
    if check_only {
        return Ok(CorrectionReport {
            moved,
            map_version: map.read().expect("map lock").map.version(),
        });
    }
    let batches: Vec<Vec<KeyframeMove>> = {
        let mut state = map.write().expect("map lock");
        state.keyframes.adopt(&plan);
        batches(&state.keyframes, &plan.moves)
            .into_iter()
            .map(<[KeyframeMove]>::to_vec)
            .collect()
    };
    for batch in &batches {
        let terms = {
            let state = map.read().expect("map lock");
            move_terms(state.map.as_ref(), &state.keyframes, batch)
        };
        let mut state = map.write().expect("map lock");
        let MapState {
            map,
            clearance,
            keyframes,
            ..
        } = &mut *state;
        let report = apply_moves(map.as_mut(), keyframes, terms);
        publish_change(map.as_ref(), clearance, &report, deltas);
        gauges.record(map.as_ref());
    }
    Ok(CorrectionReport {
        moved,
        map_version: map.read().expect("map lock").map.version(),
    })
}

fn insert(
    map: &SharedMap,
    deltas: &DeltaLog,
    (metrics, gauges): (&ServiceMetrics, &MapGauges),
    keyframe: KeyframeJob,
    arrival: Option<Instant>,
) {
    let started = Instant::now();
    let KeyframeJob {
        vehicle,
        alignment,
        stamp,
        odom_pose,
        cloud,
    } = keyframe;
    let (pose, terms) = {
        let state = map.read().expect("map lock");
        let pose = state
            .keyframes
            .pose_of(&vehicle, stamp, &odom_pose)
            .unwrap_or(alignment * odom_pose);
        (pose, state.map.terms(&cloud.placed(&pose)))
    };
    let terms = match terms {
        Ok(terms) => terms,
        Err(error) => {
            metrics.insert_failures.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(%error, "keyframe scan refused by the map");
            return;
        }
    };
    let mut state = map.write().expect("map lock");
    let MapState {
        map,
        data_stamp,
        clearance,
        keyframes,
    } = &mut *state;
    keyframes.add_vehicle(&vehicle, alignment);
    keyframes.record(&vehicle, stamp, odom_pose, pose, cloud);
    let report = map.apply(&[TermChange::add(&terms)]);
    *data_stamp = Some(data_stamp.map_or(stamp, |s| s.max(stamp)));
    publish_change(map.as_ref(), clearance, &report, deltas);
    gauges.record(map.as_ref());
    drop(state);
    metrics.map_insert.observe(started.elapsed());
    if let Some(arrival) = arrival {
        metrics.ping_to_map.observe(arrival.elapsed());
    }
}
