//! A session's one map writer: inserts keyframe scans in the order they come, brings the
//! clearance field up to date and records each insert's changes in the delta log while
//! the map is still locked, and answers barriers once everything before them is in.

use std::sync::atomic::Ordering;
use std::sync::{Arc, RwLock};
use std::time::Instant;

use tokio::sync::{mpsc, oneshot};

use crate::session::{DeltaLog, Limit, MapGauges, ServiceMetrics};
use seamap_core::mapping::{Clearance, OccupancyMap, Scan};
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
}

/// A map as a session starts with it: a new one or a recovered one, with the stamp of
/// the newest keyframe in it.
#[derive(Debug)]
pub(crate) struct StampedMap {
    pub(crate) map: Box<dyn OccupancyMap>,
    pub(crate) data_stamp: Option<f64>,
}

/// Work for the map writer.
#[derive(Debug)]
pub(crate) enum MapJob {
    /// A keyframe to insert, with its stamp and its ping's arrival for the latency
    /// histogram.
    Scan {
        scan: Scan,
        stamp: f64,
        ping_arrival: Option<Instant>,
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
            MapJob::Scan {
                scan,
                stamp,
                ping_arrival,
            } => {
                let (map, deltas) = (Arc::clone(&map), Arc::clone(&deltas));
                let (metrics, gauges) = (Arc::clone(&metrics), Arc::clone(&gauges));
                tokio::task::spawn_blocking(move || {
                    if gauges.read().memory_bytes >= max_map_bytes as u64 {
                        metrics.limits.count(Limit::MapBytes, 1);
                        return;
                    }
                    insert(&map, &deltas, (&metrics, &gauges), (&scan, stamp), ping_arrival)
                })
                .await
                .expect("map inserts do not panic");
            }
            MapJob::Barrier(done) => {
                let _ = done.send(());
            }
        }
    }
}

fn insert(
    map: &SharedMap,
    deltas: &DeltaLog,
    (metrics, gauges): (&ServiceMetrics, &MapGauges),
    (scan, stamp): (&Scan, f64),
    arrival: Option<Instant>,
) {
    let started = Instant::now();
    let mut state = map.write().expect("map lock");
    let MapState {
        map,
        data_stamp,
        clearance,
    } = &mut *state;
    match map.insert(scan) {
        Ok(report) => {
            *data_stamp = Some(data_stamp.map_or(stamp, |s| s.max(stamp)));
            let mut clearance_delta = None;
            if let Some(clearance) = clearance {
                // Changes are noted only while a watcher wants them.
                clearance.track_changes(deltas.clearance_wanted());
                clearance.follow(map.as_ref(), &report.changed);
                if clearance.tracks_changes() {
                    let (occupied, occupied_or_unknown) = clearance.take_changes();
                    clearance_delta = Some(Arc::new(ClearanceDelta {
                        reset: false,
                        max_distance: clearance.max_distance(),
                        occupied: Some(occupied),
                        occupied_or_unknown: Some(occupied_or_unknown),
                    }));
                }
            }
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
            gauges.record(map.as_ref());
            drop(state);
            metrics.map_insert.observe(started.elapsed());
            if let Some(arrival) = arrival {
                metrics.ping_to_map.observe(arrival.elapsed());
            }
        }
        Err(error) => {
            metrics.insert_failures.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(%error, "keyframe scan refused by the map");
        }
    }
}
