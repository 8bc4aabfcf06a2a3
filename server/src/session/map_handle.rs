//! A session's map as its readers see it: the map and its clearance fields under one
//! lock, the writer that inserts keyframes, the gauges `/metrics` reads, the delta log
//! watchers follow. Every read runs off the async threads on one map version.

use std::collections::VecDeque;
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, RwLock};

use tokio::sync::{mpsc, oneshot};

use crate::session::delta_watch::{DeltaWatch, whole};
use crate::session::limits::WatcherSlot;
use crate::session::map_writer::{
    CorrectionJob, CorrectionReport, MapJob, MapState, SharedMap, StampedMap, run_map_writer,
};
use crate::session::service::ServiceContext;
use crate::session::{DeltaLog, MapGaugeValues, MapGauges, SessionError};
use seamap_core::correction::CorrectionError;
use seamap_core::error::FieldError;
use seamap_core::formats::{keyframe_store, snapshot};
use seamap_core::mapping::{Clearance, InsertReport, MapDelta, MapEdit, Obstacles, OccupancyMap};

/// One session's map, its writer's queue, its delta log and its watchers.
#[derive(Debug)]
pub(super) struct MapHandle {
    map: SharedMap,
    gauges: Arc<MapGauges>,
    deltas: Arc<DeltaLog>,
    jobs: mpsc::Sender<MapJob>,
    /// Clients' watchers open now.
    watchers: Arc<AtomicUsize>,
    context: Arc<ServiceContext>,
}

impl MapHandle {
    /// Takes `map` and starts its writer (inside a tokio runtime).
    pub(super) fn start(start: StampedMap, context: Arc<ServiceContext>) -> Self {
        let map: SharedMap = Arc::new(RwLock::new(MapState {
            map: start.map,
            data_stamp: start.data_stamp,
            clearance: None,
            keyframes: start.keyframes,
        }));
        let deltas = Arc::new(DeltaLog::default());
        let gauges = Arc::new(MapGauges::default());
        gauges.record(map.read().expect("map lock").map.as_ref());
        let (jobs, queue) = mpsc::channel(context.settings.ingest.map_queue);
        tokio::spawn(run_map_writer(
            Arc::clone(&map),
            Arc::clone(&deltas),
            (Arc::clone(&context.metrics), Arc::clone(&gauges)),
            context.settings.limits.max_map_bytes,
            queue,
        ));
        Self {
            map,
            gauges,
            deltas,
            jobs,
            watchers: Arc::default(),
            context,
        }
    }

    /// Where vehicle workers send keyframes.
    pub(super) fn jobs(&self) -> mpsc::Sender<MapJob> {
        self.jobs.clone()
    }

    /// Applies an edit after every job queued before it; what it did. `log` runs once
    /// the writer's queue has room for the edit, which is then queued with no wait in
    /// between: a caller that goes away cannot leave an edit logged and not applied.
    pub(super) async fn edit(
        &self,
        edit: MapEdit,
        log: impl FnOnce() -> Result<(), SessionError>,
    ) -> Result<InsertReport, SessionError> {
        let stopped = || SessionError::Unavailable("the session's map writer stopped".into());
        let room = self.jobs.reserve().await.map_err(|_| stopped())?;
        log()?;
        let (done, answer) = oneshot::channel();
        room.send(MapJob::Edit { edit, done });
        Ok(answer.await.map_err(|_| stopped())??)
    }

    /// Checks a correction against the keyframes after every job queued before it: what
    /// it would move, or why it cannot be applied. Changes nothing.
    pub(super) async fn check_correction(
        &self,
        job: CorrectionJob,
    ) -> Result<CorrectionReport, SessionError> {
        let stopped = || SessionError::Unavailable("the session's map writer stopped".into());
        let (done, answer) = oneshot::channel();
        self.jobs
            .send(MapJob::Correct {
                job,
                check_only: true,
                done,
            })
            .await
            .map_err(|_| stopped())?;
        Ok(answer.await.map_err(|_| stopped())??)
    }

    /// Applies a correction after every job queued before it, as [`Self::edit`] applies an
    /// edit (`log` runs once the writer has room, and the job is queued with no wait in
    /// between). Returns once it is queued; the answer comes when it is applied.
    pub(super) async fn correct(
        &self,
        job: CorrectionJob,
        log: impl FnOnce() -> Result<(), SessionError>,
    ) -> Result<oneshot::Receiver<Result<CorrectionReport, CorrectionError>>, SessionError> {
        let room = self
            .jobs
            .reserve()
            .await
            .map_err(|_| SessionError::Unavailable("the session's map writer stopped".into()))?;
        log()?;
        let (done, answer) = oneshot::channel();
        room.send(MapJob::Correct {
            job,
            check_only: false,
            done,
        });
        Ok(answer)
    }

