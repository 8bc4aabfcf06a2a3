//! Group commit over a [`SegmentLog`]: an append writes its record at once (so a full
//! disk refuses that item, and nothing half-written stays), and one `fsync`, done by a
//! flusher thread without holding the log, covers every record appended within the commit
//! window. Appenders then wait for [`GroupCommit::durable`] to pass their position, as the
//! [`FsyncPolicy`] asks.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use tokio::sync::watch;

use crate::storage::{LogError, SegmentLog};

/// When appended records count as durable (`storage.fsync`: `always`, `interval` or
/// `none`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FsyncPolicy {
    /// After the `fsync` that covers them (nothing acknowledged is lost, even by a power
    /// cut).
    #[default]
    Always,
    /// Once written; `fsync` every flush period (a power cut loses up to that much; a
    /// crash of the server alone loses nothing).
    Interval,
    /// Once written; the operating system flushes when it will (a power cut may lose
    /// anything not yet flushed; a crash of the server alone loses nothing).
    #[serde(rename = "none")]
    Never,
}

/// How far the log is durable.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Durable {
    /// Every record before this position is durable.
    pub through: u64,
    /// The last flush failed (path and OS error); records after `through` wait for one
    /// that succeeds.
    pub error: Option<String>,
}

#[derive(Debug)]
struct Shared {
    log: Mutex<SegmentLog>,
    /// Set when records were appended that the flusher has not covered; and `stop`.
    wake: Condvar,
    pending: Mutex<(bool, bool)>,
    durable: watch::Sender<Durable>,
    syncs: std::sync::atomic::AtomicU64,
}

/// A session's log with its flusher thread.
#[derive(Debug)]
pub struct GroupCommit {
    shared: Arc<Shared>,
    policy: FsyncPolicy,
    flusher: Option<JoinHandle<()>>,
}

impl GroupCommit {
    /// Starts the flusher over `log`; `wait` is how long it waits after the first
    /// unflushed record for more to share its `fsync` (policy `Always`: the commit
    /// window), or its flush period (policy `Interval`).
    pub fn start(log: SegmentLog, policy: FsyncPolicy, wait: Duration) -> Self {
        let through = log.next_position();
        let shared = Arc::new(Shared {
            log: Mutex::new(log),
            wake: Condvar::new(),
            pending: Mutex::new((false, false)),
            durable: watch::Sender::new(Durable { through, error: None }),
            syncs: Default::default(),
        });
        let flusher = (policy != FsyncPolicy::Never).then(|| {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("seamap-log-flush".into())
                .spawn(move || flush_loop(&shared, wait))
                .expect("a thread can be started")
        });
        Self {
            shared,
            policy,
            flusher,
        }
    }

