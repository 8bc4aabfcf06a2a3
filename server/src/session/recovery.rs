//! A durable session brought back from its files: the map and pipelines from the newest
//! readable snapshot, then the log after it replayed through the same pipelines (and its
//! map edits applied in their places), so one vehicle's map comes back bit for bit.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use crate::session::durability::Durability;
use crate::session::map_writer::StampedMap;
use crate::session::mapping_session::NewVehicle;
use crate::session::service::ServiceContext;
use crate::session::vehicle_worker::VehicleJob;
use crate::session::{MappingSession, SessionError};
use crate::storage::{LogRecord, SessionFiles, StoredSession, VehicleState};
use seamap_core::correction::KeyframeStore;
use seamap_core::formats::{keyframe_store, snapshot};
use seamap_core::fusion::Fuser;
use seamap_core::sensors::VehicleRig;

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

/// Rebuilds a durable session from its files.
pub(super) async fn recover(
    files: SessionFiles,
    stored: StoredSession,
    context: Arc<ServiceContext>,
) -> Result<(Arc<MappingSession>, Recovery), SessionError> {
    let StoredSession {
        manifest,
        snapshot,
        cut,
    } = stored;
    let (map, position, mut vehicle_states) = match snapshot {
        Some(snap) => {
            let max_keyframe_bytes = context.settings.correction.max_keyframe_bytes;
            // A snapshot from before corrections has no keyframes: what it mapped stays
            // where it is.
            let keyframes = if snap.keyframes.is_empty() {
                KeyframeStore::new(max_keyframe_bytes)
            } else {
                keyframe_store::read(&mut snap.keyframes.as_slice(), max_keyframe_bytes)
                    .map_err(|e| SessionError::Unavailable(format!("the snapshot's keyframes: {e}")))?
            };
            let map = StampedMap {
                map: snapshot::read(&mut snap.map.as_slice())
                    .map_err(|e| SessionError::Unavailable(format!("the snapshot's map: {e}")))?
                    .restore()?,
                data_stamp: snap.map_data_stamp,
                keyframes,
            };
            let states: BTreeMap<String, VehicleState> = snap
                .vehicles
                .into_iter()
                .map(|v| (v.vehicle_id.clone(), v))
                .collect();
            (Some(map), snap.log_position, states)
        }
        None => (None, 0, BTreeMap::new()),
    };
    let prepared = MappingSession::prepare(
        manifest.session_id.clone(),
        manifest.spec.clone(),
        manifest.created,
        map,
        &context,
    )?;
    // What the newest snapshot covers, not the log's end: a stop right after recovery
    // must write one covering the replayed tail.
    let session = MappingSession::start(prepared, context, Some(Durability::new(files, position)));
    for registration in manifest.vehicles {
        let rig = VehicleRig::parse_toml(&registration.rig_toml, "rig_toml").map_err(|e| {
            SessionError::Unavailable(format!(
                "the manifest's rig of {:?}: {e}",
                registration.vehicle_id
            ))
        })?;
        let restored = vehicle_states.remove(&registration.vehicle_id);
        // Accepted before: its camera is not checked against today's limit.
        let fuser = Arc::new(Fuser::new(rig.clone(), session.fusion)?);
        session.add_vehicle(NewVehicle {
            registration,
            rig,
            fuser,
            restored,
        })?;
    }
    let replayed = replay_log(&session, position).await?;
    session.barrier(&session.vehicle_ids()).await;
    if manifest.closed {
        session.admission.close();
    }
    let recovery = Recovery {
        replayed,
        snapshot_position: position,
        cut: cut.map(|c| format!("{} cut at byte {}: {}", c.path.display(), c.offset, c.damage)),
    };
    Ok((session, recovery))
}