    /// Waits until every job queued so far is done.
    pub(super) async fn barrier(&self) {
        let (done, finished) = oneshot::channel();
        if self.jobs.send(MapJob::Barrier(done)).await.is_ok() {
            let _ = finished.await;
        }
    }

    /// Ends every watch (the session is deleted or the server stops).
    pub(super) fn close(&self) {
        self.deltas.close();
    }

    /// The map's version now.
    pub(super) fn version(&self) -> u64 {
        self.map.read().expect("map lock").map.version()
    }

    /// The gauges as of the last insert, read without touching the map.
    pub(super) fn gauges(&self) -> MapGaugeValues {
        self.gauges.read()
    }

    /// Runs `f` on the map at one version, off the async threads, and says the stamp of
    /// the newest keyframe in it then.
    pub(super) async fn read_stamped<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> (R, Option<f64>) {
        let map = Arc::clone(&self.map);
        tokio::task::spawn_blocking(move || {
            let state = map.read().expect("map lock");
            (f(state.map.as_ref()), state.data_stamp)
        })
        .await
        .expect("map reads do not panic")
    }

    /// The map and its keyframes as snapshot images, at one version, with the stamp of
    /// the newest keyframe in the map.
    pub(super) async fn images(&self) -> (Vec<u8>, Vec<u8>, Option<f64>) {
        let map = Arc::clone(&self.map);
        tokio::task::spawn_blocking(move || {
            let state = map.read().expect("map lock");
            let (mut cells, mut keyframes) = (Vec::new(), Vec::new());
            snapshot::write(&mut cells, &state.map.snapshot()).expect("writing into memory cannot fail");
            keyframe_store::write(&mut keyframes, &state.keyframes).expect("writing into memory cannot fail");
            (cells, keyframes, state.data_stamp)
        })
        .await
        .expect("map reads do not panic")
    }

