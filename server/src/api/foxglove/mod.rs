//! The Foxglove WebSocket server (`--foxglove ADDR`, off by default): Foxglove's
//! protocol `foxglove.websocket.v1`, every channel JSON-encoded with Foxglove's schemas —
//! per session its voxels (`foxglove.SceneUpdate`), occupied centres
//! (`foxglove.PointCloud`), vehicle poses (`foxglove.FrameTransform`) and newest sonar
//! pings (`foxglove.RawImage`); see [`channels`] and docs/foxglove.md. It serves on its
//! own listener through [`crate::api::serve`], as the HTTP server does (the same
//! connection limits, TLS and tokens: `authorization: Bearer` or `?access_token=`, as
//! browsers cannot set a WebSocket's headers), a caller seeing only the sessions it may
//! read. It imports no other transport.

mod channels;
mod connection;
mod map_messages;
mod protocol;

use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use axum::Json;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{FromRequestParts, Query, Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use tokio::net::TcpListener;

use crate::api::connection_limits::ConnectionLimits;
use crate::api::serve::{caller, serve_router};
use crate::api::tls::TlsConfig;
use crate::auth::{AuthError, AuthPolicy};
use crate::session::SessionRegistry;

/// The largest message a client may send (its requests are small JSON).
const MAX_CLIENT_MESSAGE: usize = 64 << 10;

/// What the connections share.
#[derive(Debug, Clone)]
struct FoxgloveState {
    registry: Arc<SessionRegistry>,
    auth: Arc<AuthPolicy>,
    channel_ids: Arc<channels::ChannelIds>,
    maps: Arc<map_messages::MapMessages>,
    /// `serverInfo`'s `sessionId`: when the server started, so a client tells a
    /// reconnection from a new server.
    server_id: Arc<str>,
}

/// Serves Foxglove clients on `listener` (over TLS when `tls` is given) until `shutdown`
/// completes.
pub async fn serve(
    listener: TcpListener,
    tls: Option<TlsConfig>,
    limits: ConnectionLimits,
    registry: Arc<SessionRegistry>,
    auth: Arc<AuthPolicy>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    tracing::info!(address = %listener.local_addr()?, tls = tls.is_some(), "Foxglove listening");
    let started = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    let state = FoxgloveState {
        registry,
        auth,
        channel_ids: Arc::default(),
        maps: Arc::default(),
        server_id: started.as_nanos().to_string().into(),
    };
    let router = axum::Router::new()
        .route("/", axum::routing::get(upgrade))
        .with_state(state);
    serve_router("Foxglove", listener, tls, limits, router, shutdown).await;
    Ok(())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// The token, for clients that cannot send an `authorization` header.
    access_token: Option<String>,
}

async fn upgrade(
    State(state): State<FoxgloveState>,
    Query(params): Query<Params>,
    request: Request,
) -> Response {
    let (mut parts, _) = request.into_parts();
    let caller = match caller(&state.auth, &parts, params.access_token.as_deref()) {
        Ok(caller) => caller,
        Err(error) => return refusal(&error),
    };
    let upgrade = match WebSocketUpgrade::from_request_parts(&mut parts, &state).await {
        Ok(upgrade) => upgrade,
        Err(rejection) => return rejection.into_response(),
    };
    let upgrade = upgrade
        .protocols([protocol::SUBPROTOCOL])
        .max_message_size(MAX_CLIENT_MESSAGE);
    if upgrade.selected_protocol().is_none() {
        let refusal = format!("offer the WebSocket subprotocol {}", protocol::SUBPROTOCOL);
        return (StatusCode::BAD_REQUEST, refusal).into_response();
    }
    upgrade.on_upgrade(move |socket| connection::serve(socket, state, caller))
}

/// A request refused before the upgrade: its status, and `{"error": "..."}` as the HTTP
/// API answers.
fn refusal(error: &AuthError) -> Response {
    let status = match error {
        AuthError::Unauthenticated(_) => StatusCode::UNAUTHORIZED,
        AuthError::PermissionDenied { .. } => StatusCode::FORBIDDEN,
    };
    (status, Json(serde_json::json!({ "error": error.to_string() }))).into_response()
}
