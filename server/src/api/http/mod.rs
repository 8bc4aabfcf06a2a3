//! The HTTP transport (axum): `/healthz`, `/readyz`, Prometheus `/metrics`, and a JSON API
//! under `/v1/sessions` (sessions, vehicles, point / box / ray queries, statistics and
//! export downloads, and the map's deltas pushed as Server-Sent Events). See
//! `docs/http.md`.

mod error;
mod json;
mod metrics;
mod routes;
mod serve;
mod viewer;
mod watch;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use tokio::net::TcpListener;

pub use error::ApiError;

use crate::api::connection_limits::{ConnectionLimits, accept_with};
use crate::api::tls::{TlsConfig, incoming};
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
        caller(&state.auth, parts, None)
    }
}

/// The caller a request names: its `authorization` header, else `query_token` (for
/// clients that cannot set headers, as a browser's `EventSource`), else its client
/// certificate.
pub(crate) fn caller(
    auth: &AuthPolicy,
    parts: &axum::http::request::Parts,
    query_token: Option<&str>,
) -> Result<Caller, ApiError> {
    let from_query = query_token.map(|token| format!("Bearer {token}"));
    let header = parts
        .headers
        .get(axum::http::header::AUTHORIZATION)
        .map(|v| v.as_bytes())
        .or(from_query.as_deref().map(str::as_bytes));
    let common_name = parts
        .extensions
        .get::<serve::ClientCommonName>()
        .and_then(|c| c.0.as_deref());
    Ok(auth.caller_with_certificate(header, common_name)?)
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

/// Serves `router` on `listener`, called `name` in the logs (over TLS when `tls` is given) with seamap's connection
/// limits until `shutdown` completes: the HTTP API's server, and the Foxglove server's.
pub(crate) async fn serve_router(
    name: &'static str,
    listener: TcpListener,
    tls: Option<TlsConfig>,
    limits: ConnectionLimits,
    router: axum::Router,
    shutdown: impl Future<Output = ()> + Send + 'static,
) {
    match tls {
        None => {
            let incoming = accept_with(listener, name, |tcp, _| std::future::ready(Some(tcp)));
            serve::serve_connections(incoming, router, limits, shutdown).await;
        }
        Some(tls) => {
            serve::serve_connections(incoming(listener, tls), router, limits, shutdown).await;
        }
    }
}
