//! Group commit: one writer thread owns a [`SegmentLog`]; appends from every task queue up
//! for it, and one `fsync` covers every record that arrived within the commit window, so
//! durability costs one disk flush per window rather than one per item. Each append is
//! answered with its log position once it is as durable as the [`FsyncPolicy`] asks.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::oneshot;

use crate::storage::SegmentLog;

/// When appended records are flushed to disk before they are answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FsyncPolicy {
    /// Answer after the `fsync` that covers the record (nothing answered is lost).
    Always,
    /// Answer once written; `fsync` at most this often (a power cut loses up to that much).
    Interval(Duration),
    /// Answer once written; the operating system flushes when it will (a power cut may
    /// lose anything not yet flushed; a crash of the server alone loses nothing).
    Never,
}

/// An append that failed; the record is not acknowledged.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("log: {0}")]
pub struct CommitError(String);

type Reply = oneshot::Sender<Result<u64, CommitError>>;

/// The writer thread and the queue to it.
#[derive(Debug)]
pub struct GroupCommit {
    queue: Option<mpsc::SyncSender<(Vec<u8>, Reply)>>,
    writer: Option<JoinHandle<SegmentLog>>,
    syncs: Arc<AtomicU64>,
}

impl GroupCommit {
    /// Starts the writer over `log`. `window` is how long the writer waits after a batch's
    /// first record for more to share its `fsync`; `depth` bounds the queue (a full queue
    /// makes appenders wait).
    pub fn start(log: SegmentLog, policy: FsyncPolicy, window: Duration, depth: usize) -> Self {
        let (queue, requests) = mpsc::sync_channel(depth);
        let syncs = Arc::new(AtomicU64::new(0));
        let counter = Arc::clone(&syncs);
        let writer = std::thread::Builder::new()
            .name("seamap-log".into())
            .spawn(move || write_batches(log, &requests, policy, window, &counter))
            .expect("a thread can be started");
        Self {
            queue: Some(queue),
            writer: Some(writer),
            syncs,
        }
    }

    /// Queues one record; the answer is its position once durable as the policy asks.
    /// Blocks while the queue is full (call from a blocking context, or await
    /// [`Self::append`]).
    pub fn submit(&self, payload: Vec<u8>) -> oneshot::Receiver<Result<u64, CommitError>> {
        let (reply, answer) = oneshot::channel();
        let queue = self.queue.as_ref().expect("open until dropped");
        if let Err(mpsc::SendError((_, reply))) = queue.send((payload, reply)) {
            let _ = reply.send(Err(CommitError("the log writer has stopped".into())));
        }
        answer
    }

    /// Appends one record and waits until it is durable as the policy asks.
    pub async fn append(&self, payload: Vec<u8>) -> Result<u64, CommitError> {
        let answer = self.submit(payload);
        answer
            .await
            .unwrap_or_else(|_| Err(CommitError("the log writer has stopped".into())))
    }

    /// `fsync`s done so far.
    pub fn syncs(&self) -> u64 {
        self.syncs.load(Ordering::Relaxed)
    }

    /// Stops the writer after everything queued is written and flushed; returns the log.
    pub fn close(mut self) -> SegmentLog {
        self.queue = None;
        self.writer
            .take()
            .expect("joined once")
            .join()
            .expect("the log writer does not panic")
    }
}

impl Drop for GroupCommit {
    fn drop(&mut self) {
        self.queue = None;
        if let Some(writer) = self.writer.take() {
            let _ = writer.join();
        }
    }
}

fn write_batches(
    mut log: SegmentLog,
    requests: &mpsc::Receiver<(Vec<u8>, Reply)>,
    policy: FsyncPolicy,
    window: Duration,
    syncs: &AtomicU64,
) -> SegmentLog {
    let mut last_sync = Instant::now();
    let sync = |log: &mut SegmentLog, last_sync: &mut Instant| {
        syncs.fetch_add(1, Ordering::Relaxed);
        *last_sync = Instant::now();
        log.sync()
    };
    while let Ok(first) = requests.recv() {
        let mut batch = vec![first];
        let deadline = Instant::now() + window;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match requests.recv_timeout(left) {
                Ok(request) => batch.push(request),
                Err(_) => break,
            }
        }
        let mut written = Vec::with_capacity(batch.len());
        for (payload, reply) in batch {
            match log.append(&payload) {
                Ok(position) => written.push((position, reply)),
                Err(error) => {
                    let _ = reply.send(Err(CommitError(error.to_string())));
                }
            }
        }
        let flushed = match policy {
            FsyncPolicy::Always => sync(&mut log, &mut last_sync),
            FsyncPolicy::Interval(every) if last_sync.elapsed() >= every => sync(&mut log, &mut last_sync),
            FsyncPolicy::Interval(_) | FsyncPolicy::Never => Ok(()),
        };
        for (position, reply) in written {
            let answer = match &flushed {
                Ok(()) => Ok(position),
                Err(error) => Err(CommitError(error.to_string())),
            };
            let _ = reply.send(answer);
        }
    }
    if policy != FsyncPolicy::Never
        && let Err(error) = sync(&mut log, &mut last_sync)
    {
        tracing::warn!(%error, "the log's last fsync failed");
    }
    log
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::read_from;

    #[test]
    fn concurrent_appends_share_fsyncs_and_all_come_back_in_order() {
        let dir = std::env::temp_dir().join(format!("seamap-group-commit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (log, _) = SegmentLog::open(&dir, 1 << 20).unwrap();
        let commit = Arc::new(GroupCommit::start(
            log,
            FsyncPolicy::Always,
            Duration::from_millis(10),
            64,
        ));
        let senders: Vec<_> = (0..4)
            .map(|t| {
                let commit = Arc::clone(&commit);
                std::thread::spawn(move || {
                    (0..50)
                        .map(|k| {
                            let payload = format!("thread {t} item {k}").into_bytes();
                            let position = commit.submit(payload.clone()).blocking_recv().unwrap().unwrap();
                            (position, payload)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut answered: Vec<(u64, Vec<u8>)> = senders.into_iter().flat_map(|s| s.join().unwrap()).collect();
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
        let log = Arc::into_inner(commit).unwrap().close();
        assert_eq!(log.next_position(), 200);
        assert_eq!(
            read_from(&dir, 0).unwrap(),
            answered,
            "what was answered is on disk"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
