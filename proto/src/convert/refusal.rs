//! Refusal reasons on the wire.

use crate::v1;

use seamap_core::session_data::RefusalReason;

/// The wire's name of a refusal reason.
pub fn refusal_reason_to_wire(reason: RefusalReason) -> v1::RejectReason {
    match reason {
        RefusalReason::Malformed => v1::RejectReason::Malformed,
        RefusalReason::UnknownSession => v1::RejectReason::UnknownSession,
        RefusalReason::UnknownVehicle => v1::RejectReason::UnknownVehicle,
        RefusalReason::TooLarge => v1::RejectReason::TooLarge,
        RefusalReason::OutOfOrder => v1::RejectReason::OutOfOrder,
        RefusalReason::SessionClosed => v1::RejectReason::SessionClosed,
        RefusalReason::BadSequence => v1::RejectReason::BadSequence,
        RefusalReason::Unavailable => v1::RejectReason::Unavailable,
        RefusalReason::PermissionDenied => v1::RejectReason::PermissionDenied,
        RefusalReason::ResourceExhausted => v1::RejectReason::ResourceExhausted,
    }
}
