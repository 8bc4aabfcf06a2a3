//! Serving an axum router, for every transport built on one (the HTTP API and the
//! Foxglove server): hyper with seamap's connection limits (axum::serve sets neither a
//! header-read timeout nor a header size), HTTP/1 and HTTP/2 with upgrades, over TLS or
//! plain TCP, drained on stop; and [`caller`], who a request served this way is.

use std::net::SocketAddr;

use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpListener;
use tokio::sync::mpsc;

use crate::api::connection_limits::{ConnectionLimits, accept_with};
use crate::api::tls::{PeerCertificate, TlsConfig, incoming};
use crate::auth::{AuthError, AuthPolicy, Caller};

/// The subject CN of the client certificate a connection presented, for [`caller`].
#[derive(Debug, Clone)]
struct ClientCommonName(Option<String>);

/// The caller a request names: its `authorization` header, else `query_token` (for
/// clients that cannot set headers, as a browser's `EventSource` or `WebSocket`), else
/// its client certificate.
pub(crate) fn caller(
    auth: &AuthPolicy,
    parts: &axum::http::request::Parts,
    query_token: Option<&str>,
) -> Result<Caller, AuthError> {
    let from_query = query_token.map(|token| format!("Bearer {token}"));
    let header = parts
        .headers
        .get(axum::http::header::AUTHORIZATION)
        .map(|v| v.as_bytes())
        .or(from_query.as_deref().map(str::as_bytes));
    let common_name = parts
        .extensions
        .get::<ClientCommonName>()
        .and_then(|c| c.0.as_deref());
    auth.caller_with_certificate(header, common_name)
}

/// Serves `router` on `listener`, called `name` in the logs (over TLS when `tls` is
/// given) with seamap's connection limits until `shutdown` completes.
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
            serve_connections(incoming, router, limits, shutdown).await;
        }
        Some(tls) => {
            serve_connections(incoming(listener, tls), router, limits, shutdown).await;
        }
    }
}

/// Serves `router` on each connection `incoming` yields until `shutdown` completes, then
/// lets open requests finish.
async fn serve_connections<Io>(
    mut incoming: mpsc::Receiver<(Io, SocketAddr)>,
    router: axum::Router,
    limits: ConnectionLimits,
    shutdown: impl Future<Output = ()>,
) where
    Io: AsyncRead + AsyncWrite + PeerCertificate + Unpin + Send + 'static,
{
    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        // hyper's floor for its read buffer, which bounds a request's header block.
        .max_buf_size(limits.max_header_bytes.max(8192));
    builder
        .http2()
        .timer(TokioTimer::new())
        .max_header_list_size(u32::try_from(limits.max_header_bytes).unwrap_or(u32::MAX))
        .max_concurrent_streams(limits.max_streams_per_connection)
        .keep_alive_interval(limits.idle_timeout / 2)
        .keep_alive_timeout(limits.idle_timeout / 2);
    let graceful = GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (io, peer) = tokio::select! {
            accepted = incoming.recv() => match accepted {
                Some(accepted) => accepted,
                None => break,
            },
            () = &mut shutdown => break,
        };
        let identity = ClientCommonName(io.client_common_name());
        let service = TowerToHyperService::new(router.clone().layer(axum::Extension(identity)));
        let connection = builder
            .serve_connection_with_upgrades(TokioIo::new(io), service)
            .into_owned();
        let connection = graceful.watch(connection);
        tokio::spawn(async move {
            if let Err(error) = connection.await {
                tracing::debug!(%peer, %error, "HTTP connection ended");
            }
        });
    }
    drop(incoming);
    graceful.shutdown().await;
}
