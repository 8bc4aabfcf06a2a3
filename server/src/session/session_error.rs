//! Why a session operation (create, register, close, query) was refused.

use seamap_core::correction::CorrectionError;
use seamap_core::error::{FieldError, shown};
use seamap_segmentation::SegmenterError;

use crate::session::limits::LimitReached;

/// A refused session operation; transports map each kind to their own status codes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// No session of that id.
    #[error("no session {:?}", shown(.0))]
    UnknownSession(String),
    /// No vehicle of that id in the session.
    #[error("session {:?} has no vehicle {:?}", shown(.session), shown(.vehicle))]
    UnknownVehicle {
        /// The session.
        session: String,
        /// The vehicle asked for.
        vehicle: String,
    },
    /// The id is taken.
    #[error("{what} {:?} exists already", shown(.id))]
    Exists {
        /// `session` or `vehicle`.
        what: &'static str,
        /// The id.
        id: String,
    },
    /// The id has characters or a length that are not allowed.
    #[error("invalid {what} id {:?}: use 1 to 64 letters, digits, '-' or '_'", shown(.id))]
    BadId {
        /// `session` or `vehicle`.
        what: &'static str,
        /// The id.
        id: String,
    },
    /// The rig file does not parse or is invalid.
    #[error("rig_toml: {0}")]
    BadRig(String),
    /// The ROS 2 binding does not parse or is invalid.
    #[error("ros2_binding_toml: {0}")]
    BadBinding(String),
    /// A parameter, rig or query was invalid.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// The session takes no more ingest or vehicles.
    #[error("session {:?} is closed", shown(.0))]
    Closed(String),
    /// The server cannot do this now; says what to do.
    #[error("{0}")]
    Unavailable(String),
    /// A resource bound was reached; names it and its setting.
    #[error(transparent)]
    LimitReached(#[from] LimitReached),
    /// The session's files could not be written or read (names the path and the OS
    /// error); nothing of the operation was kept.
    #[error("{0}")]
    Storage(String),
    /// The session's segmentation model could not be opened (or its runtime loaded).
    #[error(transparent)]
    Segmentation(#[from] SegmenterError),
    /// A correction would move keyframes whose points are no longer kept.
    #[error("{0}")]
    FrozenKeyframes(String),
    /// Another request in progress covers the same thing (a correction of the same
    /// vehicle over an overlapping range); says which.
    #[error("{0}")]
    Conflict(String),
}

impl From<CorrectionError> for SessionError {
    fn from(error: CorrectionError) -> Self {
        match error {
            CorrectionError::Invalid(e) => SessionError::Invalid(e),
            frozen @ CorrectionError::Frozen { .. } => SessionError::FrozenKeyframes(frozen.to_string()),
        }
    }
}

/// What kind of refusal a [`SessionError`] is: the one table every transport maps to its
/// own status codes (gRPC's and HTTP's, docs/grpc.md and docs/http.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// No such session or vehicle (gRPC `NOT_FOUND`, HTTP 404).
    NotFound,
    /// The id is taken (`ALREADY_EXISTS`, 409).
    AlreadyExists,
    /// Something in the request is wrong, and says what (`INVALID_ARGUMENT`, 400).
    InvalidArgument,
    /// Not in the session's or server's state now: closed, or a runtime missing
    /// (`FAILED_PRECONDITION`, 409).
    FailedPrecondition,
    /// The session's files could not be written or read (`UNAVAILABLE`, 503).
    Unavailable,
    /// A resource bound was reached (`RESOURCE_EXHAUSTED`, 429).
    ResourceExhausted,
    /// It clashes with a request in progress; try again once that one is done
    /// (`ABORTED`, 409).
    Aborted,
}

impl SessionError {
    /// Its kind.
    pub fn kind(&self) -> ErrorKind {
        match self {
            SessionError::UnknownSession(_) | SessionError::UnknownVehicle { .. } => ErrorKind::NotFound,
            SessionError::Exists { .. } => ErrorKind::AlreadyExists,
            SessionError::BadId { .. }
            | SessionError::BadRig(_)
            | SessionError::BadBinding(_)
            | SessionError::Invalid(_)
            | SessionError::Segmentation(SegmenterError::Model(_)) => ErrorKind::InvalidArgument,
            SessionError::Closed(_)
            | SessionError::Unavailable(_)
            | SessionError::FrozenKeyframes(_)
            | SessionError::Segmentation(SegmenterError::Runtime(_)) => ErrorKind::FailedPrecondition,
            SessionError::Conflict(_) => ErrorKind::Aborted,
            SessionError::Storage(_) => ErrorKind::Unavailable,
            SessionError::LimitReached(_) => ErrorKind::ResourceExhausted,
        }
    }
}

/// Checks an id of a session or vehicle.
pub(crate) fn check_id(what: &'static str, id: &str) -> Result<(), SessionError> {
    let ok = (1..=64).contains(&id.len())
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(SessionError::BadId {
            what,
            id: id.to_owned(),
        })
    }
}
