//! The map's recent changes, kept so that a watcher can start from a version it already
//! has, and broadcast to every watcher as they happen.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::broadcast;

use seamap_core::mapping::MapDelta;

/// Deltas this many voxels (and clearance entries) in all are kept for watchers that
/// resume.
pub const HISTORY_VOXELS: usize = 1 << 20;
/// Deltas a slow watcher may fall behind before it is sent a reset.
pub const BROADCAST_DEPTH: usize = 256;

/// Recent deltas and the channel that carries new ones.
#[derive(Debug)]
pub struct DeltaLog {
    history: Mutex<History>,
    /// Watchers that want the clearance fields' changes.
    clearance_watchers: AtomicUsize,
}

#[derive(Debug)]
struct History {
    deltas: VecDeque<Arc<MapDelta>>,
    voxels: usize,
    /// `None` once the session is gone: receivers then see the end.
    sender: Option<broadcast::Sender<Arc<MapDelta>>>,
}

impl Default for DeltaLog {
    fn default() -> Self {
        Self {
            history: Mutex::new(History {
                deltas: VecDeque::new(),
                voxels: 0,
                sender: Some(broadcast::channel(BROADCAST_DEPTH).0),
            }),
            clearance_watchers: AtomicUsize::new(0),
        }
    }
}

impl DeltaLog {
    /// Records and broadcasts a delta. Called by the map's one writer, with the map still
    /// locked, so history and map never disagree.
    pub fn publish(&self, delta: MapDelta) {
        let delta = Arc::new(delta);
        let mut history = self.history.lock().expect("delta history lock");
        history.voxels += delta.size();
        history.deltas.push_back(Arc::clone(&delta));
        while history.voxels > HISTORY_VOXELS && history.deltas.len() > 1 {
            let old = history.deltas.pop_front().expect("not empty");
            history.voxels -= old.size();
        }
        if let Some(sender) = &history.sender {
            // No receiver is not an error: nobody is watching.
            let _ = sender.send(delta);
        }
    }

    /// Whether a watcher wants the clearance fields' changes in the deltas (the map's
    /// writer asks before each insert, under the map's lock).
    pub fn clearance_wanted(&self) -> bool {
        self.clearance_watchers.load(Ordering::SeqCst) > 0
    }

    /// Notes a watcher that wants the clearance fields' changes until the interest is
    /// dropped. Take it before reading the map the watch starts from: every insert after
    /// that read then carries them.
    pub fn clearance_interest(self: &Arc<Self>) -> ClearanceInterest {
        self.clearance_watchers.fetch_add(1, Ordering::SeqCst);
        ClearanceInterest(Arc::clone(self))
    }

    /// Ends every watch: the session is gone.
    pub fn close(&self) {
        self.history.lock().expect("delta history lock").sender = None;
    }

    /// The deltas after `from_version` and a receiver of the ones to come, or `None` for the
    /// deltas when the watcher needs a reset: history no longer reaches back that far (from
    /// 0 too: every delta while the history still holds them all), or the version is in
    /// the future. Call with the map read-locked so no delta slips between the two.
    pub fn subscribe(&self, from_version: u64, current: u64) -> (Option<Vec<Arc<MapDelta>>>, Receiver) {
        let history = self.history.lock().expect("delta history lock");
        let receiver = Receiver(history.sender.as_ref().map(broadcast::Sender::subscribe));
        if from_version == current {
            return (Some(Vec::new()), receiver);
        }
        if from_version > current {
            // A version this map never had (another server's, or before a restart).
            return (None, receiver);
        }
        let reaches = history
            .deltas
            .front()
            .is_some_and(|d| d.version <= from_version + 1);
        let replay = reaches.then(|| {
            history
                .deltas
                .iter()
                .filter(|d| d.version > from_version)
                .cloned()
                .collect()
        });
        (replay, receiver)
    }
}

/// A watcher's wish for the clearance fields' changes, withdrawn when dropped.
#[derive(Debug)]
pub struct ClearanceInterest(Arc<DeltaLog>);

impl Drop for ClearanceInterest {
    fn drop(&mut self) {
        self.0.clearance_watchers.fetch_sub(1, Ordering::SeqCst);
    }
}

/// New deltas as they are published.
#[derive(Debug)]
pub struct Receiver(Option<broadcast::Receiver<Arc<MapDelta>>>);

/// What a receiver got.
#[derive(Debug)]
pub enum Received {
    /// The next delta.
    Delta(Arc<MapDelta>),
    /// Deltas were missed (the watcher was too slow): it needs a reset.
    Lagged,
    /// The session is gone.
    Closed,
}

impl Receiver {
    /// Waits for the next delta.
    pub async fn recv(&mut self) -> Received {
        let Some(receiver) = &mut self.0 else {
            return Received::Closed;
        };
        match receiver.recv().await {
            Ok(delta) => Received::Delta(delta),
            Err(broadcast::error::RecvError::Lagged(_)) => Received::Lagged,
            Err(broadcast::error::RecvError::Closed) => Received::Closed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::Point;
    use seamap_core::mapping::{VoxelEstimate, VoxelState};

    const UNKNOWN: VoxelEstimate = VoxelEstimate {
        probability: 0.5,
        variance: None,
        state: VoxelState::Unknown,
        observed: true,
    };

    fn delta(version: u64) -> MapDelta {
        MapDelta {
            version,
            reset: false,
            resolution: 0.05,
            voxels: Vec::new(),
            clearance: None,
        }
    }

    #[test]
    fn a_watcher_gets_the_deltas_after_its_version_while_history_has_them_else_a_reset() {
        let log = DeltaLog::default();
        // An empty map: nothing to send until the first insert.
        assert_eq!(log.subscribe(0, 0).0, Some(Vec::new()));
        for version in 1..=3 {
            log.publish(delta(version));
        }
        let versions = |from| {
            log.subscribe(from, 3)
                .0
                .map(|d| d.iter().map(|d| d.version).collect::<Vec<_>>())
        };
        assert_eq!(
            versions(0),
            Some(vec![1, 2, 3]),
            "from 0: every delta while history has them"
        );
        assert_eq!(versions(1), Some(vec![2, 3]));
        assert_eq!(versions(3), Some(vec![]));
        assert_eq!(versions(4), None, "a version this map never had: a reset");
        // Once history lost the first deltas, a watcher from 0 (or 1) needs a reset.
        log.publish(MapDelta {
            voxels: vec![(Point::origin(), UNKNOWN); HISTORY_VOXELS + 1],
            ..delta(4)
        });
        assert_eq!(log.subscribe(0, 4).0, None);
        assert_eq!(log.subscribe(3, 4).0.map(|d| d.len()), Some(1));
    }
}
