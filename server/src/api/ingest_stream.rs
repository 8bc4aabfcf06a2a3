//! One ingest stream's bookkeeping, whatever transport carries it: sequence numbers, the
//! edge checks (session, size, wire validation), a window of items in flight, and what
//! to acknowledge. The transport reads items, calls [`IngestStream::offer`], and sends
//! [`IngestStream::progress`] back when it changes.

use std::collections::BTreeSet;
use std::sync::Arc;

use prost::Message;
use seamap_proto::v1;
use tokio::sync::mpsc;

use crate::session::{ItemOrigin, ItemOutcome, ItemTicket, MappingSession, SessionRegistry, Submitted};
use seamap_core::session::{Refusal, RefusalReason};
use seamap_proto::convert::sensor_data_from_wire;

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

/// Who refused an item: the stream's edge checks, or the session (which counts its own).
#[derive(Debug)]
enum Refused {
    AtEdge(Refusal),
    BySession(Refusal),
}

impl From<Refusal> for Refused {
    fn from(refusal: Refusal) -> Self {
        Refused::AtEdge(refusal)
    }
}

/// One ingest stream.
#[derive(Debug)]
pub struct IngestStream {
    registry: Arc<SessionRegistry>,
    max_item_bytes: usize,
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
}

impl IngestStream {
    /// A stream into the registry's sessions, refusing items larger than `max_item_bytes`
    /// encoded.
    pub fn new(registry: Arc<SessionRegistry>, max_item_bytes: usize) -> Self {
        let (reply, outcomes) = mpsc::unbounded_channel();
        Self {
            registry,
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
            Err(Refused::AtEdge(refusal)) => {
                self.registry.metrics().count_refused(refusal.reason);
                self.refuse(sequence, vehicle_id, refusal);
            }
            Err(Refused::BySession(refusal)) => self.refuse(sequence, vehicle_id, refusal),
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
            return Err(Refused::AtEdge(Refusal::new(
                RefusalReason::BadSequence,
                format_args!(
                    "sequence {sequence} is not after {}; sequence numbers must increase",
                    self.last_sequence.unwrap_or_default()
                ),
            )));
        }
        self.last_sequence = Some(sequence);
        let session = self.session_for(&session_id)?;
        let message =
            message.ok_or_else(|| Refusal::new(RefusalReason::Malformed, "`message` is missing"))?;
        let size = message.encoded_len();
        if size > self.max_item_bytes {
            session.count_refused_at_edge(&message.vehicle_id);
            return Err(Refused::AtEdge(Refusal::new(
                RefusalReason::TooLarge,
                format_args!(
                    "the message is {size} bytes, more than the server's limit of {} (max_item_bytes)",
                    self.max_item_bytes
                ),
            )));
        }
        let vehicle_id = message.vehicle_id.clone();
        let logged = session.is_durable().then(|| message.clone());
        let data = sensor_data_from_wire(message).map_err(|e| {
            session.count_refused_at_edge(&vehicle_id);
            Refusal::new(RefusalReason::Malformed, e)
        })?;
        self.in_flight.insert(sequence);
        let ticket = ItemTicket::new(sequence, &vehicle_id, self.reply.clone());
        let origin = ItemOrigin {
            stream_id,
            sequence,
            message: logged,
        };
        match session.submit(&vehicle_id, data, origin, Some(ticket)).await {
            Ok(Submitted::Queued) => {}
            Ok(Submitted::Duplicate) => {
                self.in_flight.remove(&sequence);
                self.duplicates += 1;
            }
            Err(refusal) => {
                self.in_flight.remove(&sequence);
                return Err(Refused::BySession(refusal));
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
                        "`session_id` {session_id:?} differs from this stream's session {:?}",
                        session.id()
                    ),
                ));
            }
            return Ok(Arc::clone(session));
        }
        // Until an item names a session that exists, the next one may name another.
        let session = self
            .registry
            .get(session_id)
            .map_err(|e| Refusal::new(RefusalReason::UnknownSession, e))?;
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

    /// Waits for at least one outcome of an item in flight; `false` when none is in flight.
    pub async fn collect(&mut self) -> bool {
        if self.in_flight.is_empty() {
            return false;
        }
        let Some(first) = self.outcomes.recv().await else {
            return false;
        };
        self.record(first);
        while let Ok(more) = self.outcomes.try_recv() {
            self.record(more);
        }
        true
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
