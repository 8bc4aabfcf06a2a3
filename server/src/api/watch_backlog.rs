//! A watcher's deltas with a bound on what it leaves unread: each transport encodes the
//! deltas its own way, and a watcher that falls more than `limits.watch_backlog_bytes`
//! behind is told so and its watch ended, rather than its backlog kept.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use tokio::sync::mpsc;
use tokio_stream::{Stream, StreamExt};

use crate::session::DeltaWatch;
use seamap_core::mapping::MapDelta;

/// Why a watch ended early.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "the watcher left {unread} bytes of deltas unread, more than the limit \
     limits.watch_backlog_bytes = {limit}; watch again with from_version = {read_through}"
)]
pub struct BacklogExceeded {
    /// Bytes queued and not yet taken by the transport.
    pub unread: usize,
    /// The limit.
    pub limit: usize,
    /// The version of the last delta the transport took: where to resume.
    pub read_through: u64,
}

/// The watch's deltas, each encoded by `encode` (the message and its size in bytes), at
/// most `queue` of them and `limit` bytes waiting (a single larger one is let through
/// alone: a whole map can be bigger than the limit).
pub fn bounded<M: Send + 'static>(
    mut watch: DeltaWatch,
    queue: usize,
    limit: usize,
    encode: impl Fn(&MapDelta) -> (M, usize) + Send + 'static,
) -> impl Stream<Item = Result<M, BacklogExceeded>> + Send + 'static {
    let unread = Arc::new(AtomicUsize::new(0));
    let read_through = Arc::new(AtomicU64::new(watch.last_version()));
    let (items, receiver) = mpsc::channel(queue.max(1));
    let (queued, taken) = (Arc::clone(&unread), Arc::clone(&read_through));
    tokio::spawn(async move {
        loop {
            // A watcher that went away gives its place back now, not at the next delta.
            let delta = tokio::select! {
                delta = watch.next() => delta,
                () = items.closed() => return,
            };
            let Some(delta) = delta else { return };
            let (message, bytes) = encode(&delta);
            let waiting = queued.load(Ordering::Acquire);
            if waiting > 0 && waiting + bytes > limit {
                watch.count_backlog_overflow();
                let exceeded = BacklogExceeded {
                    unread: waiting + bytes,
                    limit,
                    read_through: taken.load(Ordering::Acquire),
                };
                let _ = items.send(Err(exceeded)).await;
                return;
            }
            queued.fetch_add(bytes, Ordering::AcqRel);
            if items.send(Ok((message, bytes, delta.version))).await.is_err() {
                return; // the watcher went away
            }
        }
    });
    tokio_stream::wrappers::ReceiverStream::new(receiver).map(move |item| {
        item.map(|(message, bytes, version)| {
            unread.fetch_sub(bytes, Ordering::AcqRel);
            read_through.store(version, Ordering::Release);
            message
        })
    })
}
