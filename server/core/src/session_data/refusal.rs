//! Why an ingest item was refused, in words a sender can act on.

use std::fmt;

/// The kinds of refusal, one counter each in the metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RefusalReason {
    /// A field is missing, the wrong size or not finite, or an image does not decode.
    Malformed,
    /// No session of that id.
    UnknownSession,
    /// No vehicle of that id in the session.
    UnknownVehicle,
    /// Larger than the configured limit.
    TooLarge,
    /// Older than the last item of its stream, or too far from every pose.
    OutOfOrder,
    /// The session was closed or deleted.
    SessionClosed,
    /// Sequence numbers of a stream must increase.
    BadSequence,
    /// The server could not keep it (its log could not be written, or it is stopping).
    Unavailable,
    /// The caller's token may not stream into this session.
    PermissionDenied,
    /// A resource bound of the server was reached (named in the message).
    ResourceExhausted,
}

impl RefusalReason {
    /// All of them, in a fixed order.
    pub const ALL: [RefusalReason; 10] = [
        RefusalReason::Malformed,
        RefusalReason::UnknownSession,
        RefusalReason::UnknownVehicle,
        RefusalReason::TooLarge,
        RefusalReason::OutOfOrder,
        RefusalReason::SessionClosed,
        RefusalReason::BadSequence,
        RefusalReason::Unavailable,
        RefusalReason::PermissionDenied,
        RefusalReason::ResourceExhausted,
    ];

    /// A label for metrics, e.g. `unknown_vehicle`.
    pub fn label(self) -> &'static str {
        match self {
            RefusalReason::Malformed => "malformed",
            RefusalReason::UnknownSession => "unknown_session",
            RefusalReason::UnknownVehicle => "unknown_vehicle",
            RefusalReason::TooLarge => "too_large",
            RefusalReason::OutOfOrder => "out_of_order",
            RefusalReason::SessionClosed => "session_closed",
            RefusalReason::BadSequence => "bad_sequence",
            RefusalReason::Unavailable => "unavailable",
            RefusalReason::PermissionDenied => "permission_denied",
            RefusalReason::ResourceExhausted => "resource_exhausted",
        }
    }

    /// Its place in [`Self::ALL`].
    pub fn index(self) -> usize {
        Self::ALL
            .iter()
            .position(|r| *r == self)
            .expect("ALL lists every reason")
    }
}

/// An ingest item that was refused: the kind, and what exactly was wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct Refusal {
    /// The kind.
    pub reason: RefusalReason,
    /// What was wrong, naming the field or the id.
    pub message: String,
}

impl Refusal {
    /// A refusal of a kind with its message.
    pub fn new(reason: RefusalReason, message: impl fmt::Display) -> Self {
        Self {
            reason,
            message: message.to_string(),
        }
    }
}
