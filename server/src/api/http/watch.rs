//! The push channel: a session's map deltas as Server-Sent Events, `GET
//! /v1/sessions/{id}/watch?from_version=V`, the same deltas gRPC `Watch` carries (a reset
//! first where the server no longer holds what follows `V`). Each event's `id` is its map
//! version, so a browser's `EventSource` resumes from the last one it saw
//! (`Last-Event-ID`). A watcher that falls more than `limits.watch_backlog_bytes` behind
//! is sent a reset in place of what it left unread. `EventSource` sends no headers: the
//! token may come as `?access_token=`.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, Query, Request, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use serde::Deserialize;
use tokio_stream::{Stream, StreamExt};

use crate::api::http::error::ApiError;
use crate::api::http::{AppState, caller, json};
use crate::api::watch_backlog::{self, Overflow};
use crate::auth::Need;

/// Deltas the stream holds ready beyond the one being sent.
const QUEUE: usize = 4;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WatchParams {
    /// The version the client's replica is at (0: none, the default).
    #[serde(default)]
    from_version: u64,
    /// The token, for clients that cannot send an `authorization` header.
    access_token: Option<String>,
}

pub(super) async fn watch(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(params): Query<WatchParams>,
    request: Request,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let (parts, _) = request.into_parts();
    let caller = caller(&state.auth, &parts, params.access_token.as_deref())?;
    caller.require(Need::Read(&id))?;
    let session = state.registry.get(&id)?;
    // A reconnecting EventSource says where it got to.
    let from_version = match parts.headers.get("last-event-id") {
        Some(value) => value
            .to_str()
            .ok()
            .and_then(|v| v.trim().parse().ok())
            .ok_or_else(|| ApiError::bad_request("Last-Event-ID is not a map version"))?,
        None => params.from_version,
    };
    let watch = session.client_watch(from_version, None).await?;
    let limit = state.registry.settings().limits.watch_backlog_bytes;
    let deltas = watch_backlog::bounded(watch, QUEUE, limit, Overflow::Reset, |delta| {
        let text = json::delta(delta).to_string();
        let bytes = text.len();
        (Event::default().id(delta.version.to_string()).data(text), bytes)
    })
    .map(|event| {
        Ok(event.unwrap_or_else(|exceeded| Event::default().event("error").data(exceeded.to_string())))
    });
    Ok(Sse::new(deltas).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}