    /// Runs `f` on the map at one version, off the async threads.
    pub(super) async fn read<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap) -> R + Send + 'static,
    ) -> R {
        let map = Arc::clone(&self.map);
        tokio::task::spawn_blocking(move || f(map.read().expect("map lock").map.as_ref()))
            .await
            .expect("map reads do not panic")
    }

    /// Runs `f` on the map and its clearance fields at one version, off the async threads.
    /// The first call builds the fields from the whole map (seconds for a large one);
    /// from then on every insert keeps them.
    pub(super) async fn read_with_clearance<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap, &Clearance) -> R + Send + 'static,
    ) -> Result<R, FieldError> {
        Ok(self.read_with_clearance_stamped(f).await?.0)
    }

    /// [`Self::read_with_clearance`], also saying the stamp of the newest keyframe in the
    /// map then.
    pub(super) async fn read_with_clearance_stamped<R: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn OccupancyMap, &Clearance) -> R + Send + 'static,
    ) -> Result<(R, Option<f64>), FieldError> {
        let map = Arc::clone(&self.map);
        let max_distance = self.context.settings.planner.max_distance_m;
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
            Ok((f(state.map.as_ref(), clearance), state.data_stamp))
        })
        .await
        .expect("map reads do not panic")
    }

    /// [`Self::watch`] for a client, counted against the watcher limits; with `clearance`,
    /// [`Self::watch_with_clearance`].
    pub(super) async fn client_watch(
        &self,
        session_id: &str,
        from_version: u64,
        clearance: Option<Obstacles>,
    ) -> Result<DeltaWatch, SessionError> {
        let metrics = &self.context.metrics;
        let slot = WatcherSlot::take(
            &self.watchers,
            &metrics.watchers,
            &self.context.settings.limits,
            session_id,
        )
        .inspect_err(|e| metrics.limits.count(e.limit, 1))?;
        let watch = match clearance {
            None => self.watch(from_version).await,
            Some(obstacles) => self.watch_with_clearance(obstacles).await?,
        };
        Ok(watch.counted_in(slot))
    }

    /// Follows the map's changes and those of its clearance field to `obstacles`: first
    /// the whole map and field as a reset (building the fields if no planner query has
    /// yet), then each delta with the field's changes at its version.
    pub(super) async fn watch_with_clearance(
        &self,
        obstacles: Obstacles,
    ) -> Result<DeltaWatch, SessionError> {
        // Wanted before the read below: every insert after it carries the changes.
        let interest = self.deltas.clearance_interest();
        let deltas = Arc::clone(&self.deltas);
        let (reset, receiver) = self
            .read_with_clearance(move |map, clearance| {
                let (_, receiver) = deltas.subscribe(map.version(), map.version());
                (whole(map, Some((obstacles, clearance))), receiver)
            })
            .await?;
        Ok(DeltaWatch::new(
            Arc::clone(&self.map),
            VecDeque::from([Arc::new(reset)]),
            receiver,
            Some((obstacles, interest)),
            Arc::clone(&self.context.metrics),
        ))
    }

    /// Follows the map's changes after `from_version` (0: from the whole map).
    pub(super) async fn watch(&self, from_version: u64) -> DeltaWatch {
        let deltas = Arc::clone(&self.deltas);
        let (pending, receiver, last) = self
            .read(move |map| {
                let (replay, receiver) = deltas.subscribe(from_version, map.version());
                let pending = replay.unwrap_or_else(|| vec![Arc::new(MapDelta::whole_map(map))]);
                (pending, receiver, from_version.min(map.version()))
            })
            .await;
        DeltaWatch::new(
            Arc::clone(&self.map),
            pending.into(),
            receiver,
            None,
            Arc::clone(&self.context.metrics),
        )
        .after(last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::map_writer::{KeyframeJob, MapJob};
    use crate::session::{Limit, ServiceSettings};
    use seamap_core::correction::{KeyframeStore, VehicleCloud};
    use seamap_core::geometry::{Point, Transform};
    use seamap_core::mapping::{LogOddsMap, LogOddsParams, Scan, ScanPoint};

    fn handle(settings: ServiceSettings) -> MapHandle {
        let map = LogOddsMap::new(LogOddsParams::default()).unwrap();
        let map = StampedMap {
            map: Box::new(map),
            data_stamp: None,
            keyframes: KeyframeStore::new(usize::MAX),
        };
        MapHandle::start(map, Arc::new(ServiceContext::new(settings)))
    }

    /// Inserts one point `x` metres ahead of the origin and waits until it is in.
    async fn insert(handle: &MapHandle, x: f64) {
        let scan = Scan {
            origin: Point::origin(),
            points: vec![ScanPoint {
                position: Point::new(x, 0.0, 0.0),
                noise_var: 0.01,
            }],
        };
        let jobs = handle.jobs();
        let keyframe = KeyframeJob {
            vehicle: "rov".into(),
            alignment: Transform::identity(),
            stamp: x,
            odom_pose: Transform::identity(),
            cloud: VehicleCloud::of_scan(&scan, &Transform::identity()),
        };
        jobs.send(MapJob::Keyframe {
            keyframe,
            ping_arrival: None,
        })
        .await
        .unwrap();
        let (done, inserted) = tokio::sync::oneshot::channel();
        jobs.send(MapJob::Barrier(done)).await.unwrap();
        inserted.await.unwrap();
    }

    /// The map's time is its data's: the newest keyframe's stamp, whatever order
    /// vehicles' keyframes come in (the test's stamp is the point's distance).
    #[tokio::test]
    async fn the_data_stamp_is_the_newest_keyframes() {
        let handle = handle(ServiceSettings::default());
        assert_eq!(handle.read_stamped(|_| ()).await.1, None, "no data yet");
        insert(&handle, 2.0).await;
        insert(&handle, 1.5).await; // another vehicle's older keyframe
        let (version, stamp) = handle.read_stamped(|map| map.version()).await;
        assert_eq!((version, stamp), (2, Some(2.0)));
        insert(&handle, 3.0).await;
        assert_eq!(handle.read_stamped(|_| ()).await.1, Some(3.0));
    }

    #[tokio::test]
    async fn a_watch_gets_the_map_so_far_then_each_insert_in_version_order() {
        let handle = handle(ServiceSettings::default());
        insert(&handle, 1.0).await;
        let first = handle.version();
        assert!(first > 0);
        // From the start: the log's deltas (or a reset where it lost some) up to now.
        let mut watch = handle.watch(0).await;
        let mut seen = 0;
        while seen < first {
            let delta = watch.next().await.unwrap();
            assert!(
                delta.version > seen || delta.reset,
                "{} after {seen}",
                delta.version
            );
            seen = delta.version;
        }
        assert_eq!(seen, first);
        insert(&handle, 2.0).await;
        let delta = watch.next().await.unwrap();
        assert!(!delta.reset);
        assert_eq!(delta.version, handle.version());
        assert!(delta.version > first);
        // A watcher resuming from a version the log still holds gets what came after it.
        let mut resumed = handle.watch(first).await;
        let replayed = resumed.next().await.unwrap();
        assert!(!replayed.reset);
        assert_eq!(replayed.version, delta.version);
        // Closing ends every watch.
        handle.close();
        assert!(watch.next().await.is_none());
    }

    /// An edit is one version step after the inserts before it; watchers get the whole
    /// map as a reset, and a watch of the clearance field the field's changes with it.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_edit_reaches_watchers_as_a_reset_with_the_fields_changes() {
        let handle = handle(ServiceSettings::default());
        for x in [1.0, 1.5, 2.0] {
            insert(&handle, x).await;
        }
        let mut watch = handle.watch(handle.version()).await;
        let mut field = handle.watch_with_clearance(Obstacles::Occupied).await.unwrap();
        let whole = field.next().await.unwrap();
        assert!(whole.reset && whole.clearance.as_ref().is_some_and(|c| c.reset && !c.is_empty()));
        let known = handle.read(|map| map.known_count()).await;
        let clear = MapEdit::ClearBox {
            min: Point::new(0.95, -1.0, -1.0),
            max: Point::new(1.58, 1.0, 1.0),
        };
        let report = handle.edit(clear, || Ok(())).await.unwrap();
        assert_eq!(report.version, 4);
        assert!(!report.changed.is_empty());
        let left = handle.read(|map| map.known_count()).await;
        assert_eq!(left, known - report.changed.len());
        let delta = watch.next().await.unwrap();
        assert!(delta.reset && delta.version == 4, "{delta:?}");
        assert_eq!(delta.voxels.len(), left, "the whole map");
        let changes = field.next().await.unwrap();
        let entries = changes.clearance.as_ref().expect("the field's changes");
        assert!(
            !entries.reset && !entries.is_empty(),
            "the cleared obstacles' entries went"
        );
        // What the field answers now is what a field built from the edited map answers.
        let (rebuilt, kept) = handle
            .read_with_clearance(|map, field| {
                let rebuilt = Clearance::of_map(map, field.max_distance()).unwrap();
                (
                    rebuilt.entries(Obstacles::Occupied),
                    field.entries(Obstacles::Occupied),
                )
            })
            .await
            .unwrap();
        assert_eq!(kept, rebuilt);
        let reset = handle.edit(MapEdit::Reset, || Ok(())).await.unwrap();
        assert_eq!((reset.version, reset.changed.len()), (5, left));
        assert_eq!(handle.read(|map| map.known_count()).await, 0);
        let bad = MapEdit::ClearBox {
            min: Point::new(1.0, 0.0, 0.0),
            max: Point::new(0.0, 0.0, 0.0),
        };
        assert!(handle.edit(bad, || Ok(())).await.is_err());
        assert_eq!(handle.version(), 5, "a refused edit changes nothing");
    }

    /// A watcher that fell behind is sent the whole map once and nothing older after it:
    /// an edit's reset that the lag's reset covers is not handed out again, and versions
    /// never go back.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_lagging_watcher_never_goes_back_to_an_older_reset() {
        let handle = handle(ServiceSettings::default());
        let mut watch = handle.watch(0).await;
        for i in 0..300 {
            insert(&handle, 1.0 + f64::from(i) * 0.01).await;
        }
        handle.edit(MapEdit::Reset, || Ok(())).await.unwrap();
        for i in 0..10 {
            insert(&handle, 2.0 + f64::from(i) * 0.1).await;
        }
        let newest = handle.version();
        let mut last = 0;
        while last < newest {
            let delta = watch.next().await.unwrap();
            assert!(delta.version >= last, "{} after {last}", delta.version);
            last = delta.version;
        }
        let after = tokio::time::timeout(std::time::Duration::from_millis(300), watch.next()).await;
        assert!(
            after.is_err(),
            "handed out after the newest: {:?}",
            after.map(|d| d.map(|d| d.version))
        );
    }

    #[tokio::test]
    async fn a_client_watch_past_the_sessions_limit_is_refused_and_counted_until_one_leaves() {
        let mut settings = ServiceSettings::default();
        settings.limits.max_watchers_per_session = 1;
        let handle = handle(settings);
        let first = handle.client_watch("harbour", 0, None).await.unwrap();
        let refused = handle.client_watch("harbour", 0, None).await.unwrap_err();
        assert!(
            refused.to_string().contains("limits.max_watchers_per_session"),
            "{refused}"
        );
        let counted = handle.context.metrics.limits.read();
        let at = Limit::ALL
            .iter()
            .position(|l| *l == Limit::WatchersPerSession)
            .unwrap();
        assert_eq!(counted[at], 1);
        drop(first);
        handle.client_watch("harbour", 0, None).await.unwrap();
    }
}
