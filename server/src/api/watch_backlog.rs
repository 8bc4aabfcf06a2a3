//! A watcher's deltas with a bound on what it leaves unread: each transport encodes the
//! deltas its own way, and a watcher that falls more than `limits.watch_backlog_bytes`
//! behind is either told so and its watch ended, or sent a reset (the whole map) in
//! place of what it left unread, as [`Overflow`] says; its backlog is never kept.

use std::sync::{Arc, Mutex};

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

/// What becomes of a watcher that falls more than the limit behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overflow {
    /// The watch ends with [`BacklogExceeded`], which says where to resume (gRPC: the
    /// client watches again).
    End,
    /// What it left unread is dropped and it is sent a reset, the whole map at the
    /// current version, then the deltas after it (the HTTP push channel: a page just
    /// goes on).
    Reset,
}

/// What the watcher has left unread.
#[derive(Debug, Default)]
struct Backlog {
    /// Bumped at each reset: queued items of an older epoch are dropped unread.
    epoch: u64,
    /// Bytes of this epoch queued and not yet taken.
    unread: usize,
    /// The version of the last delta taken.
    read_through: u64,
}

/// What the producer does with the next delta.
enum Step {
    /// Queue it, in this epoch.
    Send(u64),
    /// End the watch.
    End(BacklogExceeded),
    /// Send a reset instead.
    Reset,
}

/// The watch's deltas, each encoded by `encode` (the message and its size in bytes), at
/// most `queue` of them and `limit` bytes waiting (a single larger one is let through
/// alone: a whole map can be bigger than the limit); past that, `overflow` decides.
pub fn bounded<M: Send + 'static>(
    mut watch: DeltaWatch,
    queue: usize,
    limit: usize,
    overflow: Overflow,
    encode: impl Fn(&MapDelta) -> (M, usize) + Send + 'static,
) -> impl Stream<Item = Result<M, BacklogExceeded>> + Send + 'static {
    let backlog = Arc::new(Mutex::new(Backlog {
        read_through: watch.last_version(),
        ..Backlog::default()
    }));
    let (items, receiver) = mpsc::channel(queue.max(1));
    let queued = Arc::clone(&backlog);
    tokio::spawn(async move {
        loop {
            // A watcher that went away gives its place back now, not at the next delta.
            let delta = tokio::select! {
                delta = watch.next() => delta,
                () = items.closed() => return,
            };
            let Some(mut delta) = delta else { return };
            let (mut message, mut bytes) = encode(&delta);
            let step = {
                let mut b = queued.lock().expect("backlog lock");
                if b.unread > 0 && b.unread + bytes > limit {
                    watch.count_backlog_overflow();
                    match overflow {
                        Overflow::End => Step::End(BacklogExceeded {
                            unread: b.unread + bytes,
                            limit,
                            read_through: b.read_through,
                        }),
                        Overflow::Reset => {
                            b.epoch += 1;
                            b.unread = 0;
                            Step::Reset
                        }
                    }
                } else {
                    b.unread += bytes;
                    Step::Send(b.epoch)
                }
            };
            let epoch = match step {
                Step::Send(epoch) => epoch,
                Step::End(exceeded) => {
                    let _ = items.send(Err(exceeded)).await;
                    return;
                }
                Step::Reset => {
                    delta = watch.reset().await;
                    (message, bytes) = encode(&delta);
                    let mut b = queued.lock().expect("backlog lock");
                    b.unread += bytes;
                    b.epoch
                }
            };
            if items
                .send(Ok((epoch, message, bytes, delta.version)))
                .await
                .is_err()
            {
                return; // the watcher went away
            }
        }
    });
    tokio_stream::wrappers::ReceiverStream::new(receiver).filter_map(move |item| match item {
        Err(exceeded) => Some(Err(exceeded)),
        Ok((epoch, message, bytes, version)) => {
            let mut b = backlog.lock().expect("backlog lock");
            if epoch != b.epoch {
                return None; // left unread before a reset
            }
            b.unread -= bytes;
            b.read_through = version;
            Some(Ok(message))
        }
    })
}
