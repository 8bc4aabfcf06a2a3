//! One ingest stream's bookkeeping, whatever transport carries it: sequence numbers, the
//! stream's own checks (its session, the caller's scope, stream ids), a window of items
//! in flight, and what to acknowledge; each item then goes through `api::admission`. The transport reads items, calls [`IngestStream::offer`], and sends
//! [`IngestStream::progress`] back when it changes.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use prost::Message;
use seamap_proto::v1;
use tokio::sync::{mpsc, watch};

use crate::api::admission::{Arrival, Incoming, admit};
use crate::auth::{Caller, Need};
use crate::session::{ItemOutcome, ItemTicket, MappingSession, SessionRegistry, Submitted};
use crate::storage::Durable;
use seamap_core::session_data::{Refusal, RefusalReason};

/// Items of one stream in flight (queued or in a pipeline) at most; the stream reads no
/// more until some complete, so its sender is slowed rather than its items buffered.
pub const WINDOW: usize = 256;

/// One refused item.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejected {
    /// The sender's sequence number.
    pub sequence: u64,
    /// The vehicle it named.
    pub vehicle_id: String,
    /// Why.
    pub refusal: Refusal,
}

/// What to tell the sender.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Every item up to this sequence number is done (taken or refused).
    pub acked_through: u64,
    /// Items taken so far.
    pub accepted: u64,
    /// Items refused so far.
    pub rejected: u64,
    /// Items skipped because the session held them already.
    pub duplicates: u64,
    /// Keyframes of the stream's vehicles so far.
    pub keyframes: u64,
    /// Refusals since the last progress.
    pub rejections: Vec<Rejected>,
    /// The map's version.
    pub map_version: u64,
    /// The last progress: the stream ended and everything it brought is in the map.
    pub last: bool,
}

/// Who refused an item: the stream's own checks, or admission (which counts its own).
#[derive(Debug)]
enum Refused {
    ByStream(Refusal),
    Admission(Refusal),
}

impl From<Refusal> for Refused {
    fn from(refusal: Refusal) -> Self {
        Refused::ByStream(refusal)
    }
}

/// One ingest stream.
#[derive(Debug)]
pub struct IngestStream {
    registry: Arc<SessionRegistry>,
    max_item_bytes: usize,
    /// Who sends: items for a session it may not stream into are refused.
    caller: Caller,
    /// The stream's session, once an item named one that exists.
    session: Option<Arc<MappingSession>>,
    vehicles: Vec<Arc<str>>,
    last_sequence: Option<u64>,
    in_flight: BTreeSet<u64>,
    accepted: u64,
    rejections: Vec<Rejected>,
    rejected: u64,
    duplicates: u64,
    reported: Option<u64>,
    reply: mpsc::UnboundedSender<ItemOutcome>,
    outcomes: mpsc::UnboundedReceiver<ItemOutcome>,
    /// How far the session's log is durable (a durable session's).
    durability: Option<watch::Receiver<Durable>>,
    /// Outcomes of logged items waiting for the log to be durable past them, by position.
    undurable: BTreeMap<u64, ItemOutcome>,
}

impl IngestStream {
    /// A stream into the registry's sessions, refusing items larger than `max_item_bytes`
    /// encoded.
    pub fn new(registry: Arc<SessionRegistry>, max_item_bytes: usize, caller: Caller) -> Self {
        let (reply, outcomes) = mpsc::unbounded_channel();
        Self {
            registry,
            caller,
            max_item_bytes,
            session: None,
            vehicles: Vec::new(),
            last_sequence: None,
            in_flight: BTreeSet::new(),
            accepted: 0,
            rejections: Vec::new(),
            rejected: 0,
            duplicates: 0,
            reported: None,
            reply,
            outcomes,
            durability: None,
            undurable: BTreeMap::new(),
        }
    }

    /// Items offered whose outcome is still to come.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Whether another item may be offered now ([`WINDOW`]).
    pub fn has_room(&self) -> bool {
        self.in_flight.len() < WINDOW
    }

