//! Refusals as HTTP statuses with a JSON body `{"error": "..."}`.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

use crate::auth::AuthError;
use crate::session::SessionError;
use seamap_core::error::FieldError;
use seamap_segmentation::SegmenterError;

/// A refused request.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
}

impl ApiError {
    /// A 400 with a message.
    pub fn bad_request(message: impl ToString) -> Self {
        Self {
            status: StatusCode::BAD_REQUEST,
            message: message.to_string(),
        }
    }
}

impl From<SessionError> for ApiError {
    fn from(error: SessionError) -> Self {
        let status = match &error {
            SessionError::UnknownSession(_) | SessionError::UnknownVehicle { .. } => StatusCode::NOT_FOUND,
            SessionError::Exists { .. }
            | SessionError::Closed(_)
            | SessionError::Unavailable(_)
            | SessionError::Segmentation(SegmenterError::Runtime(_)) => StatusCode::CONFLICT,
            SessionError::Storage(_) => StatusCode::SERVICE_UNAVAILABLE,
            SessionError::BadId { .. }
            | SessionError::BadRig(_)
            | SessionError::BadBinding(_)
            | SessionError::Invalid(_)
            | SessionError::Segmentation(SegmenterError::Model(_)) => StatusCode::BAD_REQUEST,
        };
        Self {
            status,
            message: error.to_string(),
        }
    }
}

impl From<AuthError> for ApiError {
    fn from(error: AuthError) -> Self {
        let status = match error {
            AuthError::Unauthenticated(_) => StatusCode::UNAUTHORIZED,
            AuthError::PermissionDenied { .. } => StatusCode::FORBIDDEN,
        };
        Self {
            status,
            message: error.to_string(),
        }
    }
}

impl From<FieldError> for ApiError {
    fn from(error: FieldError) -> Self {
        Self::bad_request(error)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(serde_json::json!({ "error": self.message }))).into_response()
    }
}

/// Parses a JSON body, naming what was wrong with it.
pub fn parse_json<T: serde::de::DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    let body = if body.iter().all(u8::is_ascii_whitespace) {
        b"{}".as_slice()
    } else {
        body
    };
    serde_json::from_slice(body).map_err(|e| ApiError::bad_request(format_args!("request body: {e}")))
}