/// Feeds the log's records from `position` on into the vehicles' queues.
async fn replay_log(session: &Arc<MappingSession>, position: u64) -> Result<u64, SessionError> {
    let session = Arc::clone(session);
    let runtime = tokio::runtime::Handle::current();
    tokio::task::spawn_blocking(move || {
        let durability = session
            .durability
            .as_ref()
            .expect("a recovered session is durable");
        let mut replayed = 0;
        let mut failure = None;
        durability
            .files()
            .replay_from(position, |at, bytes| {
                if failure.is_some() {
                    return;
                }
                match replay_record(&session, &bytes, &runtime) {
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

/// One logged item into its vehicle's queue, held as it was when it was taken; a map
/// edit applied once everything before it is mapped, as it was.
fn replay_record(
    session: &MappingSession,
    bytes: &[u8],
    runtime: &tokio::runtime::Handle,
) -> Result<(), String> {
    let item = match LogRecord::decode(bytes)? {
        LogRecord::Item(item) => item,
        LogRecord::MapEdit(edit) => {
            return runtime.block_on(async {
                session.barrier(&session.vehicle_ids()).await;
                let replayed = session.map.edit(edit, || Ok(())).await;
                replayed.map(drop).map_err(|e| e.to_string())
            });
        }
        LogRecord::Correction {
            vehicle_id,
            correction,
        } => {
            return runtime.block_on(async {
                session.barrier(&session.vehicle_ids()).await;
                let job = session.correction_job(&vehicle_id, correction).map_err(|e| e.to_string())?;
                let applied = session.map.correct(job, || Ok(())).await.map_err(|e| e.to_string())?;
                match applied.await {
                    Ok(Ok(_)) => Ok(()),
                    // Refused live as it is now (it was checked before it was logged):
                    // nothing changed then either.
                    Ok(Err(refused)) => {
                        tracing::warn!(vehicle = %vehicle_id, %refused, "a logged correction is refused on replay");
                        Ok(())
                    }
                    Err(_) => Err("the session's map writer stopped".to_owned()),
                }
            });
        }
    };
    let (queue, counters, held) = session
        .vehicles
        .get(&item.vehicle_id, |v| {
            (v.queue.clone(), Arc::clone(&v.counters), Arc::clone(&v.held))
        })
        .ok_or_else(|| {
            format!(
                "names vehicle {:?}, which the manifest does not list",
                item.vehicle_id
            )
        })?;
    session.context.metrics.count_received(item.data.kind());
    counters
        .received
        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    held.lock()
        .expect("held lock")
        .hold(item.stream_id, item.sequence, &item.data);
    let job = VehicleJob::Item {
        data: item.data,
        received: Instant::now(),
        ticket: None,
    };
    runtime
        .block_on(queue.send(job))
        .map_err(|_| "the vehicle's worker stopped".to_owned())
}

#[cfg(test)]
mod tests {
    use seamap_core::correction::NavCorrection;
    use seamap_core::geometry::{Point, Transform, transform_from_xyz_rpy};
    use seamap_core::mapping::{MapEdit, StateFilter, VoxelKey, voxels_sorted};
    use seamap_core::sensors::SensorData;
    use seamap_core::session_data::SessionSpec;
    use seamap_sim::{PassSettings, Scene, render_pass};

    use crate::session::{ItemOrigin, ServiceSettings, SessionRegistry};
    use crate::storage::{DataDir, StorageSettings};

    const RIG: &str = include_str!("../../../deploy/rigs/tank.toml");

    /// Two seconds of the demo pass.
    fn pass() -> Vec<SensorData> {
        let rig = seamap_core::sensors::VehicleRig::parse_toml(RIG, "tank").unwrap();
        let settings = PassSettings {
            duration: 2.0,
            ..PassSettings::default()
        };
        render_pass(&Scene::demo(), &rig, &settings).unwrap()
    }

    /// A session `harbour` of `registry` with vehicle `rov1`, fed `items`.
    async fn fed(
        registry: &SessionRegistry,
        items: &[SensorData],
    ) -> std::sync::Arc<crate::session::MappingSession> {
        let session = registry.create(Some("harbour"), SessionSpec::default()).unwrap();
        session
            .register_vehicle("rov1", RIG, Transform::identity(), "")
            .await
            .unwrap();
        for item in items {
            session
                .submit("rov1", item.clone(), ItemOrigin::default(), None)
                .await
                .unwrap();
        }
        session
    }

    /// A durable registry on `path`, and what opening it recovered.
    async fn open(path: &std::path::Path) -> (SessionRegistry, crate::session::RecoveryReport) {
        SessionRegistry::open(
            ServiceSettings::default(),
            DataDir::open(path).unwrap(),
            StorageSettings::default(),
        )
        .await
        .unwrap()
    }

    /// Stops the server as a crash would (no snapshot) once the session's log holds its
    /// first `records` durably.
    async fn crash_once_durable(
        registry: SessionRegistry,
        session: std::sync::Arc<crate::session::MappingSession>,
        records: u64,
    ) {
        let mut durable = session.durability().unwrap();
        durable.wait_for(|d| d.through >= records).await.unwrap();
        drop(session);
        registry.shut_down();
    }

    /// Every voxel with data, after the session is closed (what its pipelines held is
    /// mapped).
    async fn closed_map(session: &crate::session::MappingSession) -> Vec<(VoxelKey, f64)> {
        session.close().await.unwrap();
        session
            .read(|map| {
                voxels_sorted(map, StateFilter::ALL)
                    .into_iter()
                    .map(|(key, estimate)| (key, estimate.probability))
                    .collect()
            })
            .await
    }

    /// A server that stops without a snapshot (a crash) comes back from its log alone: every
    /// item replayed through the same pipelines, the vehicle's counters as they were, and
    /// the same map as a session that never stopped.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_session_stopped_before_any_snapshot_comes_back_from_its_log_as_it_was() {
        let path = std::env::temp_dir().join(format!("seamap-recovery-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        let items = pass();
        let (registry, _) = open(&path).await;
        let session = fed(&registry, &items).await;
        crash_once_durable(registry, session, items.len() as u64).await;

        let (recovered, report) = open(&path).await;
        assert_eq!(report.sessions, 1);
        assert_eq!(report.replayed, items.len() as u64);
        assert!(report.unrecoverable.is_empty(), "{:?}", report.unrecoverable);
        let session = recovered.get("harbour").unwrap();
        assert_eq!(session.vehicle("rov1").unwrap().received, items.len() as u64);

        let reference = SessionRegistry::new(ServiceSettings::default());
        let fresh = fed(&reference, &items).await;
        let uninterrupted = closed_map(&fresh).await;
        let replayed = closed_map(&session).await;
        assert!(uninterrupted.len() > 100, "a map was made");
        assert!(replayed == uninterrupted, "the replayed map differs");
        drop(recovered);
        std::fs::remove_dir_all(&path).unwrap();
    }

    /// A map edit is replayed in its place in the log: a session that crashed after
    /// items, a cleared box and more items comes back with the map of a session that
    /// never stopped, the box cleared at the same point of the data.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_map_edit_comes_back_from_the_log_in_its_place() {
        let path = std::env::temp_dir().join(format!("seamap-recovery-edit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        let items = pass();
        let (before, after) = items.split_at(items.len() / 2);
        let edited = |registry: SessionRegistry| async move {
            let session = fed(&registry, before).await;
            // The nearer half of what is mapped so far.
            session.barrier(&session.vehicle_ids()).await;
            let (lo, hi) = session
                .read(|map| seamap_core::mapping::map_stats(map).bounds)
                .await
                .expect("a map so far");
            let clear = MapEdit::ClearBox {
                min: lo,
                max: Point::new((lo.x + hi.x) / 2.0, hi.y, hi.z),
            };
            let report = session.edit_map(clear).await.unwrap();
            assert!(!report.changed.is_empty(), "the box held data");
            for item in after {
                session
                    .submit("rov1", item.clone(), ItemOrigin::default(), None)
                    .await
                    .unwrap();
            }
            (registry, session)
        };
        let (registry, session) = edited(open(&path).await.0).await;
        crash_once_durable(registry, session, items.len() as u64 + 1).await;

        let (recovered, report) = open(&path).await;
        assert_eq!(report.replayed, items.len() as u64 + 1, "the items and the edit");
        let session = recovered.get("harbour").unwrap();
        let (_reference, fresh) = edited(SessionRegistry::new(ServiceSettings::default())).await;
        let uninterrupted = closed_map(&fresh).await;
        assert!(uninterrupted.len() > 100, "a map was made");
        assert!(
            closed_map(&session).await == uninterrupted,
            "the replayed map differs"
        );
        drop(recovered);
        std::fs::remove_dir_all(&path).unwrap();
    }

    /// A loop closure's trajectory over what came so far, as a drift model would correct
    /// it: each pose moved by 5 cm/s forward and 1°/s of heading since the first.
    fn loop_closure(items: &[SensorData]) -> NavCorrection {
        let poses: Vec<(f64, Transform)> = items
            .iter()
            .filter_map(|item| match item {
                SensorData::Pose { stamp, pose } => Some((*stamp, *pose)),
                _ => None,
            })
            .collect();
        let t0 = poses[0].0;
        NavCorrection::Trajectory(
            poses
                .into_iter()
                .map(|(t, pose)| {
                    let drift = transform_from_xyz_rpy(
                        [0.02 * (t - t0), 0.0, 0.0],
                        [0.0, 0.0, 0.1f64.to_radians() * (t - t0)],
                    );
                    (t, drift * pose)
                })
                .collect(),
        )
    }

    /// Corrections are replayed in their places, with the keyframes a snapshot holds:
    /// items, a loop closure, a snapshot, more items and a map → odom from a time on, then
    /// a crash — the session comes back with the map of one that never stopped.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn corrections_come_back_from_the_snapshot_and_the_log_in_their_places() {
        let path = std::env::temp_dir().join(format!("seamap-recovery-correct-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        let items = pass();
        let (before, after) = items.split_at(items.len() / 2);
        let corrected = |registry: SessionRegistry, snapshot: bool| async move {
            let session = fed(&registry, before).await;
            let report = session
                .correct_navigation("rov1", loop_closure(before))
                .await
                .unwrap();
            assert!(report.moved >= 1, "the loop closure moves keyframes: {report:?}");
            if snapshot {
                session.write_snapshot(true).await.unwrap();
            }
            for item in after {
                session
                    .submit("rov1", item.clone(), ItemOrigin::default(), None)
                    .await
                    .unwrap();
            }
            let shift = NavCorrection::Alignment {
                from: after[0].stamp() - 0.5,
                t_map_odom: transform_from_xyz_rpy([0.03, -0.01, 0.0], [0.0, 0.0, 0.01]),
            };
            let report = session.correct_navigation("rov1", shift).await.unwrap();
            assert!(
                report.moved > 0,
                "map → odom moves the keyframes after it: {report:?}"
            );
            (registry, session)
        };
        let (registry, session) = corrected(open(&path).await.0, true).await;
        crash_once_durable(registry, session, items.len() as u64 + 2).await;

        let (recovered, report) = open(&path).await;
        assert_eq!(
            report.replayed,
            after.len() as u64 + 1,
            "the items after the snapshot and the second correction"
        );
        let session = recovered.get("harbour").unwrap();
        let (_reference, fresh) = corrected(SessionRegistry::new(ServiceSettings::default()), false).await;
        let uninterrupted = closed_map(&fresh).await;
        assert!(uninterrupted.len() > 100, "a map was made");
        assert!(
            closed_map(&session).await == uninterrupted,
            "the recovered map differs"
        );
        drop(recovered);
        std::fs::remove_dir_all(&path).unwrap();
    }

    /// An alignment sent after the data re-integrates every keyframe to exactly the map
    /// the same alignment sent before the data builds, bit for bit; a bad correction is
    /// refused naming its field and changes nothing.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_alignment_after_the_data_gives_the_map_it_gives_before_the_data() {
        let items = pass();
        let t_map_odom = transform_from_xyz_rpy([0.4, -0.3, 0.05], [0.0, 0.0, 0.2]);
        let align = NavCorrection::Alignment {
            from: f64::NEG_INFINITY,
            t_map_odom,
        };
        let after_registry = SessionRegistry::new(ServiceSettings::default());
        let after = fed(&after_registry, &items).await;
        after.barrier(&after.vehicle_ids()).await;
        let unaligned = after.read(|map| map.known_count()).await;
        let error = after
            .correct_navigation(
                "rov1",
                NavCorrection::Trajectory(vec![(items[0].stamp() + 1e6, t_map_odom)]),
            )
            .await
            .unwrap_err();
        assert!(error.to_string().contains("trajectory.poses[0].stamp"), "{error}");
        assert!(matches!(
            after.correct_navigation("rov9", align.clone()).await,
            Err(crate::session::SessionError::UnknownVehicle { .. })
        ));
        assert_eq!(
            after.read(|map| map.known_count()).await,
            unaligned,
            "nothing changed"
        );
        let report = after.correct_navigation("rov1", align.clone()).await.unwrap();
        assert!(report.moved > 3, "every keyframe moves: {report:?}");

        let before_registry = SessionRegistry::new(ServiceSettings::default());
        let before = before_registry
            .create(Some("harbour"), SessionSpec::default())
            .unwrap();
        before
            .register_vehicle("rov1", RIG, Transform::identity(), "")
            .await
            .unwrap();
        assert_eq!(before.correct_navigation("rov1", align).await.unwrap().moved, 0);
        for item in &items {
            before
                .submit("rov1", item.clone(), ItemOrigin::default(), None)
                .await
                .unwrap();
        }
        let (moved, placed) = (closed_map(&after).await, closed_map(&before).await);
        assert!(moved.len() > 100);
        assert!(moved == placed, "re-integrated and placed maps differ");
    }
}