    /// Checks an item and queues it into its vehicle's pipeline (waiting while the queue is
    /// full); a refusal is recorded for the next progress.
    pub async fn offer(&mut self, request: v1::IngestRequest) {
        let sequence = request.sequence;
        let vehicle_id = request
            .message
            .as_ref()
            .map_or_else(String::new, |m| m.vehicle_id.clone());
        match self.try_offer(request).await {
            Ok(()) => {}
            Err(Refused::ByStream(refusal)) => {
                self.registry.metrics().count_refused(refusal.reason);
                self.refuse(sequence, vehicle_id, refusal);
            }
            Err(Refused::Admission(refusal)) => self.refuse(sequence, vehicle_id, refusal),
        }
    }

    async fn try_offer(&mut self, request: v1::IngestRequest) -> Result<(), Refused> {
        let v1::IngestRequest {
            session_id,
            sequence,
            message,
            stream_id,
        } = request;
        if self.last_sequence.is_some_and(|last| sequence <= last) {
            return Err(Refused::ByStream(Refusal::new(
                RefusalReason::BadSequence,
                format_args!(
                    "sequence {sequence} is not after {}; sequence numbers must increase",
                    self.last_sequence.unwrap_or_default()
                ),
            )));
        }
        self.last_sequence = Some(sequence);
        let session = self.session_for(&session_id)?;
        check_stream_id(&stream_id)?;
        let message =
            message.ok_or_else(|| Refusal::new(RefusalReason::Malformed, "`message` is missing"))?;
        let vehicle_id = message.vehicle_id.clone();
        let arrival = Arrival {
            stream_id,
            sequence,
            size: message.encoded_len(),
        };
        self.in_flight.insert(sequence);
        let ticket = ItemTicket::new(sequence, &vehicle_id, self.reply.clone());
        let admitted = admit(
            &session,
            &vehicle_id,
            Incoming::Message(message),
            arrival,
            self.max_item_bytes,
            Some(ticket),
        );
        match admitted.await {
            Ok(Submitted::Queued) => {}
            Ok(Submitted::Duplicate) => {
                self.in_flight.remove(&sequence);
                self.duplicates += 1;
            }
            Err(refusal) => {
                self.in_flight.remove(&sequence);
                return Err(Refused::Admission(refusal));
            }
        }
        if !self.vehicles.iter().any(|v| **v == *vehicle_id) {
            self.vehicles.push(vehicle_id.into());
        }
        Ok(())
    }

    fn session_for(&mut self, session_id: &str) -> Result<Arc<MappingSession>, Refusal> {
        if let Some(session) = &self.session {
            if session.id() != session_id {
                return Err(Refusal::new(
                    RefusalReason::Malformed,
                    format_args!(
                        "`session_id` {:?} differs from this stream's session {:?}",
                        seamap_core::error::shown(session_id),
                        session.id()
                    ),
                ));
            }
            return Ok(Arc::clone(session));
        }
        // Until an item names a session that exists, the next one may name another.
        self.caller
            .require(Need::Ingest(session_id))
            .map_err(|e| Refusal::new(RefusalReason::PermissionDenied, e))?;
        let session = self
            .registry
            .get(session_id)
            .map_err(|e| Refusal::new(RefusalReason::UnknownSession, e))?;
        self.durability = session.durability();
        self.session = Some(Arc::clone(&session));
        Ok(session)
    }

    fn refuse(&mut self, sequence: u64, vehicle_id: String, refusal: Refusal) {
        tracing::debug!(sequence, vehicle = %vehicle_id, %refusal, "ingest item refused");
        self.rejected += 1;
        self.rejections.push(Rejected {
            sequence,
            vehicle_id,
            refusal,
        });
    }

    /// Waits until at least one item in flight is done (its outcome came and, if it was
    /// logged, the log is durable past it); `false` when none is in flight.
    pub async fn collect(&mut self) -> bool {
        let before = self.in_flight.len();
        while before > 0 && self.in_flight.len() == before {
            let waiting = !self.undurable.is_empty();
            tokio::select! {
                outcome = self.outcomes.recv() => {
                    let Some(outcome) = outcome else {
                        return false;
                    };
                    self.take(outcome);
                    while let Ok(more) = self.outcomes.try_recv() {
                        self.take(more);
                    }
                }
                gone = durability_changed(&mut self.durability), if waiting => {
                    if gone {
                        self.durability = None; // the session was deleted
                    }
                }
            }
            self.release_durable();
        }
        before > 0
    }