    fn log(&self) -> MutexGuard<'_, SegmentLog> {
        self.shared.log.lock().expect("log lock")
    }

    /// Writes one record and returns its position; it is durable once
    /// [`Self::wait_durable`] says so. A failed write (a full disk) leaves nothing of it.
    pub fn append(&self, payload: &[u8]) -> Result<u64, LogError> {
        let position = self.log().append(payload)?;
        match self.policy {
            FsyncPolicy::Always => {
                let mut pending = self.shared.pending.lock().expect("flusher lock");
                if !pending.0 {
                    pending.0 = true;
                    self.shared.wake.notify_one();
                }
            }
            FsyncPolicy::Interval | FsyncPolicy::Never => {
                self.shared
                    .durable
                    .send_modify(|d| d.through = d.through.max(position + 1));
                self.shared.pending.lock().expect("flusher lock").0 = true;
            }
        }
        Ok(position)
    }

    /// Waits until the record at `position` is durable; an error names the failed flush.
    pub async fn wait_durable(&self, position: u64) -> Result<(), String> {
        let mut durable = self.shared.durable.subscribe();
        let seen = durable
            .wait_for(|d| d.through > position || d.error.is_some())
            .await
            .map_err(|_| "the log was closed".to_owned())?;
        if seen.through > position {
            return Ok(());
        }
        Err(seen.error.clone().unwrap_or_default())
    }

    /// A handle that waits for durability without borrowing the log.
    pub fn durability(&self) -> watch::Receiver<Durable> {
        self.shared.durable.subscribe()
    }

    /// The position the next record will have.
    pub fn next_position(&self) -> u64 {
        self.log().next_position()
    }

    /// Flushes everything written so far now (before a snapshot covers it); returns the
    /// position it covers.
    pub fn sync_now(&self) -> Result<u64, LogError> {
        let point = self.log().sync_point()?;
        let through = point.sync()?;
        self.shared
            .syncs
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.shared.durable.send_modify(|d| {
            d.through = d.through.max(through);
            d.error = None;
        });
        Ok(through)
    }

    /// Deletes the segments wholly before `position`.
    pub fn remove_before(&self, position: u64) -> Result<usize, LogError> {
        self.log().remove_before(position)
    }

    /// `fsync`s done so far.
    pub fn syncs(&self) -> u64 {
        self.shared.syncs.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Drop for GroupCommit {
    fn drop(&mut self) {
        {
            let mut pending = self.shared.pending.lock().expect("flusher lock");
            pending.1 = true;
            self.shared.wake.notify_one();
        }
        if let Some(flusher) = self.flusher.take() {
            let _ = flusher.join();
        }
        if self.policy != FsyncPolicy::Never
            && let Err(error) = self.sync_now()
        {
            tracing::warn!(%error, "the log's last fsync failed");
        }
    }
}

fn flush_loop(shared: &Shared, wait: Duration) {
    loop {
        {
            let mut pending = shared.pending.lock().expect("flusher lock");
            while !pending.0 && !pending.1 {
                pending = shared.wake.wait(pending).expect("flusher lock");
            }
            if pending.1 {
                return;
            }
        }
        // Let the records of one window share this flush.
        std::thread::sleep(wait);
        shared.pending.lock().expect("flusher lock").0 = false;
        let flushed = shared
            .log
            .lock()
            .expect("log lock")
            .sync_point()
            .and_then(|point| point.sync());
        shared.syncs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        shared.durable.send_modify(|d| match flushed {
            Ok(through) => {
                d.through = d.through.max(through);
                d.error = None;
            }
            Err(error) => {
                tracing::error!(%error, "the log could not be flushed");
                d.error = Some(error.to_string());
                // Try again after the next window.
                shared.pending.lock().expect("flusher lock").0 = true;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::segment_log::read_from;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_appends_share_fsyncs_and_all_come_back_in_order() {
        let dir = std::env::temp_dir().join(format!("seamap-group-commit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (log, _) = SegmentLog::open(&dir, 1 << 20).unwrap();
        let commit = Arc::new(GroupCommit::start(
            log,
            FsyncPolicy::Always,
            Duration::from_millis(10),
        ));
        let senders: Vec<_> = (0..4)
            .map(|t| {
                let commit = Arc::clone(&commit);
                tokio::spawn(async move {
                    let mut answered = Vec::new();
                    for k in 0..50 {
                        let payload = format!("task {t} item {k}").into_bytes();
                        let position = commit.append(&payload).unwrap();
                        commit.wait_durable(position).await.unwrap();
                        answered.push((position, payload));
                    }
                    answered
                })
            })
            .collect();
        let mut answered = Vec::new();
        for sender in senders {
            answered.extend(sender.await.unwrap());
        }
        answered.sort();
        let positions: Vec<u64> = answered.iter().map(|(p, _)| *p).collect();
        assert_eq!(
            positions,
            (0..200).collect::<Vec<_>>(),
            "one position each, none lost"
        );
        let syncs = commit.syncs();
        // Four senders each wait for their answer, then send again: their items meet in
        // one window, so fsyncs are far fewer than items.
        assert!((1..=100).contains(&syncs), "{syncs} fsyncs for 200 items");
        assert_eq!(commit.next_position(), 200);
        drop(commit);
        assert_eq!(
            read_from(&dir, 0).unwrap(),
            answered,
            "what was answered is on disk"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
