//! Refusals as gRPC statuses.

use tonic::{Code, Request, Status};

use crate::api::tls::client_common_name;
use crate::auth::{AuthError, AuthPolicy, Caller};
use crate::session::{ErrorKind, SessionError};
use seamap_core::error::FieldError;

/// The status of a refused session operation.
pub(super) fn session_status(error: SessionError) -> Status {
    let code = match error.kind() {
        ErrorKind::NotFound => Code::NotFound,
        ErrorKind::AlreadyExists => Code::AlreadyExists,
        ErrorKind::InvalidArgument => Code::InvalidArgument,
        ErrorKind::FailedPrecondition => Code::FailedPrecondition,
        ErrorKind::Unavailable => Code::Unavailable,
        ErrorKind::ResourceExhausted => Code::ResourceExhausted,
        ErrorKind::Aborted => Code::Aborted,
    };
    Status::new(code, error.to_string())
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