    /// Records an outcome, or holds it until the log is durable past its record.
    fn take(&mut self, outcome: ItemOutcome) {
        match (outcome.log_position, &self.durability) {
            (Some(position), Some(durable)) if durable.borrow().through <= position => {
                self.undurable.insert(position, outcome);
            }
            _ => self.record(outcome),
        }
    }

    /// Records the held outcomes the log is now durable past; a failed flush refuses them.
    fn release_durable(&mut self) {
        let (through, error) = match &self.durability {
            Some(durable) => {
                let d = durable.borrow();
                (d.through, d.error.clone())
            }
            None => (u64::MAX, None),
        };
        while let Some(entry) = self.undurable.first_entry() {
            if *entry.key() >= through {
                break;
            }
            let outcome = entry.remove();
            self.record(outcome);
        }
        if let Some(error) = error {
            for (_, mut outcome) in std::mem::take(&mut self.undurable) {
                outcome.result = Err(Refusal::new(
                    RefusalReason::Unavailable,
                    format_args!("the item could not be made durable: {error}"),
                ));
                self.record(outcome);
            }
        }
    }

    fn record(&mut self, outcome: ItemOutcome) {
        if !self.in_flight.remove(&outcome.sequence) {
            return; // answered already
        }
        match outcome.result {
            Ok(()) => self.accepted += 1,
            Err(refusal) => {
                self.rejected += 1;
                self.rejections.push(Rejected {
                    sequence: outcome.sequence,
                    vehicle_id: outcome.vehicle_id.to_string(),
                    refusal,
                });
            }
        }
    }

    /// The progress to send, if anything changed since the last one.
    pub fn progress(&mut self) -> Option<Progress> {
        let acked = self.acked_through();
        if self.rejections.is_empty() && self.reported == Some(acked) {
            return None;
        }
        self.reported = Some(acked);
        Some(self.snapshot(false))
    }

    /// Ends the stream: waits for every item in flight, then until everything they brought
    /// is in the map, and returns the last progress.
    pub async fn finish(mut self) -> Progress {
        while self.collect().await {}
        if let Some(session) = &self.session {
            session.barrier(&self.vehicles).await;
        }
        self.snapshot(true)
    }

    fn acked_through(&self) -> u64 {
        match self.in_flight.first() {
            Some(oldest) => oldest.saturating_sub(1),
            None => self.last_sequence.unwrap_or(0),
        }
    }

    fn snapshot(&mut self, last: bool) -> Progress {
        let (keyframes, map_version) = self
            .session
            .as_ref()
            .map_or((0, 0), |s| (s.keyframes_of(&self.vehicles), s.map_version()));
        Progress {
            acked_through: self.acked_through(),
            accepted: self.accepted,
            rejected: self.rejected,
            duplicates: self.duplicates,
            keyframes,
            rejections: std::mem::take(&mut self.rejections),
            map_version,
            last,
        }
    }
}

/// The longest `stream_id`, bytes: it is kept per vehicle and in every log record.
pub const MAX_STREAM_ID_BYTES: usize = 128;

/// A stream id must be short and printable.
fn check_stream_id(stream_id: &str) -> Result<(), Refusal> {
    if stream_id.len() > MAX_STREAM_ID_BYTES {
        return Err(Refusal::new(
            RefusalReason::Malformed,
            format_args!(
                "`stream_id` is {} bytes, more than {MAX_STREAM_ID_BYTES}",
                stream_id.len()
            ),
        ));
    }
    if stream_id.chars().any(char::is_control) {
        return Err(Refusal::new(
            RefusalReason::Malformed,
            "`stream_id` has a control character",
        ));
    }
    Ok(())
}

/// Waits for the log's durability to change; `true` when the log is gone.
async fn durability_changed(durability: &mut Option<watch::Receiver<Durable>>) -> bool {
    match durability {
        Some(durable) => durable.changed().await.is_err(),
        None => std::future::pending().await,
    }
}
