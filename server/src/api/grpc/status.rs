//! Refusals as gRPC statuses.

use tonic::{Request, Status};

use crate::api::tls::client_common_name;
use crate::auth::{AuthError, AuthPolicy, Caller};
use crate::session::SessionError;
use seamap_core::error::FieldError;
use seamap_segmentation::SegmenterError;

/// The status of a refused session operation.
pub(super) fn session_status(error: SessionError) -> Status {
    let message = error.to_string();
    match error {
        SessionError::UnknownSession(_) | SessionError::UnknownVehicle { .. } => Status::not_found(message),
        SessionError::Exists { .. } => Status::already_exists(message),
        SessionError::BadId { .. }
        | SessionError::BadRig(_)
        | SessionError::BadBinding(_)
        | SessionError::Invalid(_) => Status::invalid_argument(message),
        SessionError::Storage(_) => Status::unavailable(message),
        SessionError::LimitReached(_) => Status::resource_exhausted(message),
        SessionError::Closed(_)
        | SessionError::Unavailable(_)
        | SessionError::Segmentation(SegmenterError::Runtime(_)) => Status::failed_precondition(message),
        SessionError::Segmentation(SegmenterError::Model(_)) => Status::invalid_argument(message),
    }
}

/// The caller a request's `authorization` metadata names.
pub(super) fn caller<T>(auth: &AuthPolicy, request: &Request<T>) -> Result<Caller, Status> {
    let header = request.metadata().get("authorization").map(|v| v.as_bytes());
    let certificates = request.peer_certs();
    let common_name = client_common_name(certificates.as_deref().map(Vec::as_slice));
    auth.caller_with_certificate(header, common_name.as_deref())
        .map_err(auth_status)
}

/// The status of a refused caller: `UNAUTHENTICATED` or `PERMISSION_DENIED`.
pub(super) fn auth_status(error: AuthError) -> Status {
    match error {
        AuthError::Unauthenticated(_) => Status::unauthenticated(error.to_string()),
        AuthError::PermissionDenied { .. } => Status::permission_denied(error.to_string()),
    }
}

/// The status of an invalid request field.
pub(super) fn invalid(error: FieldError) -> Status {
    Status::invalid_argument(error.to_string())
}
