//! The HTTP transport (axum): `/healthz`, `/readyz`, Prometheus `/metrics`, and a JSON API
//! under `/v1/sessions` (sessions, vehicles, point / box / ray queries, statistics and
//! export downloads, and the map's deltas pushed as Server-Sent Events). See
//! `docs/http.md`.

mod error;
mod json;
mod metrics;
mod routes;
mod viewer;
mod watch;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use tokio::net::TcpListener;

pub use error::ApiError;

use crate::api::connection_limits::ConnectionLimits;
use crate::api::serve::{caller, serve_router};
use crate::api::tls::TlsConfig;
use crate::auth::{AuthPolicy, Caller};
use crate::session::SessionRegistry;

/// Whether every enabled transport is up; `/readyz` answers 503 until it is.
#[derive(Debug, Default)]
pub struct Readiness(AtomicBool);

impl Readiness {
    /// Marks the service ready.
    pub fn set_ready(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// Whether it is.
    pub fn is_ready(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }
}

/// What the handlers share.
#[derive(Debug, Clone)]
struct AppState {
    registry: Arc<SessionRegistry>,
    readiness: Arc<Readiness>,
    auth: Arc<AuthPolicy>,
}

/// The router, for serving or for tests.
pub fn router(
    registry: Arc<SessionRegistry>,
    readiness: Arc<Readiness>,
    auth: Arc<AuthPolicy>,
) -> axum::Router {
    routes::router(AppState {
        registry,
        readiness,
        auth,
    })
}

/// The caller a request's `authorization` header names (401 without a known token).
impl axum::extract::FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        Ok(caller(&state.auth, parts, None)?)
    }
}

/// Serves the HTTP API on `listener` (over TLS when `tls` is given), each connection
/// bounded by `limits`, until `shutdown` completes.
pub async fn serve(
    listener: TcpListener,
    tls: Option<TlsConfig>,
    limits: ConnectionLimits,
    registry: Arc<SessionRegistry>,
    readiness: Arc<Readiness>,
    auth: Arc<AuthPolicy>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    tracing::info!(address = %listener.local_addr()?, tls = tls.is_some(), "HTTP listening");
    let router = router(registry, readiness, auth)
        .layer(axum::extract::DefaultBodyLimit::max(limits.http_max_body_bytes));
    serve_router("HTTP", listener, tls, limits, router, shutdown).await;
    Ok(())
}
